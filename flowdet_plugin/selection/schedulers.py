"""Which frames the processor takes and when each result is available: the two schedulers.

``fifo`` (the paper's queue, Eq. 6-8): every frame is processed, in order. The backlog Q [frames]
follows Eq. 6 (``queue.ComputeQueue``: arrivals a = w_fps x p, service b of the action); a frame
captured at t [s] yields its result at t + Q[t] / fps + p (the wait behind the queue, then its own
cycle of p [s]).

``latest`` (a real-time stack): one processor; when it frees it takes the newest captured frame,
and the frames overtaken while it was busy are skipped and counted. So a frame captured at t is
processed iff the processor is free before the next frame arrives (at t + 1 / fps); it starts at
max(t, free) and its result is available at start + p. The backlog is the processor's lag,
max(free - t, 0) x fps [frames]: when a frame is taken it is below 1 by construction, which is
what the selector sees. Nothing waits, so nothing overflows (``dropped`` and ``overflows`` stay 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from flowdet_plugin.common.frame_time import TIME_TOLERANCE_S
from flowdet_plugin.selection.queue import ComputeQueue

SchedulerName = Literal["fifo", "latest"]
SCHEDULERS: tuple[str, ...] = get_args(SchedulerName)
DEFAULT_SCHEDULER: SchedulerName = "fifo"  # of `flowdet run`, the closed loop and the wrappers: the paper's queue


@dataclass(frozen=True)
class Served:
    """One processed frame: a[t] [frames], the backlog after it [frames] and when its result is available [s]."""

    arrivals: float
    backlog_after: float
    available_t: float


class FifoScheduler:
    """Every frame, in order, behind the paper's queue."""

    def __init__(self, w_fps: float, fps: float, capacity: float | None) -> None:
        self.queue = ComputeQueue(w_fps, capacity)
        self.fps, self.capacity, self.skipped = fps, capacity, 0

    @property
    def backlog(self) -> float:
        """Q[t] [frames]."""
        return self.queue.backlog

    @property
    def dropped(self) -> float:
        """Backlog dropped on overflow of the capacity [frames of work]."""
        return self.queue.dropped

    @property
    def overflows(self) -> int:
        """Processed frames whose cycle overflowed the capacity."""
        return self.queue.overflows

    def takes(self, t: float) -> bool:
        """Whether the frame captured at ``t`` [s] is processed: always."""
        return True

    def serve(self, t: float, cycle_s: float, service: float) -> Served:
        """The frame captured at ``t`` [s] is processed in ``cycle_s`` [s], serving ``service`` frames (b)."""
        waited = self.queue.backlog / self.fps
        arrivals, after = self.queue.update(cycle_s, service)
        return Served(arrivals, after, t + waited + cycle_s)

    def skip(self, t: float) -> float:
        raise RuntimeError("fifo processes every frame")


class LatestScheduler:
    """One processor that always takes the newest frame; overtaken frames are skipped."""

    def __init__(self, w_fps: float, fps: float) -> None:
        if fps <= 0:
            raise ValueError(f"fps: expected a positive frame rate, got {fps}")
        self.w_fps, self.fps, self.capacity = w_fps, fps, None
        self.free_at = float("-inf")  # when the processor frees [s]
        self.backlog, self.dropped, self.overflows, self.skipped = 0.0, 0.0, 0, 0

    def _lag(self, t: float) -> float:
        """How far the processor is booked beyond ``t`` [frames]."""
        return max(self.free_at - t, 0.0) * self.fps

    def takes(self, t: float) -> bool:
        """Whether the frame captured at ``t`` [s] is processed: the processor frees before the next frame."""
        self.backlog = self._lag(t)
        return self.free_at < t + 1.0 / self.fps - TIME_TOLERANCE_S

    def serve(self, t: float, cycle_s: float, service: float) -> Served:
        """The frame captured at ``t`` [s] is processed in ``cycle_s`` [s] from when the processor frees."""
        if cycle_s < 0:
            raise ValueError(f"cycle time: expected >= 0 s, got {cycle_s}")
        self.free_at = max(t, self.free_at) + cycle_s
        return Served(self.w_fps * cycle_s, self._lag(t + 1.0 / self.fps), self.free_at)

    def skip(self, t: float) -> float:
        """Count the frame captured at ``t`` [s] as skipped; the lag at the next frame [frames]."""
        self.skipped += 1
        return self._lag(t + 1.0 / self.fps)


def make_scheduler(
    name: str, w_fps: float, fps: float, capacity: float | None = None
) -> FifoScheduler | LatestScheduler:
    """``fifo`` or ``latest`` for a camera at ``fps`` [frames/s] (``capacity`` [frames]: fifo only)."""
    if name == "fifo":
        return FifoScheduler(w_fps, fps, capacity)
    if name == "latest":
        return LatestScheduler(w_fps, fps)
    raise ValueError(f"scheduler: expected one of {', '.join(SCHEDULERS)}, got {name!r}")
