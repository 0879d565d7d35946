"""Selectors behind one interface, chosen by name (docs/design.md §4.2).

- ``lyapunov`` (default): argmax_a V * P_hat(a) - Q * (a_hat(a) - b(a)), a_hat(a) = w_fps * p_hat(a).
  Keeps the arrivals that the chosen model causes: Q -> inf picks the action that drains the
  queue fastest (Case 1), Q = 0 the most accurate one (Case 2).
- ``lyapunov_timely``: the same rule with a utility that knows time: P_hat(a) times the share of
  results still matched when used, after the wait behind the queue and the action's own cycle
  (``scene_motion.py``: from the recent results' image motion; no ground truth).
- ``lyapunov_function``: the timely utility plus the value of the lead's detection to the driving
  function (``function_value.py``): range while nothing threatens at speed, freshness when a lead
  closes in.
- ``literal``: the paper's boxed rule as printed, argmax_a V * P(a) + Q * b(a).
- an action's name (``odn`` = Comp1, ``hybrid`` = Comp2): always that action;
- ``reinforce`` (Comp3): the trained policy network of ``reinforce.py``.

``registry.make_selector`` finds them by name.

Each reports its decision cost in FLOPs: the arithmetic of one decision over |A| actions.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flowdet_plugin.selection.config import Action, DppWeights
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.function_value import FunctionContext, FunctionValue
from flowdet_plugin.selection.scene_motion import JITTER, SceneMotion


@dataclass(frozen=True, kw_only=True)
class Choice:
    """The chosen action's index and the per-action quantities the rule compared."""

    index: int
    performance: tuple[float, ...]  # P_hat(a)
    arrivals: tuple[float, ...]  # a_hat(a) [frames]
    scores: tuple[float, ...]  # the maximised objective per action


def performance_estimates(actions: Sequence[Action], estimates: Sequence[ActionEstimate]) -> list[float]:
    """P_hat(a) = weight * mean detections; an action not yet run takes the mean of those that ran."""
    seen = [e.detections for e in estimates if e.observed]
    pooled = sum(seen) / len(seen) if seen else 0.0
    return [a.performance_weight * (e.detections if e.observed else pooled) for a, e in zip(actions, estimates)]


class Selector(ABC):
    """Chooses the action of the next frame from Q[t] and the run-time estimates."""

    name: str

    def __init__(self, actions: Sequence[Action], weights: DppWeights) -> None:
        if not actions:
            raise ValueError("actions: expected at least one action")
        self.actions, self.weights = list(actions), weights

    @abstractmethod
    def choose(self, backlog: float, estimates: Sequence[ActionEstimate]) -> Choice:
        """The action for the next frame given Q[t] [frames] and the run-time estimates."""

    def reset(self) -> None:
        """Forget any per-episode state (a new clip or episode starts)."""

    def observe_result(self, t: float, index: int, boxes: np.ndarray) -> None:
        """A processed frame's result: its capture time ``t`` [s], the action ``index`` that ran, its boxes
        (n, 4) xyxy [px]."""

    def observe_function(self, context: FunctionContext) -> None:
        """What the driving function knows before the next decision (its ego speed, its tracked lead)."""

    def observe_processor(self, wait_s: float) -> None:
        """How long the next frame waits before the processor starts it [s]: the system knows when its processor
        frees (``schedulers.py``: under ``fifo`` about Q / (w_fps b), under ``latest`` the lag Q / w_fps)."""

    def estimates_of(
        self, estimates: Sequence[ActionEstimate], backlog: float = 0.0
    ) -> tuple[list[float], list[float]]:
        """P_hat(a) and a_hat(a) = w_fps * p_hat(a) [frames] per action (``backlog`` Q [frames], unused here)."""
        return performance_estimates(self.actions, estimates), [self.weights.w_fps * e.cycle_s for e in estimates]

    @property
    @abstractmethod
    def decision_flops(self) -> int:
        """Floating-point operations of one decision (estimates and objective, not the argmax)."""


class RuleSelector(Selector):
    """A closed-form rule: argmax over the actions of ``objective``."""

    def choose(self, backlog: float, estimates: Sequence[ActionEstimate]) -> Choice:
        """The action of highest ``objective`` for this backlog (``Selector.choose``)."""
        perf, arrivals = self.estimates_of(estimates, backlog)
        scores = self.objective(backlog, perf, arrivals)
        return Choice(
            index=max(range(len(scores)), key=scores.__getitem__),
            performance=tuple(perf),
            arrivals=tuple(arrivals),
            scores=tuple(scores),
        )

    @abstractmethod
    def objective(self, backlog: float, perf: list[float], arrivals: list[float]) -> list[float]:
        """The maximised quantity per action."""


