"""The perception step on a short clip: determinism, Hybrid's previous frame, replay == live."""

from __future__ import annotations

import pytest

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile


@pytest.fixture(scope="module")
def short_clip():
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    return list(SimulatedClip(load_scenario("stop_and_go"), seed=4, frames=6))


def test_same_seed_and_model_latency_give_identical_decision_traces(short_clip):
    from flowdet_plugin.perception.step import PerceptionStep

    profile = LatencyProfile(
        base_ms={"odn": 10.0, "hybrid": 40.0}, per_candidate_ms={"hybrid": 0.05}, platform_scale=3.0
    )
    traces = []
    for _ in range(2):
        step = PerceptionStep(policy="lyapunov", latency="model", profile=profile)
        traces.append([(d.to_records(), dec.to_record()) for d, dec in (step(f) for f in short_clip)])
    assert traces[0] == traces[1]
    decisions = [rec for _, rec in traces[0]]
    assert (
        decisions[0]["backlog_before"] == 0.0 and decisions[0]["action"] == "odn"
    )  # no P_hat yet: ties go to the first action
    for rec in decisions:
        cost = 3.0 * (10.0 if rec["action"] == "odn" else 40.0 + 0.05 * rec["candidates"])
        assert rec["latency_ms"] == pytest.approx(cost)
        assert rec["backlog_after"] == pytest.approx(max(rec["backlog_before"] + rec["arrivals"] - rec["service"], 0.0))
    assert set(decisions[1]["performance_estimates"]) == {"odn", "hybrid"}


def test_hybrid_that_did_not_run_on_the_previous_frame_still_has_it(short_clip):
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.flow.estimators import make_estimator
    from flowdet_plugin.hybrid.detector import HybridDetector

    hybrid = HybridDetector(load_detector("tiny", "cpu"), make_estimator("dis_ultrafast"))
    hybrid.observe(short_clip[0])  # another model processed frame 0
    result = hybrid(short_clip[1])
    assert result.used_flow and result.candidates >= len(result.detections)


@pytest.mark.parametrize("scheduler", ["fifo", "latest"])
def test_replay_on_recorded_outcomes_equals_a_live_run(short_clip, scheduler):
    from flowdet_plugin.perception.recording import record_outcomes
    from flowdet_plugin.perception.step import PerceptionStep
    from flowdet_plugin.selection.replay import replay

    profile = LatencyProfile(
        base_ms={"odn": 10.0, "hybrid": 16.0}, per_candidate_ms={"hybrid": 0.01}, platform_scale=15.0
    )
    config, fps = SelectionConfig(), 15.0  # the clip's camera rate
    recorded = record_outcomes(short_clip, config)
    for policy in ("lyapunov", "odn", "hybrid"):
        live = PerceptionStep(config, policy, "model", profile=profile, scheduler=scheduler, fps=fps)
        expected = [(dec.to_record(), dets.to_records()) for dets, dec in (live(f) for f in short_clip)]
        _, steps = replay(recorded, config, policy, profile=profile, scheduler=scheduler, fps=fps)
        assert [(d.to_record(), dets.to_records()) for d, dets in steps] == expected, policy
        skipped = [d.frame for d, _ in steps if d.skipped]
        # 150-240 ms cycles at 66.7 ms per frame: latest skips the frames overtaken while busy, fifo none
        assert (scheduler == "latest") == bool(skipped), (policy, skipped)
        assert all(len(dets) == 0 for d, dets in steps if d.skipped)
