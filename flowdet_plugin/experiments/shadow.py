"""Shadow run: every system of the Hybrid experiments on the same held-out frames.

Per frame it runs each ODN once, gathers its candidates at the lowest threshold any system uses
(c_th / (1 + e^2)), and decodes them for each system (``Candidates.passing`` gives exactly what
decoding at that threshold gives). Systems, docs/design.md §4.1:

- ``odn``: the detector at c_th;  ``hybrid``: per-cell thresholds from an OFEN and a variant
  (ODN at c_th on a clip's first frame, as ``HybridDetector`` does);
- controls: ``odn_uniform`` at c_th / (1 + e) (what ``paper`` gives a static cell) and
  ``odn_same_mean`` at the mean cell threshold of each Hybrid run;
- ceilings (they use ground truth): ``oracle_cells``, the floor threshold exactly in the cells
  with a candidate that localises a required object (no per-cell threshold finds more at that
  floor); ``oracle_centre_cells``, the floor only in cells holding an object's box centre (a
  literal reading of "cells that hold an object", which is no ceiling for a YOLO-style head that
  also predicts an object from the neighbouring cells); and ``odn_ranking`` (c = 0.01, the
  detector's whole ranking, for mAP).

It also accumulates each OFEN's end-point error against the renderer's flow and how well each
variant's thresholds separate object cells from the rest (``SeparationStats``).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from flowdet_plugin.common.progress import progress
from flowdet_plugin.detectors.dense import Candidates
from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.experiments.config import HybridExperimentConfig
from flowdet_plugin.flow.errors import EndPointError
from flowdet_plugin.flow.estimators import make_estimator, to_frame_size
from flowdet_plugin.hybrid.flow_map import threshold_maps
from flowdet_plugin.scoring.coco_format import CocoBuilder
from flowdet_plugin.scoring.matching import IOU_MATCH, frame_boxes, iou_matrix
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.evaluate import MAP_THRESHOLD
from flowdet_plugin.types import Detections, Frame
from scenarios.catalogue import load_scenario

SEPARATION_BINS = 500


@dataclass(frozen=True, kw_only=True)
class System:
    """One way of turning dense outputs into detections; ``label`` names it in every table."""

    model: str
    kind: str  # odn | hybrid | odn_uniform | odn_same_mean | oracle_centre_cells | oracle_cells | odn_ranking
    ofen: str | None = None
    variant: str | None = None

    @property
    def hybrid_label(self) -> str:
        """The label of the Hybrid system of this model, OFEN and variant (``model+ofen:variant``)."""
        return f"{self.model}+{self.ofen}:{self.variant}"

    @property
    def label(self) -> str:
        """The system's name in every table, by kind."""
        return {
            "odn": self.model,
            "hybrid": self.hybrid_label,
            "odn_uniform": f"{self.model} @ c/(1+e)",
            "odn_same_mean": f"{self.model} @ mean of {self.hybrid_label}",
            "oracle_centre_cells": f"{self.model} oracle centre cells",
            "oracle_cells": f"{self.model} oracle-cells",
            "odn_ranking": f"{self.model} @ {MAP_THRESHOLD} (ranking)",
        }[self.kind]


@dataclass(frozen=True, kw_only=True)
class FrameInfo:
    """What scoring needs of one frame: its COCO image id, regime and boxes [px]."""

    image_id: int
    regime: str
    required: np.ndarray
    ignore: np.ndarray


class SeparationStats:
    """Histograms of cell thresholds in cells with / without a ground-truth object centre, per regime.

    ``compute()`` gives, per regime, the median threshold of each kind of cell and the AUC
    P(threshold of an object cell < that of another cell) (ties count half): 0.5 means the flow
    map does not tell object cells apart, 1.0 means it always lowers them more.
    """

    def __init__(self, c_th: float) -> None:
        self.edges = np.linspace(0.0, c_th * (1 + 1e-6), SEPARATION_BINS + 1)
        self.hist: dict[tuple[str, bool], np.ndarray] = defaultdict(lambda: np.zeros(SEPARATION_BINS, np.int64))

    def update(self, maps: list[np.ndarray], object_cells: list[np.ndarray], regime: str) -> None:
        """Adds one frame's cell thresholds to the regime's histograms (per grid: a threshold map, its object cells)."""
        for m, obj in zip(maps, object_cells):
            for is_object in (True, False):
                values = m[obj] if is_object else m[~obj]
                self.hist[(regime, is_object)] += np.histogram(values, self.edges)[0]

    def _median(self, h: np.ndarray) -> float | None:
        if not h.sum():
            return None
        i = int(np.searchsorted(np.cumsum(h), h.sum() / 2.0))
        return round(float(0.5 * (self.edges[i] + self.edges[i + 1])), 4)

    @staticmethod
    def _auc(objects: np.ndarray, others: np.ndarray) -> float | None:
        if not objects.sum() or not others.sum():
            return None
        higher = others[::-1].cumsum()[::-1] - others  # others strictly above each bin
        return round(float((objects * (higher + 0.5 * others)).sum() / (objects.sum() * others.sum())), 4)

    def compute(self) -> dict:
        """Per regime and overall: cell counts, median threshold of object and other cells, and the AUC."""
        out = {}
        for regime in sorted({r for r, _ in self.hist} | {"overall"}):
            if regime == "overall":
                obj = sum((h for (r, o), h in self.hist.items() if o), np.zeros(SEPARATION_BINS, np.int64))
                oth = sum((h for (r, o), h in self.hist.items() if not o), np.zeros(SEPARATION_BINS, np.int64))
            else:
                obj, oth = self.hist[(regime, True)], self.hist[(regime, False)]
            out[regime] = {
                "object_cells": int(obj.sum()),
                "other_cells": int(oth.sum()),
                "median_threshold_object": self._median(obj),
                "median_threshold_other": self._median(oth),
                "auc_object_lower": self._auc(obj, oth),
            }
        return out