class LyapunovSelector(RuleSelector):
    """Drift-plus-penalty: argmax_a V * P_hat(a) - Q * (a_hat(a) - b(a)); see the module docstring."""

    name = "lyapunov"

    def objective(self, backlog: float, perf: list[float], arrivals: list[float]) -> list[float]:
        """V * P_hat(a) - Q * (a_hat(a) - b(a)) per action (``RuleSelector.objective``)."""
        return [
            self.weights.V * p - backlog * (a_hat - act.service) for p, a_hat, act in zip(perf, arrivals, self.actions)
        ]

    @property
    def decision_flops(self) -> int:
        """Six per action (``Selector.decision_flops``)."""
        return 6 * len(self.actions)  # per action: w_p * num, w_fps * p, a_hat - b, Q * (.), V * P, subtraction


class TimelyLyapunovSelector(LyapunovSelector):
    """``lyapunov`` with a utility that knows time: the matches an action's result is expected to hold when used.

    The scene's match count M_hat: over the last ``window`` results, each result's detections times
    its action's expected precision over its match yield (what odn would have matched on the frame).
    An action's matches on capture: match_yield(a) * M_hat (both calibrated on training seeds,
    ``benchmarks/bench_action_yields.py``), so an action not run lately is judged on the current
    scene, not on a stale count of its own. Its horizon h(a) = w + USE_CYCLES * p_hat(a) [s]:
    the wait w for the processor (``observe_processor``; Q / w_fps if not told), its cycle, then half a
    cycle more, the mean age of a result while it is the newest one. P_hat(a) = match_yield(a) *
    M_hat * kept(h(a)) (``SceneMotion.kept_fraction``: the share still matched after the scene's
    image motion over h).
    """

    name = "lyapunov_timely"
    USE_CYCLES = 1.5

    def __init__(
        self, actions: Sequence[Action], weights: DppWeights, window: int = 30, *, jitter: float = JITTER
    ) -> None:
        super().__init__(actions, weights)
        self.motion = SceneMotion(jitter=jitter)
        self._matches: deque[float] = deque(maxlen=window)
        self._sum = 0.0  # of the window, kept as results come: the decision reads it in O(1)
        self._wait_s: float | None = None

    def reset(self) -> None:
        """Forgets the scene motion, the match window and the processor wait (``Selector.reset``)."""
        self.motion.reset()
        self._matches.clear()
        self._sum = 0.0
        self._wait_s = None

    def observe_processor(self, wait_s: float) -> None:
        """Keeps the next frame's wait [s] for the horizon (``Selector.observe_processor``)."""
        self._wait_s = wait_s

    def wait_s(self, backlog: float) -> float:
        """The wait for the processor [s] the horizon starts with: as told, else Q / w_fps."""
        return backlog / self.weights.w_fps if self._wait_s is None else self._wait_s

    def observe_result(self, t: float, index: int, boxes: np.ndarray) -> None:
        """Feeds the boxes to the scene motion and their match estimate to the window (``Selector.observe_result``)."""
        self.motion.observe(t, boxes)
        action = self.actions[index]
        if len(self._matches) == self._matches.maxlen:
            self._sum -= self._matches[0]
        self._matches.append(len(boxes) * action.expected_precision / action.match_yield)
        self._sum += self._matches[-1]

    def estimates_of(
        self, estimates: Sequence[ActionEstimate], backlog: float = 0.0
    ) -> tuple[list[float], list[float]]:
        """P_hat(a) = match_yield(a) * M_hat * kept(h(a)) and a_hat(a) [frames] (``Selector.estimates_of``)."""
        _, arrivals = super().estimates_of(estimates, backlog)
        scene = self._sum / len(self._matches) if self._matches else 0.0
        wait_s = self.wait_s(backlog)
        perf = [
            a.match_yield * scene * self.motion.kept_fraction(wait_s + self.USE_CYCLES * e.cycle_s)
            for a, e in zip(self.actions, estimates)
        ]
        return perf, arrivals

    @property
    def decision_flops(self) -> int:
        """The timely rule's count, growing with log2 of the motion window (``Selector.decision_flops``)."""
        # per action: w_fps * p (1), the horizon (2), 1 / (3 h) (2), the kept share (a bisection of the window's
        # sorted rates: log2(window) comparisons, 1 division), yield * M * kept (2), the objective (3); once: the
        # scene mean and the wait (the rates are updated per result, not here)
        return (11 + math.ceil(math.log2(self.motion.window))) * len(self.actions) + 2


