"""End-point error of a flow estimate against the renderer's ground truth, split the way docs/design.md §3 asks.

EPE = |estimate - truth| [px] per pixel where the truth is defined (finite). Accumulated as sums and
counts, overall, per ego regime, per ground-truth magnitude band, and on vehicle versus background
pixels (``instance_ids >= 0`` marks a vehicle).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

MAGNITUDE_BANDS = ((0.0, 1.0), (1.0, 3.0), (3.0, 10.0), (10.0, 30.0), (30.0, float("inf")))  # [px / frame]


def band_name(lo: float, hi: float) -> str:
    """Label of a flow-magnitude band, e.g. ``1-3 px`` or ``>=30 px``."""
    return f">={lo:g} px" if hi == float("inf") else f"{lo:g}-{hi:g} px"


class EndPointError:
    """Accumulates EPE over frames; ``compute()`` gives mean EPE [px] and pixel counts per subset."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """Clears the accumulated sums and pixel counts."""
        self._sum: dict[str, float] = defaultdict(float)
        self._count: dict[str, int] = defaultdict(int)

    def _add(self, key: str, epe: np.ndarray, mask: np.ndarray) -> None:
        self._sum[key] += float(epe[mask].sum(dtype=np.float64))
        self._count[key] += int(mask.sum())

    def update(self, estimate: np.ndarray, truth: np.ndarray, instance_ids: np.ndarray, *, regime: str) -> None:
        """Adds one frame's EPE, per subset, over the pixels where both flows are finite.

        ``estimate`` and ``truth`` are HxWx2 [px], ``instance_ids`` HxW; ``regime`` names the frame's ego regime.
        """
        if estimate.shape != truth.shape or truth.shape[:2] != instance_ids.shape:
            raise ValueError(
                f"flow shapes differ: estimate {estimate.shape}, truth {truth.shape}, instance ids {instance_ids.shape}"
            )
        valid = np.isfinite(truth).all(axis=2) & np.isfinite(estimate).all(axis=2)
        epe = np.where(valid, np.linalg.norm(np.nan_to_num(estimate - truth), axis=2), 0.0)
        magnitude = np.linalg.norm(np.nan_to_num(truth), axis=2)
        vehicle = instance_ids >= 0
        self._add("overall", epe, valid)
        self._add(f"regime:{regime}", epe, valid)
        self._add("vehicle", epe, valid & vehicle)
        self._add("background", epe, valid & ~vehicle)
        for lo, hi in MAGNITUDE_BANDS:
            self._add(f"band:{band_name(lo, hi)}", epe, valid & (magnitude >= lo) & (magnitude < hi))

    def compute(self) -> dict:
        """Mean EPE [px] and pixel count overall, on vehicles, on background, per regime and per band."""

        def entry(key: str) -> dict:
            n = self._count.get(key, 0)
            return {"epe_px": round(self._sum[key] / n, 4) if n else None, "pixels": n}

        keys = sorted(self._count)
        return {
            "overall": entry("overall"),
            "vehicle": entry("vehicle"),
            "background": entry("background"),
            "per_regime": {k.split(":", 1)[1]: entry(k) for k in keys if k.startswith("regime:")},
            "per_magnitude": {band_name(lo, hi): entry(f"band:{band_name(lo, hi)}") for lo, hi in MAGNITUDE_BANDS},
        }
