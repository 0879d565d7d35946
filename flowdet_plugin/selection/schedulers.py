"""Which frames the processor takes and when each result is available: the two schedulers.

``fifo`` (the paper's queue, Eq. 6-8): every frame is processed, in capture order, on a pipelined
processor simulated event by event. b(a) of Eq. 7 is what the processor serves per cycle: it holds
b frames in flight, so it accepts the next frame p / b [s] after the last one started, and each
frame's result is out p [s] after its own start. A frame captured at t starts at s = max(t, when
the processor accepts it) and its result is available at s + p; a short cycle after a long one can
finish first (results leave out of order). The paper's backlog Q [frames] (Eq. 6,
``queue.ComputeQueue``: a = w_fps x p arrivals, b served per processed frame) runs beside it: it is
what the selector sees, and its ``capacity`` bounds it (``dropped``, ``overflows``); it does not
time the results. The processor's wait s - t is Q / (w_fps x b) in steady state.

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
    """Every frame, in capture order, on a pipelined processor (b frames in flight); the paper's Q beside it."""

    def __init__(self, w_fps: float, fps: float, capacity: float | None) -> None:
        if fps <= 0:
            raise ValueError(f"fps: expected a positive frame rate, got {fps}")
        self.queue = ComputeQueue(w_fps, capacity)
        self.fps, self.capacity, self.skipped = fps, capacity, 0
        self.accepts_at = float("-inf")  # when the processor accepts its next frame [s]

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

    def start_t(self, t: float) -> float:
        """When the processor starts the frame captured at ``t`` [s]."""
        return max(t, self.accepts_at)

    def serve(self, t: float, cycle_s: float, service: float) -> Served:
        """The frame captured at ``t`` [s] is processed in ``cycle_s`` [s], serving ``service`` frames (b)."""
        if service <= 0:
            raise ValueError(f"service: expected b > 0 frames per cycle, got {service}")
        start = self.start_t(t)
        arrivals, after = self.queue.update(cycle_s, service)
        self.accepts_at = start + cycle_s / service
        return Served(arrivals, after, start + cycle_s)

    def skip(self, t: float) -> float:
        """Never called: ``fifo`` processes every frame (a ``RuntimeError``)."""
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

    def start_t(self, t: float) -> float:
        """When the processor starts the frame captured at ``t`` [s]: when it frees."""
        return max(t, self.free_at)

    def serve(self, t: float, cycle_s: float, service: float) -> Served:
        """The frame captured at ``t`` [s] is processed in ``cycle_s`` [s] from when the processor frees."""
        if cycle_s < 0:
            raise ValueError(f"cycle time: expected >= 0 s, got {cycle_s}")
        self.free_at = self.start_t(t) + cycle_s
        return Served(self.w_fps * cycle_s, self._lag(t + 1.0 / self.fps), self.free_at)

    def skip(self, t: float) -> float:
        """Count the frame captured at ``t`` [s] as skipped; the lag at the next frame [frames]."""
        self.skipped += 1
        return self._lag(t + 1.0 / self.fps)


def make_scheduler(
    name: str, w_fps: float, fps: float, *, capacity: float | None = None
) -> FifoScheduler | LatestScheduler:
    """``fifo`` or ``latest`` for a camera at ``fps`` [frames/s] (``capacity`` [frames]: fifo only)."""
    if name == "fifo":
        return FifoScheduler(w_fps, fps, capacity)
    if name == "latest":
        return LatestScheduler(w_fps, fps)
    raise ValueError(f"scheduler: expected one of {', '.join(SCHEDULERS)}, got {name!r}")
