"""The lead vehicle as the ego sees it: picked from the detections, tracked over frames.

``pick_lead`` keeps the detections whose ground point lies in the ego's lane (|lateral| below
``half_lane_m``) ahead of the ego and returns the nearest one's bumper gap. ``LeadTracker`` runs an
alpha-beta filter on that gap over the *capture* times of the results it receives (they arrive
late), gates out jumps, drops the track after ``timeout_s`` without a measurement, and predicts
gap and gap rate at any later time (``estimate(t)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdet_plugin.closedloop.geometry import box_ranges
from flowdet_plugin.types import CameraModel, EgoState

EGO_LENGTH = 5.0  # [m] highway-env's vehicle length: the ego's centre is 2.5 m behind its front bumper


def pick_lead(
    camera: CameraModel, ego: EgoState, boxes: np.ndarray, *, half_lane_m: float = 1.6, ego_length: float = EGO_LENGTH
) -> float | None:
    """Bumper gap [m] to the nearest detected vehicle in the ego's lane, or None."""
    gaps = [
        r.forward - ego_length / 2
        for r in box_ranges(camera, ego, boxes)
        if r is not None and r.forward > ego_length / 2 and abs(r.lateral) < half_lane_m
    ]
    return min(gaps) if gaps else None


@dataclass(frozen=True)
class LeadEstimate:
    """The tracked lead: bumper gap [m] and its rate [m/s] (negative: closing)."""

    gap_m: float  # bumper to bumper [m]
    rate_mps: float  # d gap / dt [m/s]; negative = closing


class LeadTracker:
    """Alpha-beta filter on the lead gap [m]; see the module docstring."""

    def __init__(self, alpha: float = 0.5, beta: float = 0.2, gate_m: float = 8.0, *, timeout_s: float = 1.0) -> None:
        if not (0 < alpha <= 1 and 0 <= beta <= 1):
            raise ValueError(f"lead tracker: alpha in (0, 1] and beta in [0, 1], got {alpha}, {beta}")
        self.alpha, self.beta, self.gate_m, self.timeout_s = alpha, beta, gate_m, timeout_s
        self.reset()

    def reset(self) -> None:
        """Drops the track: no gap, zero rate."""
        self._gap: float | None = None
        self._rate = 0.0
        self._t = 0.0

    def update(self, t_capture: float, gap_m: float | None) -> None:
        """A result captured at ``t_capture`` [s] saw the lead at ``gap_m`` (None: no lead seen)."""
        if self._gap is not None and t_capture - self._t > self.timeout_s:
            self.reset()
        if gap_m is None:
            return
        if self._gap is None:
            self._gap, self._rate, self._t = float(gap_m), 0.0, t_capture
            return
        dt = t_capture - self._t
        predicted = self._gap + self._rate * dt
        residual = gap_m - predicted
        if abs(residual) > self.gate_m + 0.3 * predicted:  # another vehicle (a cut-in, or the old lead left)
            self._gap, self._rate, self._t = float(gap_m), 0.0, t_capture
            return
        self._gap = predicted + self.alpha * residual
        if dt > 0:
            self._rate += self.beta * residual / dt
        self._t = t_capture

    def estimate(self, t: float) -> LeadEstimate | None:
        """Gap and rate predicted at ``t`` [s] (>= the last capture time), or None without a track."""
        if self._gap is None or t - self._t > self.timeout_s + 1.0:
            return None
        return LeadEstimate(max(0.0, self._gap + self._rate * (t - self._t)), self._rate)
