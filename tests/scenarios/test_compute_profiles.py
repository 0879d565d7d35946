"""The platform's compute over time: named profiles by hand, in a scenario's YAML, and under a selection loop."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from flowdet_plugin.perception.competing_load import CompetingLoad
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeSpec, compute_of


def test_bursty_is_slow_for_the_last_two_seconds_of_every_six():
    bursty = compute_of("bursty")
    times = [0.0, 3.99, 4.0, 5.99, 6.0, 9.99, 10.0, 12.0]
    assert [bursty.slowdown(t) for t in times] == [1.0, 1.0, 1.8, 1.8, 1.0, 1.0, 1.8, 1.0]


def test_throttled_ramps_to_its_limit_and_holds_it():
    throttled = compute_of("throttled")  # from 5 s, over 10 s, to 1.5x
    assert [throttled.slowdown(t) for t in (0.0, 5.0, 10.0, 15.0, 60.0)] == pytest.approx([1.0, 1.0, 1.25, 1.5, 1.5])
    assert compute_of(None).slowdown(7.0) == 1.0 and compute_of(None).steady


def test_a_scenario_names_its_compute_or_gives_its_parameters_and_bad_ones_are_named(tmp_path):
    base = load_scenario("cruise").model_dump()
    assert load_scenario("cruise").compute.profile == "steady"
    named = type(load_scenario("cruise")).model_validate({**base, "compute": "bursty"})
    assert named.compute.profile == "bursty" and named.compute.burst_slowdown == 1.8
    tuned = named.with_overrides(compute={"profile": "throttled", "throttle_slowdown": 2.0})
    assert tuned.compute.slowdown(100.0) == 2.0
    with pytest.raises(ValidationError, match="compute"):
        type(named).model_validate({**base, "compute": "fast"})
    with pytest.raises(ValidationError, match=r"compute.burst_s \(6.0 s\) must be shorter than compute.period_s"):
        ComputeSpec(profile="bursty", burst_s=6.0)
    with pytest.raises(ValidationError, match="extra"):
        ComputeSpec(profile="bursty", burst_slowdwn=2.0)


def test_a_selection_loop_under_a_burst_is_charged_the_slower_cycles_it_then_sees():
    profile = LatencyProfile(base_ms={"odn": 100.0, "hybrid": 200.0})
    bursty = compute_of("bursty")
    loop = SelectionLoop(
        SelectionConfig(),
        "odn",
        "model",
        profile=profile,
        queue_capacity=None,
        scheduler="fifo",
        fps=10.0,
        slowdown=bursty.slowdown,
    )
    latencies = {}
    for i in range(70):  # 7 s at 10 fps; odn keeps up (b = 2.41), so each frame starts at its capture
        t = i / 10.0
        latencies[round(t, 1)] = loop.charge(
            loop.decide(t), t, i, candidates=0, detections=0, used_flow=False, wall_s=None
        ).latency_ms
    assert latencies[3.9] == pytest.approx(100.0) and latencies[4.0] == pytest.approx(180.0)
    assert latencies[5.9] == pytest.approx(180.0) and latencies[6.0] == pytest.approx(100.0)


def test_a_competing_load_follows_the_slowdown_it_is_set_to_and_ends():
    with CompetingLoad(workers=1) as load:
        load.set(1.8)
        assert load.level == pytest.approx(0.8)
        load.set(3.0)
        assert load.level == 1.0  # at most every slice busy
        load.set(1.0)
        assert load.level == 0.0
        procs = list(load._procs)
        assert all(p.is_alive() for p in procs)
    assert not any(p.is_alive() for p in procs)
