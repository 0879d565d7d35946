"""Flow-map processing (the paper's Algorithm 1): dense flow -> one confidence-threshold map per grid.

Steps, vectorised and O(MN) (docs/design.md §4.1):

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
    """Exact median of a finite, non-negative array (magnitudes, deviations) by selection.

    Non-negative IEEE floats order like their bit patterns read as integers, and numpy's integer
    selection is about 3x faster than its float one (no NaN handling): 0.16 ms at 640x384.
    """
    flat = np.ascontiguousarray(values, np.float32).ravel()
    n = flat.size
    part = np.partition(flat.view(np.int32), n // 2).view(np.float32)
    upper = float(part[n // 2])
    return upper if n % 2 else 0.5 * (float(part[: n // 2].max()) + upper)


def flow_magnitude(flow: np.ndarray) -> np.ndarray:
    """|flow| [px] with non-finite entries replaced by the median finite magnitude (0 if none)."""
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise ValueError(f"flow: expected an HxWx2 array, got shape {flow.shape}")
    mag = np.abs(np.ascontiguousarray(flow, np.float32).view(np.complex64)[..., 0])  # hypot, 5x cv2.split + magnitude
    if not (np.isfinite(mag.min()) and np.isfinite(mag.max())):  # NaN propagates through min / max
        finite = np.isfinite(mag)
        mag = np.where(finite, mag, median(mag[finite]) if finite.any() else 0.0).astype(np.float32)
    return mag


def normalise(mag: np.ndarray, variant: Variant) -> np.ndarray:
    """Eq. 2: subtract the minimum (``paper``) or scale to [0, 1] (``minmax``)."""
    lo, span = _normalisation(mag, variant)
    return (mag - lo) / span


def _normalisation(mag: np.ndarray, variant: Variant) -> tuple[float, float]:
    """Eq. 2 as an affine map F -> (F - lo) / span."""
    lo = float(mag.min())
    span = float(mag.max()) - lo if variant == "minmax" else 1.0
    return lo, span if span > 0 else 1.0  # a flat field maps to zeros either way


def deviation(mag: np.ndarray) -> np.ndarray:
    """Eq. 3: |F - median(F)|."""
    return cv2.absdiff(mag, median(mag))


def resize_clamped(
    values: np.ndarray, shape: tuple[int, int], value_range: tuple[float, float] | None = None
) -> np.ndarray:
    """Bicubic resize to (rows, cols), clamped to the input's range (bicubic overshoots).

    ``value_range`` (min, max) of ``values`` may be passed in when several grids share one map.
    """
    rows, cols = shape
    lo, hi = value_range if value_range is not None else (float(values.min()), float(values.max()))
    out = cv2.resize(values.astype(np.float32, copy=False), (cols, rows), interpolation=cv2.INTER_CUBIC)
    return np.clip(out, lo, hi)


def motion_map(flow: np.ndarray, variant: Variant) -> np.ndarray:
    """Per-pixel input of Eq. 5: sigmoid(Eq. 3(Eq. 2(|flow|))) for ``paper`` / ``minmax``; g for ``calibrated``."""
    if variant not in VARIANTS:
        raise ValueError(f"flow-map variant: expected one of {VARIANTS}, got {variant!r}")
    mag = flow_magnitude(flow)
    d = deviation(mag)
    if variant == "calibrated":
        tau = max(MAD_TO_SIGMA * 3.0 * median(d), TAU_MIN_PX)
        cv2.subtract(d, tau, dst=d)
        cv2.max(d, 0.0, dst=d)
        return cv2.multiply(d, 1.0 / tau, dst=d)  # g = max(d - tau, 0) / tau
    # Eq. 2 is affine and increasing, so Eq. 3 after it is |F - median(F)| / span: one median.
    f = d
    if variant == "minmax":
        f *= np.float32(1.0 / _normalisation(mag, variant)[1])
    cv2.multiply(f, -1.0, dst=f)
    cv2.exp(f, dst=f)
    cv2.add(f, 1.0, dst=f)
    return cv2.divide(1.0, f, dst=f)  # Eq. 4: 1 / (1 + exp(-f))


def threshold_maps(
    flow: np.ndarray, grid_shapes: Sequence[tuple[int, int]], c_th: float = 0.5, *, variant: Variant = "paper"
) -> list[np.ndarray]:
    """One (rows, cols) confidence-threshold map per detector grid from a dense forward flow."""
    if not 0.0 < c_th <= 1.0:
        raise ValueError(f"c_th: expected a confidence in (0, 1], got {c_th}")
    m = motion_map(flow, variant)
    value_range = (float(m.min()), float(m.max()))
    maps = []
    for shape in grid_shapes:
        f = resize_clamped(m, shape, value_range)
        if variant == "calibrated":
            c = np.maximum(
                2.0 * c_th / (1.0 + np.exp(np.minimum(2.0 * f, 80.0))), c_th / (1.0 + np.e**2)
            )  # exp(80) ~ 1e35: no overflow
        else:
            c = c_th / (1.0 + np.exp(2.0 * f))  # Eq. 5
        maps.append(c.astype(np.float32))
    return maps