@dataclass(kw_only=True)
class ShadowRun:
    """Detections of every system on every frame, plus flow error and separation per OFEN."""

    config: HybridExperimentConfig
    coco: CocoBuilder = field(default_factory=lambda: CocoBuilder("flowdet Hybrid shadow run"))
    frames: list[FrameInfo] = field(default_factory=list)
    systems: dict[str, System] = field(default_factory=dict)
    outputs: dict[str, list[Detections]] = field(default_factory=lambda: defaultdict(list))
    mean_thresholds: dict[str, float] = field(default_factory=dict)
    separation: dict[str, dict] = field(default_factory=dict)
    flow_epe: dict[str, dict] = field(default_factory=dict)
    flow_frames: int = 0

    def record(self, system: System, dets: Detections) -> None:
        """Appends ``system``'s detections of the current frame, registering the system under its label."""
        self.systems.setdefault(system.label, system)
        self.outputs[system.label].append(dets)


def object_centre_cells(frame: Frame, required: np.ndarray, grid_shapes: list[tuple[int, int]]) -> list[np.ndarray]:
    """Per grid, a (rows, cols) bool map of the cells that hold a required object's box centre."""
    h, w = frame.rgb.shape[:2]
    cx = 0.5 * (required[:, 0] + required[:, 2])
    cy = 0.5 * (required[:, 1] + required[:, 3])
    cells = []
    for rows, cols in grid_shapes:
        m = np.zeros((rows, cols), bool)
        m[np.clip((cy * rows / h).astype(int), 0, rows - 1), np.clip((cx * cols / w).astype(int), 0, cols - 1)] = True
        cells.append(m)
    return cells


def matching_cell_thresholds(
    cands: Candidates, required: np.ndarray, grid_shapes: list[tuple[int, int]], *, floor: float, c_th: float
) -> list[np.ndarray]:
    """Ceiling of any per-cell threshold: ``floor`` exactly in the cells with a candidate that
    localises a required object (IoU >= 0.5), c_th elsewhere (uses ground truth; diagnostic only)."""
    maps = [np.full(shape, c_th, np.float32) for shape in grid_shapes]
    if len(required) and cands.scores.size:
        hit = iou_matrix(cands.boxes.astype(np.float64), required).max(axis=1) >= IOU_MATCH
        for g, r, c in zip(cands.grid[hit], cands.rows[hit], cands.cols[hit]):
            maps[g][r, c] = floor
    return maps


