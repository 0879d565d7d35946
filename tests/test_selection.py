"""Compute queue (Eq. 6-8) and the selectors of DESIGN §4.2 on hand-made numbers."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from flowdet_plugin.selection.config import Action, DppWeights, SelectionConfig, paper_actions
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.queue import ComputeQueue
from flowdet_plugin.selection.registry import make_selector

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
    assert actions[sel.choose(1e6, paper_estimates()).index].name == "hybrid"  # against Case 1 (DESIGN §4.2)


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


def test_model_latency_profile_is_base_plus_per_candidate_times_platform_scale():
    profile = LatencyProfile(
        base_ms={"odn": 10.0, "hybrid": 14.0}, per_candidate_ms={"hybrid": 0.01}, platform_scale=5.0
    )
    assert profile.cycle_s("odn", 100) == pytest.approx(0.05)
    assert profile.cycle_s("hybrid", 100) == pytest.approx(5.0 * 15.0 / 1000)
    with pytest.raises(ValueError, match="no cost for action 'complex'"):
        profile.cycle_s("complex")
    with pytest.raises(ValidationError, match="have no base_ms"):
        LatencyProfile(base_ms={"odn": 1.0}, per_candidate_ms={"hybrid": 0.1})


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


def test_model_latency_needs_a_cost_for_every_action():
    from flowdet_plugin.perception.step import PerceptionStep

    with pytest.raises(ValueError, match="no cost for action 'hybrid'"):
        PerceptionStep(latency="model", profile=LatencyProfile(base_ms={"odn": 10.0}))
    with pytest.raises(ValueError, match="latency: expected"):
        PerceptionStep(latency="wallclock")


def test_wrapper_around_a_plain_highway_env_passes_check_env_and_reports_perception():
    import warnings

    import gymnasium as gym
    import highway_env  # noqa: F401
    from gymnasium.utils.env_checker import check_env

    from flowdet_plugin import FlowDetPerception
    from renderers import CameraRig

    env = gym.make(
        "highway-v0",
        render_mode=None,
        config={"policy_frequency": 15, "simulation_frequency": 15, "vehicles_count": 10},
    )
    wrapped = FlowDetPerception(
        env, rig=CameraRig(320, 192, 70.0, (1.0, 0.0, 1.4), 2.0, 0.3, 250.0), image_observation=True
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # highway-env's own observation-bound warnings
        check_env(wrapped, skip_render_check=True)
    obs, info = wrapped.reset(seed=5)
    assert obs["image"].shape == (192, 320, 3) and info["flowdet"]["decision"]["frame"] == 0
    obs, _, _, _, info = wrapped.step(1)
    fd = info["flowdet"]
    assert fd["decision"]["frame"] == 1 and fd["frame"]["index"] == 1
    assert fd["decision"]["action"] in ("odn", "hybrid") and fd["scores"]["objects"] == sum(
        1 for o in fd["frame"]["objects"] if o["visible_box"] is not None and not o["ignore"]
    )
    wrapped.close()
    with pytest.raises(ValueError, match="expected a highway-env environment"):
        FlowDetPerception(gym.make("CartPole-v1"))


def test_queue_capacity_drops_the_overflow_and_counts_it():
    q = ComputeQueue(w_fps=10.0, capacity=5.0)
    for _ in range(3):
        q.update(1.0, 2.0)  # +8 frames per cycle
    assert q.backlog == 5.0 and q.dropped == pytest.approx(8 + 8 + 8 - 5)


def test_timely_scoring_uses_the_first_frame_at_or_after_availability():
    from flowdet_plugin.scoring.timely import timely_frame

    times = [0.0, 0.1, 0.2, 0.3]
    assert timely_frame(times, 0.0) == 0 and timely_frame(times, 0.15) == 2 and timely_frame(times, 0.2) == 2
    assert timely_frame(times, 9.0) == 3  # past the clip: its last frame


def test_flowdet_run_writes_every_promised_file_and_rejects_bad_input(tmp_path, capsys):
    from flowdet_plugin.cli import main

    out = tmp_path / "run"
    assert main(["run", "stop_and_go", "--frames", "8", "--seed", "4", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "annotated.mp4",
        "flowdet-manifest.json",
        "frames.jsonl",
        "latency_cdf.png",
        "queue.png",
        "summary.json",
    ]
    records = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert len(records) == 8 and {"decision", "detections", "scores", "timely_scores", "regime", "available_t"} <= set(
        records[0]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert (
        summary["frames"] == 8 and summary["decision_flops"] == 12 and {"capture", "timely"} <= set(summary["overall"])
    )
    assert set(summary["wall_ms_per_frame"]) == {"render_and_ground_truth", "perception", "scoring_and_writing"}
    assert "frames/s" in capsys.readouterr().out
    assert main(["run", "stop_and_go", "--policy", "greedy", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "unknown 'greedy'" in capsys.readouterr().err
    assert main(["run", "stop_and_go", "--V", "-1", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "V: Input should be greater than or equal to 0" in capsys.readouterr().err
    assert main(["run", "stop_and_go", "--size", "320by192", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "size: expected WIDTHxHEIGHT in pixels" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # nothing half-written


def test_replay_on_recorded_outcomes_equals_a_live_run(short_clip):
    from flowdet_plugin.perception.recording import record_outcomes
    from flowdet_plugin.perception.step import PerceptionStep
    from flowdet_plugin.selection.config import SelectionConfig
    from flowdet_plugin.selection.replay import replay

    profile = LatencyProfile(
        base_ms={"odn": 10.0, "hybrid": 16.0}, per_candidate_ms={"hybrid": 0.01}, platform_scale=15.0
    )
    config = SelectionConfig()
    recorded = record_outcomes(short_clip, config)
    for policy in ("lyapunov", "odn", "hybrid"):
        live = PerceptionStep(config, policy, "model", profile)
        expected = [(dec.to_record(), dets.to_records()) for dets, dec in (live(f) for f in short_clip)]
        _, steps = replay(recorded, config, policy, profile)
        assert [(d.to_record(), dets.to_records()) for d, dets in steps] == expected, policy


def test_flowdet_compare_writes_fig4_and_a_row_per_policy(tmp_path, capsys):
    from flowdet_plugin.cli import main

    assert (
        main(
            [
                "compare",
                "stop_and_go",
                "--frames",
                "6",
                "--seed",
                "4",
                "--out",
                str(tmp_path),
                "--policies",
                "odn",
                "hybrid",
                "lyapunov",
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "compare.json").read_text())
    assert list(data["policies"]) == ["odn", "hybrid", "lyapunov"]
    assert data["policies"]["odn"]["action_share"] == {"odn": 1.0, "hybrid": 0.0}
    assert (tmp_path / "compare_fig4.png").exists() and "| lyapunov |" in capsys.readouterr().out
    assert main(["compare", "--frames", "6", "--out", str(tmp_path / "bad"), "--policies", "greedy"]) == 2


def test_vsweep_spans_odn_to_hybrid_and_writes_the_tradeoff_plot(tmp_path):
    from flowdet_plugin.cli import main

    assert main(["experiment", "vsweep", "--frames", "8", "--seed", "4", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "vsweep.json").read_text())
    by_v = {p["V"]: p for p in data["points"]}
    assert by_v[0.0]["hybrid_share"] == 0.0 and data["ends"]["hybrid"]["hybrid_share"] == 1.0
    assert by_v[90.0]["utility"] >= by_v[0.0]["utility"]
    assert (tmp_path / "vsweep_tradeoff.png").exists()


def test_reinforce_network_shapes_flops_and_shipped_weights(tmp_path):
    import torch

    from flowdet_plugin.selection.reinforce import PolicyNet, load_policy, save_policy, state_vector

    net = PolicyNet(2)
    shapes = [tuple(p.shape) for name, p in net.named_parameters() if name.endswith("weight")]
    assert shapes == [(128, 10), (128, 128), (2, 128)]  # Table 6: 10x128, 128x128, 128x2
    assert net.flops() == 2 * (10 * 128 + 128 * 128 + 128 * 2) + 128 + 128 + 2  # paper: 35,582
    state = state_vector(12.0, 1, paper_actions(), [5.0, 8.0], DppWeights())
    assert state.shape == (10,) and net(torch.from_numpy(state)).shape == (2,)
    sel = make_selector("reinforce", paper_actions(), DppWeights())  # the shipped policy
    assert sel.choose(0.0, paper_estimates()).index in (0, 1) and sel.decision_flops == net.flops()
    save_policy(net, tmp_path / "p.safetensors", {"test": True})
    reloaded = load_policy(tmp_path / "p.safetensors")
    assert torch.equal(reloaded(torch.from_numpy(state)), net.eval()(torch.from_numpy(state)))
    with pytest.raises(ValueError, match="does not hold a 3-action policy"):
        load_policy(tmp_path / "p.safetensors", actions=3)
    with pytest.raises(ValueError, match="no policy weights"):
        load_policy(tmp_path / "missing.safetensors")


def test_train_policy_refuses_evaluation_seeds(capsys):
    from flowdet_plugin.cli import main

    assert main(["train-policy", "--seed", "3", "--out", "/tmp/never.safetensors"]) == 2
    assert "training seeds >= 10000" in capsys.readouterr().err


def test_offline_optimum_matches_brute_force_and_bounds_every_schedule():
    import itertools

    import numpy as np

    from flowdet_plugin.selection.offline_optimum import offline_optimum

    rng = np.random.default_rng(3)
    costs = rng.uniform(1.0, 3.0, (7, 3))
    scores = rng.integers(0, 6, (7, 3)).astype(float)
    schedules = list(itertools.product(range(3), repeat=7))
    for budget in (costs.min(1).sum(), 12.0, 15.0, costs.max(1).sum() + 1):
        feasible = [
            sum(scores[i, k] for i, k in enumerate(s))
            for s in schedules
            if sum(costs[i, k] for i, k in enumerate(s)) <= budget + 1e-12
        ]
        best = offline_optimum(costs, scores, budget)
        gap = float((scores.max(1) - scores.min(1)).max())
        assert max(feasible) - 1e-9 <= best["score"] <= max(feasible) + gap  # LP bound, within one frame's gap
        assert best["cost"] <= budget + 1e-9
    assert offline_optimum(costs, scores, 1e9)["score"] == scores.max(1).sum()
    with pytest.raises(ValueError, match="below the cheapest"):
        offline_optimum(costs, scores, 1.0)


def test_latency_calibration_recovers_base_and_slope_despite_spikes():
    import numpy as np

    from flowdet_plugin.perception.calibrate import fit_line

    rng = np.random.default_rng(0)
    candidates = rng.integers(10, 300, 400)
    ms = 6.0 + 0.01 * candidates + rng.normal(0, 0.05, 400)
    ms[::25] += 40.0  # steal spikes
    fit = fit_line(candidates, ms)
    assert fit["base_ms"] == pytest.approx(6.0, abs=0.05) and fit["per_candidate_ms"] == pytest.approx(0.01, abs=3e-4)
    assert 0.03 <= fit["outlier_fraction"] <= 0.06 and fit["r2"] > 0.99
    flat = fit_line(candidates, 9.0 - 0.001 * candidates)  # cheaper with more candidates: no negative slope
    assert flat["per_candidate_ms"] == 0.0


def test_catalogue_scenarios_are_gymnasium_envs_with_perception_in_the_loop():
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import flowdet_plugin

    ids = flowdet_plugin.register_envs()
    assert "flowdet/stop_and_go-v0" in ids and all(i in gym.registry for i in ids)
    env = gym.make("flowdet/stop_and_go-v0", frames=4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the checker's advice on non-normalised Box actions
        check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=4)
    assert obs.shape == (384, 640, 3) and info["flowdet"]["frame"]["index"] == 0
    steps, truncated = 0, False
    while not truncated:
        obs, reward, terminated, truncated, info = env.step([info["profile_speed"]])
        steps += 1
        assert not terminated and 0.0 <= reward <= 1.0
    assert steps == 3 and info["flowdet"]["decision"]["frame"] == 3
    with pytest.raises(ValueError, match="ego_target_speed"):
        env.unwrapped._sim.step(ego_target_speed=float("nan"))
    env.close()
