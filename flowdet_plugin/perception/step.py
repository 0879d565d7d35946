"""The perception step: per frame, ask the selection loop, run the chosen action, charge its cost.

``PerceptionStep(frame)`` returns the frame's Detections and a ``Decision`` record (t, Q before /
after, a[t], b, P_hat and a_hat per action, the action chosen, its latency and candidates, when
its result is available). A frame the ``latest`` scheduler skips gets no detections. Every
Hybrid action sees every frame (``HybridDetector.observe``), so its flow always has the previous
frame, whichever model ran on it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from flowdet_plugin.detectors.dense import Candidates, DenseGrid, ranked_list
from flowdet_plugin.detectors.model import GridModel, Numerics
from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.flow.estimators import make_estimator
from flowdet_plugin.hybrid.detector import HybridDetector
from flowdet_plugin.perception.competing_load import CompetingLoad
from flowdet_plugin.selection.config import Action, SelectionConfig
from flowdet_plugin.selection.function_value import FunctionContext
from flowdet_plugin.selection.latency import DEFAULT_PROFILE, LatencyProfile, LatencySource
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.schedulers import FifoScheduler, LatestScheduler, SchedulerName
from flowdet_plugin.types import Decision, Detections, Frame


class ActionRunner:
    """Runs one action on a frame: plain ODN at its threshold, or Hybrid; keeps the mean threshold it applied.

    ``run`` gives the operating detections (what the consumer sees, the cycle a deployment times);
    ``ranked`` then attaches the ranked list they were cut from (``dense.ranked_list``: what AP scores),
    from the same network pass, outside the timed cycle.
    """

    def __init__(self, action: Action, odn: GridModel, c_th: float) -> None:
        self.odn, self.c_th = odn, action.c_th if action.c_th is not None else c_th
        self.hybrid = (
            HybridDetector(odn, make_estimator(action.ofen), self.c_th, variant=action.variant) if action.ofen else None
        )
        self.reset()

    def run(self, frame: Frame) -> tuple[Detections, int, bool]:
        """The operating detections, the candidates that passed the thresholds, whether flow was used."""
        self.frames += 1
        self.last_flow = None  # the flow this run used (Hybrid's), for a consumer that forecasts by flow
        if self.hybrid is not None:
            result = self.hybrid(frame)
            self.last_flow, self._grids = result.flow, result.grids
            maps = result.thresholds
            self.threshold_sum += (
                sum(float(m.sum(dtype=np.float64)) for m in maps) / sum(m.size for m in maps) if maps else self.c_th
            )
            return result.detections, result.candidates, result.used_flow
        self.threshold_sum += self.c_th
        self._grids = self.odn.dense(frame.rgb)
        cands = Candidates.gather(self._grids, self.c_th)
        return cands.suppress(self.odn.layout.class_names), int(cands.scores.size), False

    def ranked(self, dets: Detections) -> Detections:
        """``dets`` (this runner's last ``run``) with the ranked list of the same network pass attached."""
        return dets.with_scored(ranked_list(self._grids, self.odn.layout.class_names))

    def observe(self, frame: Frame) -> None:
        """Shows a Hybrid action a frame it did not run on, so its flow has the previous frame (ODN: nothing)."""
        if self.hybrid is not None:
            self.hybrid.observe(frame)

    def reset(self) -> None:
        """A new clip: no previous frame, no threshold sums."""
        self.frames, self.threshold_sum = 0, 0.0  # frames run, sum of each one's mean cell threshold
        self.last_flow: np.ndarray | None = None
        self._grids: Sequence[DenseGrid] = ()  # the last run's dense output
        if self.hybrid is not None:
            self.hybrid.reset()


def action_runners(
    actions: Sequence[Action], c_th: float, device: str | None = None, *, numerics: Numerics = "exact"
) -> list[ActionRunner]:
    """One runner per action; each detector is loaded once and shared by the actions that read it at one size.
    ``numerics``: exact (the same outputs on every CPU) or native (the deployed float32 network, to time)."""
    loaded: dict[str, GridModel] = {}
    sized: dict[tuple, GridModel] = {}
    for a in actions:
        if a.detector not in loaded:
            loaded[a.detector] = open_detector(a.detector, device, numerics=numerics)
        key = (a.detector, a.input_size)
        if key not in sized:
            try:
                sized[key] = loaded[a.detector].at_input_size(a.input_size)
            except ValueError as exc:
                raise ValueError(f"action {a.name!r}: {exc}") from None
    return [ActionRunner(a, sized[(a.detector, a.input_size)], c_th) for a in actions]


class PerceptionStep:
    """Selector + queue + the actions' models; call it on each rendered frame in order.

    ``slowdown``: the platform's compute over time (t [s] -> times slower, a scenario's ``compute``
    profile). Under the ``model`` latency it scales each modelled cycle (``SelectionLoop``); under
    ``measured`` latency a real competing load runs on this machine's cores while it is above 1
    (``competing_load.py``), set for each frame at the moment the processor starts it. ``close`` ends it.
    """

    def __init__(
        self,
        config: SelectionConfig | None = None,
        policy: str = "lyapunov",
        latency: LatencySource = "model",
        *,
        profile: LatencyProfile | None = None,
        c_th: float = 0.5,
        device: str | None = None,
        queue_capacity: float | None = None,
        scheduler: SchedulerName = "fifo",
        fps: float | None = None,
        slowdown: Callable[[float], float] | None = None,
    ) -> None:
        modelled = slowdown if latency == "model" else None
        self.loop = SelectionLoop(
            config or SelectionConfig(),
            policy,
            latency,
            profile=profile or DEFAULT_PROFILE,
            queue_capacity=queue_capacity,
            scheduler=scheduler,
            fps=fps,
            slowdown=modelled,
        )
        self.slowdown = slowdown
        self.load = CompetingLoad() if latency == "measured" and slowdown is not None else None
        self.actions, self.selector = self.loop.actions, self.loop.selector
        # a measured latency times the network as deployed; a modelled one keeps the outputs exact
        numerics = "native" if latency == "measured" else "exact"
        self.runners = action_runners(self.actions, c_th, device, numerics=numerics)
        self.last_flow: np.ndarray | None = None

    @property
    def mean_threshold(self) -> float | None:
        """The confidence threshold applied, averaged over the cells of every processed frame (None before one)."""
        frames = sum(r.frames for r in self.runners)
        return sum(r.threshold_sum for r in self.runners) / frames if frames else None

    @property
    def scheduler(self) -> FifoScheduler | LatestScheduler:
        """The selection loop's scheduler (which frames run, when each result is out; the paper's Q inside)."""
        return self.loop.scheduler

    def close(self) -> None:
        """End the competing load, if one runs."""
        if self.load is not None:
            self.load.close()
            self.load = None

    def reset(self) -> None:
        """Start a new episode: empty queue, no estimates, no previous frame."""
        self.loop.reset()
        for runner in self.runners:
            runner.reset()

    def __call__(self, frame: Frame, context: FunctionContext | None = None) -> tuple[Detections, Decision]:
        """The frame's detections and decision record. ``context``: what the driving function knows now (its
        ego speed and tracked lead); by default the ego's speed alone, where the frame has it."""
        if context is None and frame.ego is not None:
            context = FunctionContext(ego_speed_mps=frame.ego.speed)
        if context is not None:
            self.selector.observe_function(context)
        choice = self.loop.decide(frame.t)
        self.last_flow = None  # the flow the frame's action used (Hybrid's), None otherwise
        if choice is None:  # skipped by the scheduler: every Hybrid still sees the frame
            for runner in self.runners:
                runner.observe(frame)
            return Detections.empty(self.runners[0].odn.layout.class_names), self.loop.skip(frame.t, frame.index)
        if self.load is not None:
            self.load.set(self.slowdown(self.loop.scheduler.start_t(frame.t)))
        t0 = time.perf_counter()
        dets, candidates, used_flow = self.runners[choice.index].run(frame)
        wall_s = time.perf_counter() - t0
        dets = self.runners[choice.index].ranked(dets)
        self.last_flow = self.runners[choice.index].last_flow
        for i, runner in enumerate(self.runners):
            if i != choice.index:
                runner.observe(frame)
        return dets, self.loop.charge(
            choice,
            frame.t,
            frame.index,
            candidates=candidates,
            detections=len(dets),
            used_flow=used_flow,
            wall_s=wall_s,
            boxes=dets.boxes,
        )
