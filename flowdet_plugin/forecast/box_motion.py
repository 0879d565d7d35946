"""Each box's image motion per frame, from a dense flow field: translation and relative size change.

``box_motion(flow, boxes, image_wh)`` reads the forward flow previous -> current (HxWx2 at any
working resolution, vectors in frame pixels, NaN where unknown) inside each box of the current
frame: the median (dx, dy) [px per frame], and the spread of the flow across the box, (median u of
the right half - median u of the left half) / (half the width), likewise for v over the height:
the relative growth per frame (sx, sy) of an object coming closer (> 0) or receding (< 0).
"""

from __future__ import annotations

import numpy as np

MOTION_FIELDS = 4  # dx, dy [px per frame], sx, sy [per frame]


def _median(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else 0.0


def box_motion(flow: np.ndarray, boxes: np.ndarray, image_wh: tuple[int, int]) -> np.ndarray:
    """(N, 4) float32: dx, dy [px / frame], sx, sy [1 / frame] of each xyxy box [frame px]."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    out = np.zeros((len(boxes), MOTION_FIELDS), np.float32)
    if not len(boxes):
        return out
    h, w = flow.shape[:2]
    kx, ky = w / image_wh[0], h / image_wh[1]
    for n, (x0, y0, x1, y1) in enumerate(boxes):
        c0 = int(np.clip(np.floor(x0 * kx), 0, w - 1))
        c1 = int(np.clip(np.ceil(x1 * kx), c0 + 1, w))  # at least one column, inside the image
        r0 = int(np.clip(np.floor(y0 * ky), 0, h - 1))
        r1 = int(np.clip(np.ceil(y1 * ky), r0 + 1, h))
        u, v = flow[r0:r1, c0:c1, 0], flow[r0:r1, c0:c1, 1]
        out[n, 0], out[n, 1] = _median(u), _median(v)
        rows, cols = u.shape
        if cols >= 2:
            out[n, 2] = (_median(u[:, cols // 2 :]) - _median(u[:, : cols // 2])) / ((x1 - x0) / 2.0)
        if rows >= 2:
            out[n, 3] = (_median(v[rows // 2 :]) - _median(v[: rows // 2])) / ((y1 - y0) / 2.0)
    return out