class FunctionLyapunovSelector(TimelyLyapunovSelector):
    """``lyapunov_timely`` whose utility adds the value of the lead's detection to the driving function.

    P(a) = the timely P(a) + ``FunctionValue.value`` of a result of a, available after its horizon
    h(a) = w + USE_CYCLES * p_hat(a): the share of the stopping distance it covers while
    nothing threatens, the share of the time to collision it leaves when a lead closes in. The
    context comes from the function (``observe_function``: its ego speed, its tracked lead), never
    from ground truth; each action's range is calibrated on training seeds (``Action.range_m``).
    """

    name = "lyapunov_function"

    def __init__(
        self,
        actions: Sequence[Action],
        weights: DppWeights,
        window: int = 30,
        *,
        jitter: float = JITTER,
        value: FunctionValue | None = None,
    ) -> None:
        super().__init__(actions, weights, window, jitter=jitter)
        missing = [a.name for a in self.actions if a.range_m is None]
        if missing:
            raise ValueError(f"lyapunov_function: actions {missing} have no calibrated range_m")
        self.value = value or FunctionValue()
        self.context = FunctionContext()

    def reset(self) -> None:
        """The timely rule's reset, and an empty function context (``Selector.reset``)."""
        super().reset()
        self.context = FunctionContext()

    def observe_function(self, context: FunctionContext) -> None:
        """Keeps the driving function's context for the next decision (``Selector.observe_function``)."""
        self.context = context

    def estimates_of(
        self, estimates: Sequence[ActionEstimate], backlog: float = 0.0
    ) -> tuple[list[float], list[float]]:
        """The timely P_hat(a) plus the function value of a's result after its horizon, and a_hat(a)
        (``Selector.estimates_of``)."""
        perf, arrivals = super().estimates_of(estimates, backlog)
        need = self.value.need(self.context)
        wait_s = self.wait_s(backlog)
        extra = [
            self.value.value(need, a.range_m, wait_s + self.USE_CYCLES * e.cycle_s)
            for a, e in zip(self.actions, estimates)
        ]
        return [p + x for p, x in zip(perf, extra)], arrivals

    @property
    def decision_flops(self) -> int:
        """The timely rule's count plus the need and each action's value (``Selector.decision_flops``)."""
        # the timely rule's, plus once the need (FunctionValue.NEED_FLOPS) and per action its value
        return super().decision_flops + FunctionValue.NEED_FLOPS + FunctionValue.VALUE_FLOPS * len(self.actions)


class LiteralSelector(RuleSelector):
    """The paper's boxed rule as printed: argmax_a V * P(a) + Q * b(a)."""

    name = "literal"

    def objective(self, backlog: float, perf: list[float], arrivals: list[float]) -> list[float]:
        """V * P_hat(a) + Q * b(a) per action (``RuleSelector.objective``)."""
        return [self.weights.V * p + backlog * act.service for p, act in zip(perf, self.actions)]

    @property
    def decision_flops(self) -> int:
        """Four per action (``Selector.decision_flops``)."""
        return 4 * len(self.actions)  # per action: w_p * num, V * P, Q * b, addition


class FixedSelector(RuleSelector):
    """Always the same action (Comp1 = ``odn``, Comp2 = ``hybrid``)."""

    def __init__(self, actions: Sequence[Action], weights: DppWeights, action_name: str) -> None:
        super().__init__(actions, weights)
        names = [a.name for a in self.actions]
        if action_name not in names:
            raise ValueError(f"policy: no action named {action_name!r}; actions are {names}")
        self.index = names.index(action_name)
        self.name = action_name

    def objective(self, backlog: float, perf: list[float], arrivals: list[float]) -> list[float]:
        """1 for the fixed action, 0 for the others (``RuleSelector.objective``)."""
        return [1.0 if i == self.index else 0.0 for i in range(len(self.actions))]

    @property
    def decision_flops(self) -> int:
        """Zero: the choice is fixed (``Selector.decision_flops``)."""
        return 0


class ScriptedSelector(RuleSelector):
    """A given sequence of action indices, one per decision (e.g. the timely ceiling's schedule, replayed)."""

    name = "scripted"

    def __init__(self, actions: Sequence[Action], weights: DppWeights, script: Sequence[int]) -> None:
        super().__init__(actions, weights)
        if any(not 0 <= a < len(self.actions) for a in script):
            raise ValueError(f"script: action indices must lie in 0..{len(self.actions) - 1}")
        self.script = list(script)
        self.reset()

    def reset(self) -> None:
        """Starts the script again from its first decision (``Selector.reset``)."""
        self.step = 0

    def objective(self, backlog: float, perf: list[float], arrivals: list[float]) -> list[float]:
        """1 for the script's next action, 0 for the others; an error past its end (``RuleSelector.objective``)."""
        if self.step >= len(self.script):
            raise ValueError(f"script: {len(self.script)} decisions given, a decision {self.step + 1} asked")
        chosen, self.step = self.script[self.step], self.step + 1
        return [1.0 if i == chosen else 0.0 for i in range(len(self.actions))]

    @property
    def decision_flops(self) -> int:
        """Zero: the choice is scripted (``Selector.decision_flops``)."""
        return 0
