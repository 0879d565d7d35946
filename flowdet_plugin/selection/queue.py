"""The compute queue of Eq. 6-8, in frames."""

from __future__ import annotations


class ComputeQueue:
    """Q[t+1] = max(Q[t] + a[t] - b(a[t]), 0), Q[0] = 0 (Eq. 6), with a[t] = w_fps * p[t] (Eq. 8).

    ``a[t]`` counts the camera frames that arrived while the cycle took ``p[t]`` seconds; ``b`` is
    the service of the chosen action (Eq. 7). With a ``capacity`` [frames] the backlog beyond it is
    dropped (a camera buffer overflowing): ``dropped`` sums it [frames of work, Q's unit, which a long
    cycle can make larger than the clip], ``overflows`` counts the cycles that overflowed [frames processed].
    """

    def __init__(self, w_fps: float, capacity: float | None = None) -> None:
        if w_fps <= 0:
            raise ValueError(f"w_fps: expected a positive frame rate, got {w_fps}")
        if capacity is not None and capacity <= 0:
            raise ValueError(f"queue capacity: expected > 0 frames or none, got {capacity}")
        self.w_fps, self.capacity = float(w_fps), capacity
        self.backlog = 0.0
        self.dropped = 0.0
        self.overflows = 0

    def arrivals(self, cycle_s: float) -> float:
        """a[t] [frames] for a cycle of ``cycle_s`` seconds."""
        if cycle_s < 0:
            raise ValueError(f"cycle time: expected >= 0 s, got {cycle_s}")
        return self.w_fps * cycle_s

    def update(self, cycle_s: float, service: float) -> tuple[float, float]:
        """Advance one cycle; returns (a[t], Q[t+1])."""
        a = self.arrivals(cycle_s)
        self.backlog = max(self.backlog + a - service, 0.0)
        if self.capacity is not None and self.backlog > self.capacity:
            self.dropped += self.backlog - self.capacity
            self.overflows += 1
            self.backlog = self.capacity
        return a, self.backlog
