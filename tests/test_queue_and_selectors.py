"""The compute queue (Eq. 6-8) and the selectors' rules, value by value, guards included."""

from __future__ import annotations

import pytest

from flowdet_plugin.selection.config import Action, DppWeights, paper_actions
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.queue import ComputeQueue
from flowdet_plugin.selection.registry import make_selector
from flowdet_plugin.selection.selectors import performance_estimates


def test_queue_guards_name_what_is_wrong():
    for bad in (0.0, -15.0):
        with pytest.raises(ValueError, match="w_fps: expected a positive frame rate"):
            ComputeQueue(bad)
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="queue capacity: expected > 0 frames"):
            ComputeQueue(15.0, bad)
    q = ComputeQueue(15.0, 0.5)  # a small capacity is allowed
    assert q.arrivals(0.0) == 0.0 and q.update(0.0, 1.0) == (0.0, 0.0)  # a zero cycle brings no frame
    with pytest.raises(ValueError, match=r"cycle time: expected >= 0 s, got -0.01"):
        q.arrivals(-0.01)


def test_queue_arithmetic_and_capacity_by_hand():
    q = ComputeQueue(w_fps=10.0, capacity=4.0)
    assert q.backlog == 0.0 and q.dropped == 0.0 and q.w_fps == 10.0
    assert q.update(0.5, 2.0) == (5.0, 3.0)  # 0 + 5 - 2
    assert q.update(0.3, 2.0) == (3.0, 4.0)  # exactly at capacity: nothing dropped
    assert q.dropped == 0.0
    assert q.update(0.4, 1.5) == (4.0, 4.0)  # 4 + 4 - 1.5 = 6.5 -> 2.5 dropped
    assert q.dropped == 2.5
    assert q.update(0.1, 6.0) == (1.0, 0.0)  # 4 + 1 - 6 < 0 -> 0
    unbounded = ComputeQueue(w_fps=10.0)
    for _ in range(3):
        unbounded.update(1.0, 2.0)
    assert unbounded.backlog == 24.0 and unbounded.dropped == 0.0


def _estimates(cycles, counts):
    est = [ActionEstimate(c) for c in cycles]
    for e, c, n in zip(est, cycles, counts):
        if n is not None:
            e.observe(c, n)
    return est


THREE = [
    Action(name="a", service=2.0, performance_weight=1.0),
    Action(name="b", service=3.0, performance_weight=1.5),
    Action(name="c", service=1.0, performance_weight=2.0),
]


def test_an_unobserved_action_borrows_the_mean_of_the_observed_ones():
    est = _estimates((0.1, 0.2, 0.3), (4, 8, None))
    assert performance_estimates(THREE, est) == pytest.approx([4.0, 12.0, 2.0 * 6.0])  # pooled (4 + 8) / 2
    assert performance_estimates(THREE, _estimates((0.1, 0.2, 0.3), (None, None, None))) == [0.0, 0.0, 0.0]


def test_lyapunov_and_literal_objectives_value_by_value():
    weights = DppWeights(V=2.0, w_fps=10.0)
    est = _estimates((0.1, 0.2, 0.3), (4, 8, 2))  # a_hat = 1, 2, 3 frames; P_hat = 4, 12, 4
    lyapunov = make_selector("lyapunov", THREE, weights)
    for q in (0.0, 1.0, 7.5):
        choice = lyapunov.choose(q, est)
        assert choice.arrivals == pytest.approx((1.0, 2.0, 3.0)) and choice.performance == pytest.approx(
            (4.0, 12.0, 4.0)
        )
        expected = [2.0 * 4 - q * (1 - 2), 2.0 * 12 - q * (2 - 3), 2.0 * 4 - q * (3 - 1)]
        assert choice.scores == pytest.approx(tuple(expected)) and choice.index == max(
            range(3), key=expected.__getitem__
        )
    assert lyapunov.choose(100.0, est).scores[2] < 0  # under backlog, the action that grows the queue loses
    literal = make_selector("literal", THREE, weights)
    choice = literal.choose(5.0, est)
    assert (
        choice.scores == pytest.approx((2.0 * 4 + 5 * 2.0, 2.0 * 12 + 5 * 3.0, 2.0 * 4 + 5 * 1.0)) and choice.index == 1
    )
    assert lyapunov.decision_flops == 18 and literal.decision_flops == 12


def test_fixed_policies_and_bad_names():
    fixed = make_selector("b", THREE, DppWeights())
    choice = fixed.choose(50.0, _estimates((0.1, 0.2, 0.3), (1, 1, 1)))
    assert choice.index == 1 and choice.scores == (0.0, 1.0, 0.0) and fixed.decision_flops == 0 and fixed.name == "b"
    with pytest.raises(
        ValueError,
        match=r"policy: unknown 'greedy'; choose from lyapunov, literal, reinforce or an action name \(a, b, c\)",
    ):
        make_selector("greedy", THREE, DppWeights())
    with pytest.raises(ValueError, match="actions: expected at least one action"):
        make_selector("lyapunov", [], DppWeights())
    from flowdet_plugin.selection.selectors import FixedSelector

    with pytest.raises(ValueError, match=r"policy: no action named 'x'; actions are \['a', 'b', 'c'\]"):
        FixedSelector(THREE, DppWeights(), "x")
    assert make_selector("odn", paper_actions(), DppWeights()).choose(0.0, _estimates((0.1, 0.2), (1, 9))).index == 0


def test_records_are_frozen_and_a_slow_camera_rate_is_allowed():
    import dataclasses

    choice = make_selector("lyapunov", THREE, DppWeights()).choose(0.0, _estimates((0.1, 0.2, 0.3), (1, 2, 3)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        choice.index = 0
    q = ComputeQueue(0.5)  # one frame every two seconds
    assert q.update(4.0, 1.0) == (2.0, 1.0)


def test_reinforce_is_built_from_the_shipped_policy():
    from flowdet_plugin.selection.reinforce import ReinforceSelector

    sel = make_selector("reinforce", paper_actions(), DppWeights())
    assert isinstance(sel, ReinforceSelector) and sel.choose(0.0, _estimates((0.1, 0.2), (3, 5))).index in (0, 1)
