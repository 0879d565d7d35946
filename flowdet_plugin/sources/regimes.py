"""Ego regime labels (docs/design.md §4.3): stopped (< 0.5 m/s), moving (> 2 m/s), transition otherwise,
or within 1 s of a change between stopped and moving."""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import Regime

STOPPED_BELOW = 0.5  # [m/s]
MOVING_ABOVE = 2.0  # [m/s]
CHANGE_MARGIN = 1.0  # [s]


def raw_regime(speed: float) -> Regime:
    """Regime of one ego speed [m/s] by the thresholds alone (no margin around changes)."""
    if speed < STOPPED_BELOW:
        return Regime.STOPPED
    if speed > MOVING_ABOVE:
        return Regime.MOVING
    return Regime.TRANSITION


def label_regimes(speeds, fps: float) -> list[Regime]:
    """Regime of each frame of an ego-speed series [m/s] sampled at ``fps``.

    A frame is ``transition`` when its own speed is between the thresholds or when any frame
    within CHANGE_MARGIN seconds (before or after) has a different raw regime.
    """
    raw = [raw_regime(float(s)) for s in speeds]
    codes = np.array([{Regime.STOPPED: 0, Regime.MOVING: 1, Regime.TRANSITION: 2}[r] for r in raw])
    k = int(round(CHANGE_MARGIN * fps))
    labels = []
    for i, r in enumerate(raw):
        window = codes[max(0, i - k) : i + k + 1]
        labels.append(r if np.all(window == codes[i]) else Regime.TRANSITION)
    return labels


def regime_at(speeds, index: int, fps: float) -> Regime:
    """Regime of frame ``index`` given the speed series around it (needs CHANGE_MARGIN of future)."""
    k = int(round(CHANGE_MARGIN * fps))
    start = max(0, index - k)
    return label_regimes(speeds[start : index + k + 1], fps)[index - start]
