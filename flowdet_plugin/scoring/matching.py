"""Greedy detection-to-ground-truth matching of one frame (docs/design.md §4.3), class-agnostic.

Detections, highest confidence first, take the unmatched visible ground-truth box of highest IoU
>= ``iou_threshold``. A detection whose best box is already taken is ``overlapped``; one that only
overlaps an ignore region (a vehicle too small or occluded to be required) is ``ignored`` and
counts neither way; the rest are ``false``. Recall = matched boxes / required boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdet_plugin.types import Frame

IOU_MATCH = 0.5


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of xyxy boxes: (len(a), len(b))."""
    if not len(a) or not len(b):
        return np.zeros((len(a), len(b)))
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(2)
    area = lambda x: (x[:, 2] - x[:, 0]) * (x[:, 3] - x[:, 1])  # noqa: E731
    return inter / np.maximum(area(a)[:, None] + area(b)[None] - inter, 1e-9)


@dataclass(frozen=True)
class FrameMatch:
    """Outcome per detection (``status``: correct / overlapped / false / ignored) and per required box."""

    status: list[str]
    gt_matched: np.ndarray  # bool per required ground-truth box

    def counts(self) -> dict[str, int]:
        """Counts of detections by status, of required objects, and of those found."""
        c = {k: self.status.count(k) for k in ("correct", "overlapped", "false", "ignored")}
        return {
            "detections": len(self.status),
            **c,
            "objects": int(len(self.gt_matched)),
            "found": int(self.gt_matched.sum()),
        }


def match_frame(
    boxes: np.ndarray, scores: np.ndarray, required: np.ndarray, *, ignore: np.ndarray, iou_threshold: float = IOU_MATCH
) -> FrameMatch:
    """Match detections (``boxes`` Nx4, ``scores`` N) to ``required`` Mx4 boxes and ``ignore`` Kx4 regions [px]."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    iou = iou_matrix(np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(required, np.float64).reshape(-1, 4))
    iou_ignore = iou_matrix(np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(ignore, np.float64).reshape(-1, 4))
    matched = np.zeros(iou.shape[1], bool)
    status = [""] * len(order)
    for d in order:
        free = np.where(matched, -1.0, iou[d]) if iou.shape[1] else np.zeros(0)
        if free.size and free.max() >= iou_threshold:
            matched[int(free.argmax())] = True
            status[d] = "correct"
        elif iou.shape[1] and iou[d].max() >= iou_threshold:
            status[d] = "overlapped"
        elif iou_ignore.shape[1] and iou_ignore[d].max() >= iou_threshold:
            status[d] = "ignored"
        else:
            status[d] = "false"
    return FrameMatch(status, matched)


def frame_boxes(frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """A frame's required (visible, not ignored) and ignore-region visible boxes, each Nx4 [px]."""
    required = [o.visible_box for o in frame.objects if o.visible_box is not None and not o.ignore]
    ignore = [o.visible_box for o in frame.objects if o.visible_box is not None and o.ignore]
    return np.array(required, np.float64).reshape(-1, 4), np.array(ignore, np.float64).reshape(-1, 4)


def precision_recall(counts: dict[str, int]) -> dict[str, float | None]:
    """Precision = correct / (correct + overlapped + false); recall = found / objects (None when undefined)."""
    scored = counts["correct"] + counts["overlapped"] + counts["false"]
    return {
        "precision": round(counts["correct"] / scored, 4) if scored else None,
        "recall": round(counts["found"] / counts["objects"], 4) if counts["objects"] else None,
    }
