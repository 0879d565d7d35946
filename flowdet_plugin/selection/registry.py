"""Selectors by name (docs/design.md §2: a registry, not an if/elif chain): the rules, the trained policy,
or one action."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from flowdet_plugin.selection.config import Action, DppWeights
from flowdet_plugin.selection.controls import V_CONTROLS
from flowdet_plugin.selection.selectors import (
    FixedSelector,
    FunctionLyapunovSelector,
    LiteralSelector,
    LyapunovSelector,
    Selector,
    TimelyLyapunovSelector,
)


def _reinforce(actions: Sequence[Action], weights: DppWeights) -> Selector:
    from flowdet_plugin.selection.reinforce import ReinforceSelector, load_policy  # torch, only when chosen

    return ReinforceSelector(actions, weights, load_policy(actions=len(actions)))


SELECTORS: dict[str, Callable[[Sequence[Action], DppWeights], Selector]] = {
    "lyapunov": LyapunovSelector,
    "lyapunov_timely": TimelyLyapunovSelector,
    "lyapunov_function": FunctionLyapunovSelector,
    "literal": LiteralSelector,
    "reinforce": _reinforce,
}
POLICIES = tuple(SELECTORS)


def reads_V(policy: str) -> bool:
    """Whether V changes what ``policy`` does: the rules, the REINFORCE policy (its state holds log(1 + V)) and
    ``odn_same_mean`` do; an action alone and ``odn_uniform`` do not."""
    return policy in SELECTORS or policy in V_CONTROLS


def make_selector(policy: str, actions: Sequence[Action], weights: DppWeights) -> Selector:
    """A registered selector, or the name of one action (``odn`` = Comp1, ``hybrid`` = Comp2): always that action."""
    if policy in SELECTORS:
        return SELECTORS[policy](actions, weights)
    if policy in {a.name for a in actions}:
        return FixedSelector(actions, weights, policy)
    raise ValueError(
        f"policy: unknown {policy!r}; choose from {', '.join(POLICIES)} or an action name "
        f"({', '.join(a.name for a in actions)})"
    )