class _Collector:
    """Accumulates a ShadowRun frame by frame (``collect`` drives it)."""

    def __init__(self, config: HybridExperimentConfig) -> None:
        self.config, self.c_th = config, config.c_th
        self.floor = config.c_th / (1.0 + np.e**2)  # the lowest threshold any system uses
        self.models = {name: open_detector(name) for name in config.models}
        self.estimators = {name: make_estimator(name) for name in config.estimators}
        self.shapes = {
            name: [tuple(m.layout.grid_shape(g)) for g in range(len(m.layout.grids))] for name, m in self.models.items()
        }
        self.run = ShadowRun(config=config)
        self.epe = {name: EndPointError() for name in self.estimators}
        self.separation = {(e, v): SeparationStats(self.c_th) for e in self.estimators for v in config.variants}
        self.threshold_sums: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
        self.stash: dict[str, list[Candidates]] = defaultdict(list)  # per model, per frame: for the same-mean controls

    def frame(self, frame: Frame, previous: Frame | None) -> None:
        """Every system on one frame; ``previous`` is the clip's frame before it (None at the start)."""
        image_id = self.run.coco.add(
            frame, f"{frame.scenario}_s{frame.seed}/{frame.index:06d}.png", image_id=len(self.run.coco.images) + 1
        )
        required, ignore = frame_boxes(frame)
        self.run.frames.append(
            FrameInfo(image_id=image_id, regime=frame.regime.value, required=required, ignore=ignore)
        )
        consecutive = previous is not None and previous.index + 1 == frame.index
        flows = (
            {name: est.working_flow(previous, frame) for name, est in self.estimators.items()} if consecutive else {}
        )
        if flows:
            self.run.flow_frames += 1
        for name, flow in flows.items():
            self.epe[name].update(
                to_frame_size(flow, frame), previous.flow, previous.instance_ids, regime=frame.regime.value
            )
        shared_maps: dict[tuple, list[np.ndarray]] = {}  # models with the same grids share the maps
        for model_name, model in self.models.items():
            grids = model.dense(frame.rgb)
            cands = Candidates.gather(grids, self.floor)
            self.stash[model_name].append(cands)
            cells = object_centre_cells(frame, required, self.shapes[model_name])
            self._odn_systems(model_name, model, grids, cands, cells, required)
            self._hybrid_systems(
                model_name, model, cands, cells=cells, flows=flows, shared_maps=shared_maps, regime=frame.regime.value
            )

    def _odn_systems(
        self, model_name: str, model, grids, cands: Candidates, cells: list[np.ndarray], required: np.ndarray
    ) -> None:
        names, c_th, floor = model.layout.class_names, self.c_th, self.floor
        self.run.record(System(model=model_name, kind="odn"), cands.passing(c_th).suppress(names))
        self.run.record(
            System(model=model_name, kind="odn_uniform"), cands.passing(c_th / (1.0 + np.e)).suppress(names)
        )
        centre_oracle = [np.where(c, floor, c_th).astype(np.float32) for c in cells]
        self.run.record(
            System(model=model_name, kind="oracle_centre_cells"), cands.passing(centre_oracle).suppress(names)
        )
        oracle = matching_cell_thresholds(cands, required, self.shapes[model_name], floor=floor, c_th=c_th)
        self.run.record(System(model=model_name, kind="oracle_cells"), cands.passing(oracle).suppress(names))
        self.run.record(System(model=model_name, kind="odn_ranking"), model.decode(grids, MAP_THRESHOLD))

    def _hybrid_systems(
        self,
        model_name: str,
        model,
        cands: Candidates,
        *,
        cells: list[np.ndarray],
        flows: dict,
        shared_maps: dict,
        regime: str,
    ) -> None:
        names = model.layout.class_names
        for est_name in self.estimators:
            for variant in self.config.variants:
                system = System(model=model_name, kind="hybrid", ofen=est_name, variant=variant)
                if est_name not in flows:
                    self.run.record(system, cands.passing(self.c_th).suppress(names))  # first frame: ODN fallback
                    continue
                key = (est_name, variant, tuple(self.shapes[model_name]))
                if key not in shared_maps:
                    shared_maps[key] = threshold_maps(
                        flows[est_name], self.shapes[model_name], self.c_th, variant=variant
                    )
                maps = shared_maps[key]
                self.run.record(system, cands.passing(maps).suppress(names))
                acc = self.threshold_sums[system.label]
                acc[0] += float(sum(m.sum(dtype=np.float64) for m in maps))
                acc[1] += sum(m.size for m in maps)
                if model_name == self.config.models[0]:
                    self.separation[(est_name, variant)].update(maps, cells, regime)

    def finish(self) -> ShadowRun:
        """Add the same-mean controls (they need each Hybrid run's mean threshold) and the summaries."""
        run = self.run
        run.mean_thresholds = {label: total / count for label, (total, count) in self.threshold_sums.items()}
        for model_name, model in self.models.items():
            for est_name in self.estimators:
                for variant in self.config.variants:
                    mean = run.mean_thresholds.get(
                        System(model=model_name, kind="hybrid", ofen=est_name, variant=variant).label
                    )
                    if mean is None:
                        continue
                    control = System(model=model_name, kind="odn_same_mean", ofen=est_name, variant=variant)
                    for cands in self.stash[model_name]:
                        run.record(control, cands.passing(mean).suppress(model.layout.class_names))
        run.separation = {f"{e}:{v}": s.compute() for (e, v), s in self.separation.items()}
        run.flow_epe = {name: acc.compute() for name, acc in self.epe.items()}
        return run


def collect(config: HybridExperimentConfig) -> ShadowRun:
    """Render the configured clips with ground-truth flow and run every system on every frame."""
    collector = _Collector(config)
    for clip_ref in config.clips:
        clip = SimulatedClip(load_scenario(clip_ref.scenario), seed=clip_ref.seed, frames=config.frames, with_flow=True)
        previous: Frame | None = None
        for frame in progress(
            clip,
            total=clip.rendered_count,
            desc=f"shadow run {clip_ref.scenario} s{clip_ref.seed}",
            unit="frame",
        ):
            collector.frame(frame, previous)
            previous = frame
    return collector.finish()
