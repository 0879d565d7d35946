"""Flow-map processing (the paper's Algorithm 1): dense flow -> one confidence-threshold map per grid.

Steps, vectorised and O(MN) (DESIGN §4.1):

1. F = |flow| [px / frame]; non-finite vectors (occlusions, sky in ground-truth flow) take the
   median of the finite magnitudes, i.e. they count as "moves like the rest" and change nothing.
2. Eq. 2: ``paper``: F - min(F) (as printed: subtract-min only); ``minmax``: (F - min) / (max - min).
3. Eq. 3: F <- |F - median(F)|.    4. Eq. 4: F <- sigmoid(F).
5. Bicubic resize to each grid (``cv2.INTER_CUBIC``), clamped to the pre-resize range.
6. Eq. 5: c = c_th / (1 + exp(2 F)) per cell (replicated over its anchors by decoding).

Since sigmoid(x >= 0) >= 0.5, ``paper`` and ``minmax`` give every cell a threshold in
(c_th / (1 + e^2), c_th / (1 + e)], about 0.27 c_th even where nothing moves.

``calibrated`` (ours) keeps c_th where the flow is ordinary and lowers it only where motion stands
out: with d = |F - median(F)| [px] and a robust scale tau = max(3 * 1.4826 * MAD(F), TAU_MIN_PX),
g = max(d - tau, 0) / tau, c = max(2 c_th / (1 + exp(2 g)), c_th / (1 + e^2)). A static field
gives c_th everywhere; the floor is the paper's own lowest threshold.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import cv2
import numpy as np

Variant = Literal["paper", "minmax", "calibrated"]
VARIANTS: tuple[str, ...] = ("paper", "minmax", "calibrated")
TAU_MIN_PX = 0.5  # smallest motion deviation [px / frame] that can count as standing out
MAD_TO_SIGMA = 1.4826


def median(values: np.ndarray) -> float:
    """Exact median by selection (np.partition), about 10x faster than ``np.median`` on a frame."""
    flat = values.ravel()
    n = flat.size
    if n % 2:
        return float(np.partition(flat, n // 2)[n // 2])
    part = np.partition(flat, n // 2)  # one selection; a tuple of kth values is several times slower
    return 0.5 * (float(part[: n // 2].max()) + float(part[n // 2]))


def flow_magnitude(flow: np.ndarray) -> np.ndarray:
    """|flow| [px] with non-finite entries replaced by the median finite magnitude (0 if none)."""
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow: expected an HxWx2 array, got shape {flow.shape}")
    flow = flow.astype(np.float32, copy=False)
    mag = cv2.magnitude(np.ascontiguousarray(flow[..., 0]), np.ascontiguousarray(flow[..., 1]))
    finite = np.isfinite(mag)
    if not finite.all():
        mag = np.where(finite, mag, median(mag[finite]) if finite.any() else 0.0).astype(np.float32)
    return mag


def normalise(mag: np.ndarray, variant: Variant) -> np.ndarray:
    """Eq. 2: subtract the minimum (``paper``) or scale to [0, 1] (``minmax``)."""
    lo = float(mag.min())
    if variant == "paper":
        return mag - lo
    span = float(mag.max()) - lo
    return (mag - lo) / span if span > 0 else np.zeros_like(mag)


def deviation(mag: np.ndarray) -> np.ndarray:
    """Eq. 3: |F - median(F)|."""
    return np.abs(mag - median(mag))


def resize_clamped(values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bicubic resize to (rows, cols), clamped to the input's range (bicubic overshoots)."""
    rows, cols = shape
    out = cv2.resize(values.astype(np.float32), (cols, rows), interpolation=cv2.INTER_CUBIC)
    return np.clip(out, float(values.min()), float(values.max()))


def motion_map(flow: np.ndarray, variant: Variant) -> np.ndarray:
    """Per-pixel input of Eq. 5: sigmoid(Eq. 3(Eq. 2(|flow|))) for ``paper`` / ``minmax``; g for ``calibrated``."""
    if variant not in VARIANTS:
        raise ValueError(f"flow-map variant: expected one of {VARIANTS}, got {variant!r}")
    mag = flow_magnitude(flow)
    if variant == "calibrated":
        d = deviation(mag)
        tau = max(MAD_TO_SIGMA * 3.0 * median(d), TAU_MIN_PX)
        return np.maximum(d - tau, 0.0) / tau
    f = deviation(normalise(mag, variant))
    return 1.0 / (1.0 + np.exp(-f))  # Eq. 4


def threshold_maps(flow: np.ndarray, grid_shapes: Sequence[tuple[int, int]], c_th: float = 0.5, variant: Variant = "paper") -> list[np.ndarray]:
    """One (rows, cols) confidence-threshold map per detector grid from a dense forward flow."""
    if not 0.0 < c_th <= 1.0:
        raise ValueError(f"c_th: expected a confidence in (0, 1], got {c_th}")
    m = motion_map(flow, variant)
    maps = []
    for shape in grid_shapes:
        f = resize_clamped(m, shape)
        if variant == "calibrated":
            c = np.maximum(2.0 * c_th / (1.0 + np.exp(2.0 * f)), c_th / (1.0 + np.e**2))
        else:
            c = c_th / (1.0 + np.exp(2.0 * f))  # Eq. 5
        maps.append(c.astype(np.float32))
    return maps
