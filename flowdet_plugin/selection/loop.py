"""The selection loop without models: ``decide`` from the queue and the estimates, then ``charge`` the outcome.

Numbers only (DESIGN §2): the perception step (``flowdet_plugin/perception/step.py``) runs the chosen
action on a frame between the two calls; a replay (``replay.py``) looks the outcome up in recorded runs
of every action instead, with identical decisions.
"""

from __future__ import annotations

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.latency import LatencyProfile, LatencySource
from flowdet_plugin.selection.queue import ComputeQueue
from flowdet_plugin.selection.registry import make_selector
from flowdet_plugin.selection.selectors import Choice, Selector
from flowdet_plugin.types import Decision


class SelectionLoop:
    """Selector + queue + run-time estimates: ``decide``, then ``charge`` the chosen action's outcome."""

    def __init__(
        self,
        config: SelectionConfig,
        policy: str | Selector,
        latency: LatencySource,
        profile: LatencyProfile,
        queue_capacity: float | None,
    ) -> None:
        if latency not in ("measured", "model"):
            raise ValueError(f"latency: expected 'measured' or 'model', got {latency!r}")
        self.config, self.actions = config, config.actions
        self.selector = policy if isinstance(policy, Selector) else make_selector(policy, self.actions, config.weights)
        self.latency, self.profile, self.queue_capacity = latency, profile, queue_capacity
        if latency == "model":
            for a in self.actions:
                self.profile.cycle_s(a.name)  # every action needs a modelled cost: fail now, not mid-run
        self.reset()

    def reset(self) -> None:
        self.selector.reset()
        self.queue = ComputeQueue(self.config.weights.w_fps, self.queue_capacity)
        self.estimates = [
            ActionEstimate(self.profile.cycle_s(a.name) if a.name in self.profile.base_ms else 0.0)
            for a in self.actions
        ]

    def decide(self) -> Choice:
        return self.selector.choose(self.queue.backlog, self.estimates)

    def charge(
        self,
        choice: Choice,
        t: float,
        frame: int,
        candidates: int,
        detections: int,
        used_flow: bool,
        wall_s: float | None,
    ) -> Decision:
        """Update queue and estimates with the chosen action's cost; the frame's Decision record."""
        action = self.actions[choice.index]
        if self.latency == "measured" and wall_s is None:
            raise ValueError("latency 'measured' needs the wall time of the run")
        cycle_s = wall_s if self.latency == "measured" else self.profile.cycle_s(action.name, candidates)
        before = self.queue.backlog
        arrivals, after = self.queue.update(cycle_s, action.service)
        self.estimates[choice.index].observe(cycle_s, detections)
        names = [a.name for a in self.actions]
        return Decision(
            t=t,
            frame=frame,
            backlog_before=before,
            backlog_after=after,
            arrivals=arrivals,
            service=action.service,
            performance_estimates=dict(zip(names, choice.performance)),
            arrival_estimates=dict(zip(names, choice.arrivals)),
            action=action.name,
            latency_ms=cycle_s * 1e3,
            candidates=candidates,
            detections=detections,
            used_flow=used_flow,
        )
