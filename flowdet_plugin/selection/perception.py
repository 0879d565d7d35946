"""The perception step: per frame, ask the selector, run the chosen model, update the queue.

``PerceptionStep(frame)`` returns the frame's Detections and a ``Decision`` record (t, Q before /
after, a[t], b, P_hat and a_hat per action, the action chosen, its latency and candidates). Every
Hybrid action sees every frame (``HybridDetector.observe``), so its flow always has the previous
frame, whichever model ran on it.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Literal

from flowdet_plugin.detectors.dense import Candidates
from flowdet_plugin.detectors.model import GridModel
from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.flow.estimators import make_estimator
from flowdet_plugin.hybrid.detector import HybridDetector
from flowdet_plugin.selection.config import Action, SelectionConfig
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.latency import DEFAULT_PROFILE, LatencyProfile
from flowdet_plugin.selection.queue import ComputeQueue
from flowdet_plugin.selection.selectors import Choice, Selector, make_selector
from flowdet_plugin.types import Detections, Frame

LatencySource = Literal["measured", "model"]



@dataclass(frozen=True)
class Decision:
    """One frame's selection: what was known, what was chosen, what it cost."""

    t: float  # capture time of the frame [s]
    frame: int
    backlog_before: float  # Q[t] [frames]
    backlog_after: float  # Q[t+1] [frames]
    arrivals: float  # a[t] [frames]
    service: float  # b(a[t]) [frames]
    performance_estimates: dict[str, float]  # P_hat per action
    arrival_estimates: dict[str, float]  # a_hat per action [frames]
    action: str
    latency_ms: float  # the cycle time the queue was charged [ms]
    candidates: int  # candidates that passed the thresholds (before NMS)
    detections: int
    used_flow: bool

    def to_record(self) -> dict:
        return asdict(self)


class ActionRunner:
    """Runs one action on a frame: plain ODN at c_th, or Hybrid."""

    def __init__(self, action: Action, odn: GridModel, c_th: float) -> None:
        self.odn, self.c_th = odn, c_th
        self.hybrid = HybridDetector(odn, make_estimator(action.ofen), c_th, action.variant) if action.ofen else None

    def run(self, frame: Frame) -> tuple[Detections, int, bool]:
        if self.hybrid is not None:
            result = self.hybrid(frame)
            return result.detections, result.candidates, result.used_flow
        cands = Candidates.gather(self.odn.dense(frame.rgb), self.c_th)
        return cands.suppress(self.odn.layout.class_names), int(cands.scores.size), False

    def observe(self, frame: Frame) -> None:
        if self.hybrid is not None:
            self.hybrid.observe(frame)

    def reset(self) -> None:
        if self.hybrid is not None:
            self.hybrid.reset()


class SelectionLoop:
    """Selector + queue + run-time estimates, without models: ``decide``, then ``charge`` the outcome.

    ``PerceptionStep`` runs the chosen model between the two; a replay (``selection/replay.py``)
    looks the outcome up in recorded runs of every action instead, with identical decisions.
    """

    def __init__(self, config: SelectionConfig, policy: str | Selector, latency: LatencySource, profile: LatencyProfile, queue_capacity: float | None) -> None:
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
        self.estimates = [ActionEstimate(self.profile.cycle_s(a.name) if a.name in self.profile.base_ms else 0.0) for a in self.actions]

    def decide(self) -> Choice:
        return self.selector.choose(self.queue.backlog, self.estimates)

    def charge(self, choice: Choice, t: float, frame: int, candidates: int, detections: int, used_flow: bool, wall_s: float | None) -> Decision:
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
            t=t, frame=frame, backlog_before=before, backlog_after=after, arrivals=arrivals, service=action.service,
            performance_estimates=dict(zip(names, choice.performance)), arrival_estimates=dict(zip(names, choice.arrivals)),
            action=action.name, latency_ms=cycle_s * 1e3, candidates=candidates, detections=detections, used_flow=used_flow,
        )


class PerceptionStep:
    """Selector + queue + the actions' models; call it on each rendered frame in order."""

    def __init__(
        self,
        config: SelectionConfig | None = None,
        policy: str = "lyapunov",
        latency: LatencySource = "model",
        profile: LatencyProfile | None = None,
        c_th: float = 0.5,
        device: str | None = None,
        queue_capacity: float | None = None,
    ) -> None:
        self.loop = SelectionLoop(config or SelectionConfig(), policy, latency, profile or DEFAULT_PROFILE, queue_capacity)
        self.actions, self.selector = self.loop.actions, self.loop.selector
        detectors = {name: open_detector(name, device) for name in {a.detector for a in self.actions}}
        self.runners = [ActionRunner(a, detectors[a.detector], c_th) for a in self.actions]

    @property
    def queue(self) -> ComputeQueue:
        return self.loop.queue

    def reset(self) -> None:
        """Start a new episode: empty queue, no estimates, no previous frame."""
        self.loop.reset()
        for runner in self.runners:
            runner.reset()

    def __call__(self, frame: Frame) -> tuple[Detections, Decision]:
        choice = self.loop.decide()
        t0 = time.perf_counter()
        dets, candidates, used_flow = self.runners[choice.index].run(frame)
        wall_s = time.perf_counter() - t0
        for i, runner in enumerate(self.runners):
            if i != choice.index:
                runner.observe(frame)
        return dets, self.loop.charge(choice, frame.t, frame.index, candidates, len(dets), used_flow, wall_s)
