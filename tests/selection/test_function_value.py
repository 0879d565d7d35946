"""The function-aware utility by hand: range while the road is clear at speed, freshness when a lead closes in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowdet_plugin.selection.action_sets import size_actions
from flowdet_plugin.selection.config import DppWeights
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.function_value import FunctionContext, FunctionValue
from flowdet_plugin.selection.registry import make_selector

VALUE = FunctionValue()  # look 4.5 s ahead, margin 10 m, urgent below a TTC of 4 s


def test_the_need_is_the_distance_travelled_in_the_lookahead_while_nothing_closes_in():
    need = VALUE.need(FunctionContext(ego_speed_mps=30.0))
    assert need.distance_m == pytest.approx(30.0 * 4.5 + 10.0) and need.urgency == 0.0
    assert math.isinf(need.ttc_s)
    assert VALUE.value(need, 145.0, 0.3) == pytest.approx(1.0)  # covers the 145 m it needs
    assert VALUE.value(need, 90.0, 0.3) == pytest.approx(90.0 / 145.0)
    standing = VALUE.need(FunctionContext(ego_speed_mps=0.0))
    assert standing.distance_m == 10.0 and VALUE.value(standing, 50.0, 1.0) == 1.0  # every action covers it


def test_a_closing_lead_caps_the_distance_and_makes_freshness_count():
    need = VALUE.need(FunctionContext(ego_speed_mps=20.0, lead_gap_m=20.0, closing_mps=10.0))
    assert need.ttc_s == pytest.approx(2.0) and need.urgency == 1.0
    assert need.distance_m == pytest.approx(1.5 * 30.0)  # the lead ranged well inside an action's range
    assert VALUE.value(need, 90.0, 0.2) == pytest.approx(0.9)  # 1 - 0.2 s / 2 s
    assert VALUE.value(need, 150.0, 0.5) == pytest.approx(0.75)  # more range buys nothing now
    assert VALUE.value(need, 22.5, 0.2) == pytest.approx(0.45)  # one that sees half of the 45 m: half of it
    noisy = VALUE.need(FunctionContext(ego_speed_mps=20.0, lead_gap_m=80.0, closing_mps=60.0))
    assert noisy.ttc_s == pytest.approx(4.0)  # the closing speed is at most the ego's own
    far = VALUE.need(FunctionContext(ego_speed_mps=20.0, lead_gap_m=80.0, closing_mps=5.0))  # TTC 16 s
    assert far.urgency == pytest.approx(0.25)
    touching = VALUE.need(FunctionContext(ego_speed_mps=5.0, lead_gap_m=0.0, closing_mps=5.0))
    assert touching.ttc_s == 0.0 and VALUE.value(touching, 90.0, 0.2) == 0.0  # no time left for any result
    opening = VALUE.need(FunctionContext(ego_speed_mps=20.0, lead_gap_m=30.0, closing_mps=-2.0))
    assert opening.urgency == 0.0 and opening.distance_m == pytest.approx(60.0)


def _choose(context: FunctionContext, backlog: float = 0.0) -> str:
    actions = [a.model_copy(update={"range_m": r}) for a, r in zip(size_actions(), (60.0, 90.0, 100.0, 150.0))]
    selector = make_selector("lyapunov_function", actions, DppWeights(V=3.0, w_fps=15.0))
    selector.observe_result(0.0, 1, np.zeros((0, 4)))  # an empty road: no matches to weigh
    selector.observe_function(context)
    estimates = [ActionEstimate(c) for c in (0.05, 0.08, 0.10, 0.16)]  # [s] every action keeps up at 15 fps
    return actions[selector.choose(backlog, estimates).index].name


def test_the_rule_buys_range_on_a_clear_road_at_speed_and_latency_when_a_lead_is_close():
    assert _choose(FunctionContext(ego_speed_mps=30.0)) == "odn_800"  # 145 m needed: only 800x480 sees it
    assert _choose(FunctionContext(ego_speed_mps=30.0, lead_gap_m=10.0, closing_mps=10.0)) == "odn_320"
    assert _choose(FunctionContext(ego_speed_mps=30.0), backlog=20.0) == "odn_320"  # a backlog: drain first


def test_the_rule_needs_a_calibrated_range_for_every_action():
    assert all(a.range_m for a in size_actions())  # the shipped sets carry theirs
    uncalibrated = [a.model_copy(update={"range_m": None}) if a.name == "odn" else a for a in size_actions()]
    with pytest.raises(ValueError, match=r"actions \['odn'\] have no calibrated range_m"):
        make_selector("lyapunov_function", uncalibrated, DppWeights())


def test_the_function_value_is_taken_after_the_horizon_and_counted_in_the_decision_cost():
    actions = [a.model_copy(update={"range_m": r}) for a, r in zip(size_actions(), (60.0, 90.0, 100.0, 150.0))]
    selector = make_selector("lyapunov_function", actions, DppWeights(V=3.0, w_fps=15.0))
    timely = make_selector("lyapunov_timely", actions, DppWeights(V=3.0, w_fps=15.0))
    context = FunctionContext(ego_speed_mps=20.0, lead_gap_m=20.0, closing_mps=10.0)  # TTC 2 s: freshness counts
    selector.observe_function(context)
    estimates = [ActionEstimate(c) for c in (0.05, 0.08, 0.10, 0.16)]  # [s]
    perf, _ = selector.estimates_of(estimates, 3.0)  # Q = 3 frames at 15 fps: 0.2 s to wait
    need = VALUE.need(context)
    for p, a, e in zip(perf, actions, estimates):  # an empty match window: the timely part is 0
        assert p == pytest.approx(VALUE.value(need, a.range_m, 0.2 + 1.5 * e.cycle_s))
    per_action = FunctionValue.VALUE_FLOPS * len(actions)
    assert selector.decision_flops == timely.decision_flops + FunctionValue.NEED_FLOPS + per_action
    assert selector.decision_flops == 113  # (11 + 7) x 4 + 2 for the timely rule, 11 for the need, 4 x 7 values


def test_the_function_rule_weighs_the_last_thirty_results_as_the_timely_rule_does():
    actions = [a.model_copy(update={"range_m": 100.0}) for a in size_actions()]
    box = np.array([[100.0, 100.0, 140.0, 120.0]])
    rules = [
        make_selector(name, actions, DppWeights(V=1.0, w_fps=15.0)) for name in ("lyapunov_function", "lyapunov_timely")
    ]
    closing = FunctionContext(ego_speed_mps=20.0, lead_gap_m=20.0, closing_mps=10.0)  # TTC 2 s: freshness counts
    rules[0].observe_function(closing)
    for rule in rules:
        rule.observe_result(0.0, 0, np.repeat(box, 31, 0))  # a crowded first result, then 30 of one box each
        for k in range(1, 31):
            rule.observe_result(0.1 * k, 0, box)
    estimates = [ActionEstimate(0.05) for _ in actions]
    function, timely = (rule.estimates_of(estimates)[0] for rule in rules)  # no backlog given: Q = 0
    a = actions[0]
    scene = 1 * a.expected_precision / a.match_yield  # M_hat of one box per result: the crowd is forgotten
    assert timely[0] == pytest.approx(a.match_yield * scene * rules[1].motion.kept_fraction(1.5 * 0.05))
    assert function[0] - timely[0] == pytest.approx(VALUE.value(VALUE.need(closing), 100.0, 0.075))  # h = 1.5 p
