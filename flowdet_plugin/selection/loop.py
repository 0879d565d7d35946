"""The selection loop without models: ``decide`` from the queue and the estimates, then ``charge`` the outcome.

Per frame: ``decide(t)`` asks the scheduler whether the frame is processed (``fifo``: always;
``latest``: only if the processor frees before the next frame) and returns the selector's choice, or
None for a skipped frame (then ``skip`` gives its record). Numbers only (docs/design.md §2): the perception
step (``flowdet_plugin/perception/step.py``) runs the chosen action on a frame between the two
calls; a replay (``replay.py``) looks the outcome up in recorded runs of every action instead, with
identical decisions.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.latency import LatencyProfile, LatencySource
from flowdet_plugin.selection.registry import make_selector
from flowdet_plugin.selection.schedulers import FifoScheduler, LatestScheduler, SchedulerName, make_scheduler
from flowdet_plugin.selection.selectors import Choice, Selector
from flowdet_plugin.types import SKIPPED, Decision


class SelectionLoop:
    """Selector + scheduler (its queue) + run-time estimates: ``decide``, then ``charge`` the chosen action's outcome.

    ``fps``: the camera rate [frames/s] the scheduler times frames by (default: the weights' w_fps).
    ``slowdown``: the platform's compute over time, t [s] -> how many times slower than calibrated the
    processor runs (a compute profile, ``scenarios/compute.py``); a ``model`` cycle is scaled by it at
    the moment the processor starts the frame. The selector never reads it: it sees its own cycle
    times and the queue. Under ``measured`` latency the wall clock carries any slowdown itself.
    """

    def __init__(
        self,
        config: SelectionConfig,
        policy: str | Selector,
        latency: LatencySource,
        *,
        profile: LatencyProfile,
        queue_capacity: float | None,
        scheduler: SchedulerName = "fifo",
        fps: float | None = None,
        slowdown: Callable[[float], float] | None = None,
    ) -> None:
        if latency not in ("measured", "model"):
            raise ValueError(f"latency: expected 'measured' or 'model', got {latency!r}")
        self.config, self.actions = config, config.actions
        self.selector = policy if isinstance(policy, Selector) else make_selector(policy, self.actions, config.weights)
        self.latency, self.profile, self.queue_capacity = latency, profile, queue_capacity
        self.scheduler_name, self.fps = scheduler, fps or config.weights.w_fps
        self.slowdown = slowdown
        if latency == "model":
            for a in self.actions:
                self.profile.cycle_s(a.name)  # every action needs a modelled cost: fail now, not mid-run
        self.reset()

    def record(self) -> dict:
        """What a run's summary says of this loop: its action names, the queue's statistics (frames
        whose cycle overflowed the buffer, the backlog that discarded [frames of work], the capacity,
        the scheduler, the frames it skipped) and a decision's cost in FLOPs."""
        return {
            "actions": [a.name for a in self.actions],
            "queue": {
                "dropped_frames": self.scheduler.overflows,
                "dropped_work": round(self.scheduler.dropped, 3),
                "capacity": self.scheduler.capacity,
                "scheduler": self.scheduler_name,
                "skipped_frames": self.scheduler.skipped,
            },
            "decision_flops": self.selector.decision_flops,
        }

    def reset(self) -> None:
        """A new episode: the selector reset, an empty queue, fresh estimates (prior: the profile's cycle, else 0)."""
        self.selector.reset()
        self.scheduler: FifoScheduler | LatestScheduler = make_scheduler(
            self.scheduler_name, self.config.weights.w_fps, self.fps, capacity=self.queue_capacity
        )
        self.estimates = [
            ActionEstimate(self.profile.cycle_s(a.name) if a.name in self.profile.base_ms else 0.0)
            for a in self.actions
        ]

    def decide(self, t: float) -> Choice | None:
        """The action for the frame captured at ``t`` [s], or None when the scheduler skips the frame."""
        if not self.scheduler.takes(t):
            return None
        self.selector.observe_processor(max(self.scheduler.start_t(t) - t, 0.0))
        return self.selector.choose(self.scheduler.backlog, self.estimates)

    def skip(self, t: float, frame: int) -> Decision:
        """The record of a frame the scheduler skipped: no action, no cost, no result."""
        before = self.scheduler.backlog
        after = self.scheduler.skip(t)
        none = {a.name: 0.0 for a in self.actions}
        return Decision(
            t=t,
            frame=frame,
            backlog_before=before,
            backlog_after=after,
            arrivals=0.0,
            service=0.0,
            performance_estimates=none,
            arrival_estimates=dict(none),
            action=SKIPPED,
            latency_ms=0.0,
            candidates=0,
            detections=0,
            used_flow=False,
            available_t=None,
        )

    def modelled_cycle_s(self, action: str, candidates: int, t: float) -> float:
        """The ``model`` cycle [s] of ``action`` on the frame captured at ``t`` [s]: the profile's, times the
        platform's slowdown when the processor starts it."""
        cycle_s = self.profile.cycle_s(action, candidates)
        return cycle_s if self.slowdown is None else cycle_s * self.slowdown(self.scheduler.start_t(t))

    def charge(
        self,
        choice: Choice,
        t: float,
        frame: int,
        *,
        candidates: int,
        detections: int,
        used_flow: bool,
        wall_s: float | None,
        boxes: np.ndarray | None = None,
    ) -> Decision:
        """Update queue and estimates with the chosen action's cost; the frame's Decision record.

        ``boxes`` (n, 4) xyxy [px]: the result's boxes, for a selector that watches the scene's motion."""
        action = self.actions[choice.index]
        if self.latency == "measured" and wall_s is None:
            raise ValueError("latency 'measured' needs the wall time of the run")
        cycle_s = wall_s if self.latency == "measured" else self.modelled_cycle_s(action.name, candidates, t)
        before = self.scheduler.backlog
        served = self.scheduler.serve(t, cycle_s, action.service)
        self.estimates[choice.index].observe(cycle_s, detections)
        if boxes is not None:
            self.selector.observe_result(t, choice.index, boxes)
        names = [a.name for a in self.actions]
        return Decision(
            t=t,
            frame=frame,
            backlog_before=before,
            backlog_after=served.backlog_after,
            arrivals=served.arrivals,
            service=action.service,
            performance_estimates=dict(zip(names, choice.performance)),
            arrival_estimates=dict(zip(names, choice.arrivals)),
            action=action.name,
            latency_ms=cycle_s * 1e3,
            candidates=candidates,
            detections=detections,
            used_flow=used_flow,
            available_t=served.available_t,
        )
