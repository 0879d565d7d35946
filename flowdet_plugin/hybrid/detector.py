"""Hybrid = ODN + optical flow (OFEN) + flow-map processing: per-cell thresholds from motion.

On each frame it estimates the forward flow previous -> current, turns it into one threshold map
per detector grid (``flow_map.threshold_maps``) and decodes the ODN's dense output with them.
The first frame of a clip, or a frame that does not follow the previous one, has no usable
flow: it falls back to ODN at the scalar c_th and says so (``used_flow = False``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from flowdet_plugin.detectors.dense import Candidates, DenseGrid
from flowdet_plugin.detectors.model import GridModel
from flowdet_plugin.flow.estimators import FlowEstimator
from flowdet_plugin.hybrid.flow_map import Variant, threshold_maps
from flowdet_plugin.types import Detections, Frame


@dataclass(frozen=True, kw_only=True)
class HybridResult:
    """Detections of one frame, whether flow was used, the threshold maps, and stage times [ms]."""

    detections: Detections
    used_flow: bool
    thresholds: list[np.ndarray] | None
    timings_ms: dict[str, float]
    candidates: int = 0  # candidates that passed their cell's threshold (before NMS)
    flow: np.ndarray | None = None  # the flow previous -> this frame it used, at its working size (h, w, 2) [frame px]
    grids: tuple[DenseGrid, ...] = ()  # the network's dense output, before any threshold (for the ranked list)


class HybridDetector:
    """ODN whose per-cell confidence threshold is lowered where the flow says something moves."""

    def __init__(self, odn: GridModel, flow: FlowEstimator, c_th: float = 0.5, *, variant: Variant = "paper") -> None:
        self.odn, self.flow, self.c_th, self.variant = odn, flow, c_th, variant
        self.name = f"{odn.name}+{flow.name}:{variant}"
        self._previous: Frame | None = None

    def reset(self) -> None:
        """Forget the previous frame (start of a new clip)."""
        self._previous = None

    def observe(self, frame: Frame) -> None:
        """Remember a frame that another model processed, so the next call has its previous frame."""
        self._previous = frame

    def __call__(self, frame: Frame) -> HybridResult:
        t0 = time.perf_counter()
        grids = self.odn.dense(frame.rgb)
        t1 = time.perf_counter()
        previous, self._previous = self._previous, frame
        timings = {"odn_ms": (t1 - t0) * 1e3}
        if previous is None or previous.index + 1 != frame.index or previous.rgb.shape != frame.rgb.shape:
            cands = Candidates.gather(grids, self.c_th)
            dets = cands.suppress(self.odn.layout.class_names)
            timings["decode_ms"] = (time.perf_counter() - t1) * 1e3
            return HybridResult(
                detections=dets,
                used_flow=False,
                thresholds=None,
                timings_ms=timings,
                candidates=int(cands.scores.size),
                grids=tuple(grids),
            )
        flow = self.flow.working_flow(previous, frame)  # grids need no frame-size flow
        t2 = time.perf_counter()
        maps = threshold_maps(flow, [g.shape for g in grids], self.c_th, variant=self.variant)
        t3 = time.perf_counter()
        cands = Candidates.gather(grids, maps)
        dets = cands.suppress(self.odn.layout.class_names)
        timings.update(flow_ms=(t2 - t1) * 1e3, flow_map_ms=(t3 - t2) * 1e3, decode_ms=(time.perf_counter() - t3) * 1e3)
        return HybridResult(
            detections=dets,
            used_flow=True,
            thresholds=maps,
            timings_ms=timings,
            candidates=int(cands.scores.size),
            flow=flow,
            grids=tuple(grids),
        )
