"""Dense per-cell outputs and their decoding: threshold (scalar or per-cell map), then class-aware NMS.

``DenseGrid`` holds, for one image and one output grid, every cell's every anchor candidate
(confidence, class, box in image pixels) before any threshold. ``decode`` keeps the candidates
whose confidence reaches the threshold of their cell and runs NMS. A per-cell threshold map
(one ``rows x cols`` array per grid, as Hybrid passes in) applies to all anchors of its cell.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flowdet_plugin.detectors.layout import BOX_FIELDS, DenseLayout
from flowdet_plugin.scoring.matching import iou_matrix
from flowdet_plugin.types import Detections

NMS_IOU = 0.2  # paper default
MAX_CANDIDATES = 2000  # highest-confidence candidates that enter NMS
MAX_DETECTIONS = 300
# The ranked list AP is computed on (COCO's convention, as its reference detectors report): every candidate
# whose confidence reaches the floor, through the same NMS, the highest 100 per image.
SCORE_FLOOR = 0.05
MAX_RANKED = 100

Thresholds = float | Sequence[np.ndarray]


@dataclass(frozen=True)
class DenseGrid:
    """All candidates of one output grid for one image.

    ``confidence`` (rows, cols, K) in [0, 1]; ``class_ids`` (rows, cols, K) best class;
    ``boxes`` (rows, cols, K, 4) xyxy [px] in the *image* (not network-input) frame.
    """

    confidence: np.ndarray
    class_ids: np.ndarray
    boxes: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return self.confidence.shape[:2]


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic


def decode_raw(raw: Sequence[np.ndarray], layout: DenseLayout, image_size: tuple[int, int]) -> list[DenseGrid]:
    """Raw network grids of one image -> DenseGrids with boxes in an image of ``image_size`` (w, h) [px].

    ``raw[g]`` is ``(K * (5 + C), rows, cols)`` (one batch element), in the channel order of
    ``layout`` (see ``flowdet_plugin.detectors.layout``).
    """
    if len(raw) != len(layout.grids):
        raise ValueError(f"expected {len(layout.grids)} output grids, got {len(raw)}")
    sx, sy = image_size[0] / layout.input_width, image_size[1] / layout.input_height
    grids = []
    for g, (values, spec) in enumerate(zip(raw, layout.grids)):
        rows, cols = layout.grid_shape(g)
        expected = (layout.channels(g), rows, cols)
        if values.shape != expected:
            raise ValueError(f"output grid {g}: expected shape {expected}, got {tuple(values.shape)}")
        k = spec.num_anchors
        v = _sigmoid(np.asarray(values, np.float32).reshape(k, BOX_FIELDS + layout.num_classes, rows, cols))
        anchors = np.asarray(spec.anchors, np.float32)[:, :, None, None]  # (K, 2, 1, 1)
        col, row = np.meshgrid(np.arange(cols, dtype=np.float32), np.arange(rows, dtype=np.float32))
        cx = (2.0 * v[:, 0] - 0.5 + col) * spec.stride
        cy = (2.0 * v[:, 1] - 0.5 + row) * spec.stride
        w = (2.0 * v[:, 2]) ** 2 * anchors[:, 0]
        h = (2.0 * v[:, 3]) ** 2 * anchors[:, 1]
        boxes = np.stack([(cx - w / 2) * sx, (cy - h / 2) * sy, (cx + w / 2) * sx, (cy + h / 2) * sy], axis=-1)
        cls = v[:, BOX_FIELDS:]
        grids.append(
            DenseGrid(
                confidence=(v[:, 4] * cls.max(axis=1)).transpose(1, 2, 0),
                class_ids=cls.argmax(axis=1).transpose(1, 2, 0),
                boxes=boxes.transpose(1, 2, 0, 3),
            )
        )
    return grids


def _threshold_maps(grids: Sequence[DenseGrid], thresholds: Thresholds) -> list[np.ndarray]:
    if np.isscalar(thresholds):
        return [np.full(g.shape, float(thresholds), np.float32) for g in grids]
    maps = list(thresholds)
    if len(maps) != len(grids):
        raise ValueError(f"thresholds: expected one map per output grid ({len(grids)}), got {len(maps)}")
    for i, (m, g) in enumerate(zip(maps, grids)):
        if np.shape(m) != g.shape:
            raise ValueError(f"thresholds[{i}]: expected shape {g.shape} (rows, cols), got {np.shape(m)}")
    return [np.asarray(m, np.float32) for m in maps]


def nms(boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, *, iou_threshold: float = NMS_IOU) -> np.ndarray:
    """Greedy class-aware NMS: indices kept, highest score first.

    A box is suppressed by a higher-scoring box *of the same class* with IoU > ``iou_threshold``.
    Classes are separated by shifting each class's boxes to its own region of the plane, so one
    pass handles all classes; each kept box costs one vectorised IoU row.
    """
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    span = float(np.abs(boxes).max()) + 1.0
    shifted = boxes + (class_ids.astype(np.float64) * 2.0 * span)[:, None]
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        best = order[0]
        keep.append(best)
        rest = order[1:]
        order = rest[iou_matrix(shifted[best : best + 1], shifted[rest])[0] <= iou_threshold]
    return np.asarray(keep, np.int64)


@dataclass(frozen=True, kw_only=True)
class Candidates:
    """Candidates of one image that passed a threshold, flattened over grids, cells and anchors.

    Gathering once at a floor and then selecting with ``passing`` gives exactly what decoding at
    any threshold >= the floor gives (order included), so experiments can score many threshold
    maps from one network pass.
    """

    grid: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    anchors: np.ndarray
    scores: np.ndarray
    class_ids: np.ndarray
    boxes: np.ndarray

    @classmethod
    def gather(cls, grids: Sequence[DenseGrid], thresholds: Thresholds) -> Candidates:
        """Every candidate whose confidence reaches the threshold of its cell."""
        parts = []
        for g, (grid, thr) in enumerate(zip(grids, _threshold_maps(grids, thresholds))):
            rows, cols, anchors = np.nonzero(grid.confidence >= thr[:, :, None])
            parts.append(
                (
                    np.full(rows.size, g),
                    rows,
                    cols,
                    anchors,
                    grid.confidence[rows, cols, anchors],
                    grid.class_ids[rows, cols, anchors],
                    grid.boxes[rows, cols, anchors].reshape(-1, 4),
                )
            )
        grid, rows, cols, anchors, scores, class_ids, boxes = (np.concatenate(p) for p in zip(*parts))
        return cls(grid=grid, rows=rows, cols=cols, anchors=anchors, scores=scores, class_ids=class_ids, boxes=boxes)

    def passing(self, thresholds: float | Sequence[np.ndarray]) -> Candidates:
        """The subset that reaches a scalar threshold or its cell's value in one map per grid."""
        if np.isscalar(thresholds):
            keep = self.scores >= float(thresholds)
        else:
            cell_threshold = np.empty(self.scores.size, np.float32)
            for g, m in enumerate(thresholds):
                sel = self.grid == g
                cell_threshold[sel] = np.asarray(m)[self.rows[sel], self.cols[sel]]
            keep = self.scores >= cell_threshold
        return Candidates(
            grid=self.grid[keep],
            rows=self.rows[keep],
            cols=self.cols[keep],
            anchors=self.anchors[keep],
            scores=self.scores[keep],
            class_ids=self.class_ids[keep],
            boxes=self.boxes[keep],
        )

    def suppress(
        self, class_names: Sequence[str], nms_iou: float = NMS_IOU, max_detections: int = MAX_DETECTIONS
    ) -> Detections:
        """The highest ``MAX_CANDIDATES`` through class-aware NMS, as Detections."""
        if not self.scores.size:
            return Detections.empty(tuple(class_names))
        fields = (self.grid, self.rows, self.cols, self.anchors, self.scores, self.class_ids, self.boxes)
        if self.scores.size > MAX_CANDIDATES:
            top = np.argpartition(-self.scores, MAX_CANDIDATES)[:MAX_CANDIDATES]
            fields = tuple(x[top] for x in fields)
        gi, ri, ci, ai, scores, cls, boxes = fields
        keep = nms(boxes, scores, cls, iou_threshold=nms_iou)[:max_detections]
        return Detections(
            boxes=boxes[keep].astype(np.float32),
            scores=scores[keep].astype(np.float32),
            class_ids=cls[keep].astype(np.int64),
            grid=gi[keep].astype(np.int64),
            cells=np.stack([ri[keep], ci[keep]], axis=1).astype(np.int64),
            anchors=ai[keep].astype(np.int64),
            class_names=tuple(class_names),
        )


def ranked_list(grids: Sequence[DenseGrid], class_names: Sequence[str]) -> Detections:
    """The ranked list of one image: candidates >= ``SCORE_FLOOR`` through NMS, at most ``MAX_RANKED``."""
    return Candidates.gather(grids, SCORE_FLOOR).suppress(class_names, max_detections=MAX_RANKED)


def decode(
    grids: Sequence[DenseGrid],
    thresholds: Thresholds,
    class_names: Sequence[str],
    *,
    nms_iou: float = NMS_IOU,
    max_detections: int = MAX_DETECTIONS,
) -> Detections:
    """Keep candidates with ``confidence >= threshold`` of their cell, then class-aware NMS.

    ``thresholds`` is a scalar c_th or one (rows, cols) map per grid, replicated over the
    cell's anchors.
    """
    return Candidates.gather(grids, thresholds).suppress(class_names, nms_iou, max_detections)
