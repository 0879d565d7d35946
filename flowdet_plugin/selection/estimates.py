"""Run-time estimates per action (docs/design.md §4.2: only what is known at run time, never ground truth).

p_hat(a): mean cycle time [s] of the last ``window`` frames that ran ``a``; P_hat(a): the
performance weight times the mean number of objects it detected on them (Eq. 9). An action not yet
run borrows the prior given at construction (e.g. the latency profile's estimate).
"""

from __future__ import annotations

from collections import deque


class ActionEstimate:
    """Sliding-window means of cycle time [s] and detected-object count for one action."""

    def __init__(self, prior_cycle_s: float, prior_detections: float = 0.0, window: int = 30) -> None:
        if window < 1:
            raise ValueError(f"estimate window: expected >= 1 frames, got {window}")
        self.prior_cycle_s, self.prior_detections = float(prior_cycle_s), float(prior_detections)
        self._cycles: deque[float] = deque(maxlen=window)
        self._counts: deque[int] = deque(maxlen=window)

    def observe(self, cycle_s: float, detections: int) -> None:
        """Adds a frame that ran the action: its cycle time [s] and the objects it detected."""
        self._cycles.append(float(cycle_s))
        self._counts.append(int(detections))

    @property
    def cycle_s(self) -> float:
        """p_hat(a): mean cycle time over the window [s], else the prior."""
        return sum(self._cycles) / len(self._cycles) if self._cycles else self.prior_cycle_s

    @property
    def observed(self) -> bool:
        """Whether the action has run at least once."""
        return bool(self._cycles)

    @property
    def detections(self) -> float:
        """Mean detected-object count over the window, else the prior."""
        return sum(self._counts) / len(self._counts) if self._counts else self.prior_detections
