"""The two registered detector designs: ``tiny`` (real-time ODN, YOLOv3-tiny's role) and ``complex``
(the accurate one, YOLOv3's role). ``tiny`` reads the 640x384 camera frame as it is; ``complex``
reads it up-sampled to 800x480, so a far vehicle covers 1.56 times the pixels of the stride-8 grid.
Both predict on strides 8, 16 and 32 with three anchors per cell, fitted to the training boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

from flowdet_plugin.detectors.network import ArchSpec

STRIDES = (8, 16, 32)
ANCHORS_PER_CELL = 3


@dataclass(frozen=True)
class Design:
    """A registered detector design: network shape, input size (w, h) [px] and output strides [px]."""

    arch: ArchSpec
    input_size: tuple[int, int]  # (w, h) [px]
    strides: tuple[int, ...] = STRIDES


DESIGNS = {
    "tiny": Design(ArchSpec(widths=(8, 16, 32, 96, 192), depths=(0, 0, 1, 1, 1), neck=48), (640, 384)),
    "complex": Design(ArchSpec(widths=(16, 32, 80, 160, 320), depths=(0, 1, 2, 2, 1), neck=96), (800, 480)),
}
