"""The compute queue (Eq. 6-8) and the selectors' rules, value by value, guards included."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from flowdet_plugin.selection.config import Action, DppWeights, SelectionConfig, paper_actions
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
    assert q.dropped == 0.0 and q.overflows == 0
    assert q.update(0.4, 1.5) == (4.0, 4.0)  # 4 + 4 - 1.5 = 6.5 -> 2.5 dropped
    assert q.dropped == 2.5 and q.overflows == 1  # one cycle overflowed
    assert q.update(0.3, 2.0) == (3.0, 4.0) and q.overflows == 2 and q.dropped == 3.5  # 4 + 3 - 2 = 5 -> 1 more
    assert q.update(0.1, 6.0) == (1.0, 0.0)  # 4 + 1 - 6 < 0 -> 0
    assert q.overflows == 2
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
        match=r"policy: unknown 'greedy'; choose from lyapunov, lyapunov_timely, lyapunov_function, literal, reinforce "
        r"or an action name \(a, b, c\)",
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


ODN_S, HYBRID_S = 0.067, 0.133  # the paper's CPU cycle times [s]


def paper_estimates(odn_count: float = 5.0, hybrid_count: float = 8.0) -> list[ActionEstimate]:
    odn, hybrid = ActionEstimate(ODN_S), ActionEstimate(HYBRID_S)
    odn.observe(ODN_S, int(odn_count))
    hybrid.observe(HYBRID_S, int(hybrid_count))
    return [odn, hybrid]


def test_queue_adds_arrivals_subtracts_service_and_clips_at_zero():
    q = ComputeQueue(w_fps=30.0)
    a, backlog = q.update(0.133, 3.64)  # 3.99 frames arrive, 3.64 served
    assert a == pytest.approx(3.99) and backlog == pytest.approx(0.35)
    _, backlog = q.update(0.067, 2.41)  # 2.01 arrive, 2.41 served: 0.35 - 0.40 -> clipped
    assert backlog == 0.0
    with pytest.raises(ValueError, match="cycle time"):
        q.update(-0.1, 1.0)


def test_lyapunov_case1_huge_backlog_picks_the_fastest_and_case2_empty_queue_the_most_accurate():
    actions = paper_actions()
    sel = make_selector("lyapunov", actions, DppWeights())
    est = paper_estimates()
    assert actions[sel.choose(0.0, est).index].name == "hybrid"  # Case 2: 1.005 * 8 > 5
    assert actions[sel.choose(1e6, est).index].name == "odn"  # Case 1: only ODN drains the queue
    choice = sel.choose(10.0, est)
    assert choice.arrivals == pytest.approx((30 * ODN_S, 30 * HYBRID_S))
    assert choice.scores[1] == pytest.approx(90 * 1.005 * 8 - 10.0 * (30 * HYBRID_S - 3.64))


def test_literal_rule_is_the_printed_formula_and_picks_hybrid_under_backlog():
    actions = paper_actions()
    sel = make_selector("literal", actions, DppWeights())
    choice = sel.choose(50.0, paper_estimates())
    assert choice.scores == pytest.approx((90 * 5 + 50 * 2.41, 90 * 1.005 * 8 + 50 * 3.64))
    assert actions[sel.choose(1e6, paper_estimates()).index].name == "hybrid"  # against Case 1 (docs/design.md §4.2)


def test_any_action_list_works_and_fixed_policies_never_switch():
    actions = [
        Action(name=n, service=s, performance_weight=w)
        for n, s, w in (
            ("tiny", 2.4, 1.0),
            ("tiny+flow", 3.6, 1.005),
            ("complex", 1.2, 1.1),
            ("complex+flow", 0.9, 1.12),
        )
    ]
    est = [ActionEstimate(c) for c in (0.067, 0.133, 0.2, 0.25)]
    for e, n in zip(est, (5, 8, 6, 9)):
        e.observe(e.prior_cycle_s, n)
    lyapunov = make_selector("lyapunov", actions, DppWeights())
    assert actions[lyapunov.choose(0.0, est).index].name == "complex+flow"
    assert actions[lyapunov.choose(1e6, est).index].name == "tiny"
    assert lyapunov.decision_flops == 24
    fixed = make_selector("complex", actions, DppWeights())
    assert {fixed.choose(q, est).index for q in (0.0, 10.0, 1e6)} == {2} and fixed.decision_flops == 0


def test_unobserved_action_borrows_the_pooled_detection_count():
    odn, hybrid = ActionEstimate(ODN_S), ActionEstimate(HYBRID_S)
    odn.observe(ODN_S, 6)
    choice = make_selector("lyapunov", paper_actions(), DppWeights()).choose(0.0, [odn, hybrid])
    assert choice.performance == pytest.approx((6.0, 1.005 * 6.0))


def test_bad_selection_input_gets_a_clear_error():
    with pytest.raises(ValueError, match="unknown 'greedy'"):
        make_selector("greedy", paper_actions(), DppWeights())
    with pytest.raises(ValidationError, match="V"):
        DppWeights(V=-1.0)
    with pytest.raises(ValidationError, match="actions"):
        SelectionConfig(actions=[])
    with pytest.raises(ValidationError, match="unique"):
        SelectionConfig(actions=[Action(name="odn", service=1.0), Action(name="odn", service=2.0)])
    with pytest.raises(ValueError, match="at least one action"):
        make_selector("lyapunov", [], DppWeights())


def test_queue_capacity_drops_the_overflow_and_counts_it():
    q = ComputeQueue(w_fps=10.0, capacity=5.0)
    for _ in range(3):
        q.update(1.0, 2.0)  # +8 frames per cycle
    assert q.backlog == 5.0 and q.dropped == pytest.approx(8 + 8 + 8 - 5)


def test_a_scripted_selector_replays_its_script_and_refuses_more():
    from flowdet_plugin.selection.selectors import ScriptedSelector

    config = SelectionConfig()
    selector = ScriptedSelector(config.actions, config.weights, [1, 0, 1])
    estimates = [ActionEstimate(0.1), ActionEstimate(0.2)]
    picks = [selector.choose(0.0, estimates) for _ in range(3)]
    assert [p.index for p in picks] == [1, 0, 1] and picks[0].scores == (0.0, 1.0)
    with pytest.raises(ValueError, match="script: 3 decisions given, a decision 4 asked"):
        selector.choose(0.0, estimates)
    selector.reset()  # a new episode replays it from the start
    assert selector.choose(0.0, estimates).index == 1 and selector.decision_flops == 0
    ScriptedSelector(config.actions, config.weights, [0, 1])  # both ends of the range are actions
    for bad in ([2], [-1]):
        with pytest.raises(ValueError, match=r"script: action indices must lie in 0\.\.1"):
            ScriptedSelector(config.actions, config.weights, bad)


def test_a_choice_is_built_by_keyword_and_cannot_change():
    import dataclasses

    from flowdet_plugin.selection.selectors import Choice

    with pytest.raises(TypeError):
        Choice(0, (1.0,), (1.0,), (1.0,))
    choice = Choice(index=0, performance=(1.0,), arrivals=(1.0,), scores=(1.0,))
    with pytest.raises(dataclasses.FrozenInstanceError):
        choice.index = 1
