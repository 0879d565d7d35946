"""A detector of your own as a Python class, in place of ODN's network (docs/detectors.md, "Your own detector").

This one wraps flowdet's own ``tiny`` at the paper pair's input (480x288), so its boxes are ours; put your network
in its place. flowdet builds it once per run (``device`` is where the run puts networks, "cpu" or "cuda"), reads
its ``layout`` and calls ``raw_outputs`` once per frame; decoding, thresholds (Hybrid's per-cell ones included)
and NMS stay flowdet's.

    flowdet run stop_and_go --detector examples/my_detector.py:WrappedTiny --out runs/run_my_detector
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.detectors.layout import DenseLayout
from flowdet_plugin.detectors.model import load_detector


class WrappedTiny:
    """The contract: ``layout`` (a ``DenseLayout``) and ``raw_outputs(batch)``."""

    def __init__(self, device: str = "cpu") -> None:
        self.net = load_detector("tiny", device).at_input_size((480, 288))
        self.layout: DenseLayout = self.net.layout  # input size [px], class names, strides, anchors

    def raw_outputs(self, batch: np.ndarray) -> list[np.ndarray]:
        """``batch``: (B, 288, 480, 3) uint8 RGB, already resized to the layout's input -> one raw grid per layout
        grid, finest first, (B, K * (5 + C), rows, cols) logits in the channel order of detectors/layout.py."""
        return self.net.raw_outputs(batch)
