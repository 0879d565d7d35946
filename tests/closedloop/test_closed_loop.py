"""Perception in the loop: range from boxes, delayed results, criteria (the function: test_reference_function.py)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import small_scenario

from flowdet_plugin.closedloop.criteria import evaluate, failures, measure
from flowdet_plugin.closedloop.delayed import DelayedResults
from flowdet_plugin.closedloop.geometry import box_ranges
from flowdet_plugin.closedloop.measurements import MeasurementNoise, box_objects
from flowdet_plugin.closedloop.tracking import nearest_in_path
from flowdet_plugin.types import EgoState
from renderers import CameraRig
from scenarios.spec import CriteriaSpec


def test_range_from_a_box_bottom_inverts_the_camera_projection():
    rig = CameraRig(width=640, height=384, hfov_deg=70.0, mount=(1.0, 0.0, 1.4), pitch_deg=2.0, near=0.3, far=250.0)
    ego = EgoState(x=100.0, y=-3.0, speed=20.0, yaw=0.3)
    camera = rig.camera_model(ego)
    heading, left = np.array([np.cos(0.3), np.sin(0.3)]), np.array([-np.sin(0.3), np.cos(0.3)])
    world_to_cam = np.linalg.inv(camera.camera_to_world)
    for forward, lateral in [(12.0, 0.5), (35.0, -1.2), (80.0, 3.5)]:
        xy = np.array([ego.x, ego.y]) + forward * heading + lateral * left
        p = world_to_cam @ np.array([xy[0], xy[1], 0.0, 1.0])
        u, v = camera.fx * p[0] / p[2] + camera.cx, camera.fy * p[1] / p[2] + camera.cy
        (r,) = box_ranges(camera, ego, np.array([[u - 10, v - 20, u + 10, v]]))
        assert r.forward == pytest.approx(forward, rel=1e-6) and r.lateral == pytest.approx(lateral, abs=1e-6)
    (above,) = box_ranges(camera, ego, np.array([[300, 10, 340, 40]]))  # bottom above the horizon
    assert above is None


def _lead_gap(frame, boxes):
    objects = box_objects(frame.camera, frame.ego, boxes, t_capture=frame.t, ego_length=5.0, noise=MeasurementNoise())
    lead = nearest_in_path(objects, half_width=1.6)
    return None if lead is None else lead.position.x


def test_lead_gap_from_the_rendered_ground_truth_box_matches_the_simulator():
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    spec = load_scenario("lead_brake")
    frame = next(iter(SimulatedClip(spec, seed=3, frames=1)))
    boxes = np.array([o.visible_box for o in frame.objects if o.visible_box is not None])
    assert _lead_gap(frame, boxes) == pytest.approx(spec.lead.gap, rel=0.05)  # 40 m scripted, flat road
    ranges = box_ranges(frame.camera, frame.ego, boxes)
    beside = np.array([b for b, r in zip(boxes, ranges) if r is not None and abs(r.lateral) > 3.0])
    assert len(beside) >= 2 and _lead_gap(frame, beside) is None  # vehicles in the next lanes are not leads


def test_delayed_results_arrive_after_queueing_and_processing():
    buf = DelayedResults()
    buf.push(0.145, "frame0")  # ODN at 145 ms
    buf.push(1 / 15 + 1.5 / 15 + 0.264, "frame1")  # Hybrid behind a backlog of 1.5 frames
    buf.push(2 / 15 + 0.145, "frame2")
    assert buf.ready(0.1) == [] and buf.ready(0.145) == ["frame0"]
    assert buf.ready(0.3) == ["frame2"]  # frame 2 overtakes frame 1, which waits in the queue
    assert buf.ready(0.431) == ["frame1"] and len(buf) == 0


def _trace(gaps, lead_speeds, ego_speeds, crashed_at=None):
    from flowdet_plugin.closedloop.runner import true_lead_metrics

    return [
        {
            "t": i * 0.5,
            "closed_loop": {
                "truth": true_lead_metrics((g, lv), ev),
                "crashed": crashed_at is not None and i >= crashed_at,
            },
        }
        for i, (g, lv, ev) in enumerate(zip(gaps, lead_speeds, ego_speeds))
    ]


def _summary(trace, q_mean=0.5, q_max=1.0, recall=0.6, last_event_s=0.0):
    scores = {"timely": {"recall": recall}}
    return {
        "collision": any(r["closed_loop"]["crashed"] for r in trace),
        "queue": {"time_average": q_mean, "max": q_max},
        "overall": scores,
        "per_regime": {"moving": scores},
        "last_event_s": last_event_s,
    }


def test_criteria_on_hand_made_traces():
    criteria = CriteriaSpec(
        min_ttc_s=1.5,
        min_headway_s=0.8,
        min_gap_m=2.0,
        max_queue_mean=5.0,
        max_queue_max=20.0,
        min_recall={"overall": 0.5},
    )
    safe = _trace([40, 30, 20, 15], [25, 20, 15, 15], [25, 25, 20, 15])  # TTC 30/5 = 6, 20/5 = 4 s
    results = evaluate(criteria, measure(safe, _summary(safe)))
    assert [r.name for r in results] == [
        "no_collision",
        "min_ttc_s",
        "min_headway_s",
        "min_gap_m",
        "max_queue_mean",
        "max_queue_max",
        "min_recall[overall]",
    ]
    assert all(r.passed for r in results) and failures(results) == ""
    assert {r.name: r.value for r in results}["min_ttc_s"] == pytest.approx(4.0)
    tight = _trace([40, 12, 6], [25, 10, 5], [25, 20, 15])  # TTC 1.2 s, headway 0.4 s
    bad = {r.name for r in evaluate(criteria, measure(tight, _summary(tight, q_max=25.0, recall=0.4))) if not r.passed}
    assert bad == {"min_ttc_s", "min_headway_s", "max_queue_max", "min_recall[overall]"}


def test_a_collision_fails_the_scenario():
    crash = _trace([10, 3, 0.0], [5, 0, 0], [15, 10, 0], crashed_at=2)
    results = evaluate(CriteriaSpec(), measure(crash, _summary(crash)))
    assert not next(r for r in results if r.name == "no_collision").passed and "no_collision" in failures(results)


def test_a_criterion_that_was_not_measured_is_skipped_not_passed():
    criteria = CriteriaSpec(
        min_ttc_s=1.5, min_headway_s=0.8, min_gap_m=2.0, min_recall={"overall": 0.5, "stopped": 0.5}
    )
    level = _trace([40, 40, 40], [25, 25, 25], [25, 25, 25])  # the lead never closes in: no TTC
    results = {r.name: r for r in evaluate(criteria, measure(level, _summary(level)))}
    assert results["min_ttc_s"].skipped == "no leader closed in" and not results["min_ttc_s"].passed
    assert results["min_recall[stopped]"].skipped == "no vehicle to find in stopped frames"
    assert results["min_gap_m"].outcome == "passed" and "min_ttc_s: None (limit 1.5) skipped" in failures(
        list(results.values())
    )
    # ended at 1 s, before an event at 6 s: what passed so far is skipped, a limit already broken still fails
    short = _trace([40, 12, 6], [25, 10, 5], [25, 20, 15])  # TTC 1.2 s
    measured = measure(short, _summary(short, recall=0.9, last_event_s=6.0))
    results = {r.name: r for r in evaluate(criteria, measured)}
    why = "the run ended at 1.0 s, before the scenario's last scripted event at 6 s"
    assert {n for n, r in results.items() if r.skipped == why} == {"no_collision", "min_gap_m", "min_recall[overall]"}
    assert results["min_ttc_s"].outcome == "failed" and results["min_headway_s"].outcome == "failed"
    low_recall = evaluate(CriteriaSpec(min_recall={"overall": 0.95}), measured)[-1]  # an average may still rise
    assert low_recall.name == "min_recall[overall]" and low_recall.skipped == why
    # a maximum queue above its limit stays broken; a time-average above it can still fall
    busy = measure(short, _summary(short, q_mean=9.0, q_max=30.0, last_event_s=6.0))
    queue = {r.name: r for r in evaluate(CriteriaSpec(max_queue_mean=5.0, max_queue_max=20.0), busy)}
    assert queue["max_queue_max"].outcome == "failed" and queue["max_queue_mean"].skipped == why


def test_a_scenarios_last_scripted_event_and_a_run_that_ends_before_it():
    from flowdet_plugin.closedloop.criteria import last_event_s, planned_end_s, short_run_warning
    from scenarios.catalogue import load_scenario

    lead_brake = load_scenario("lead_brake")  # the lead brakes at 6 s and drives off at 12 s
    assert last_event_s(lead_brake) == 12.0 and last_event_s(load_scenario("cruise")) == 0.0
    assert planned_end_s(lead_brake, frames=40, fps=None) == pytest.approx(39 / 15)
    assert planned_end_s(lead_brake, frames=None, fps=30.0) == pytest.approx((22 * 30 - 1) / 30)
    warning = short_run_warning(lead_brake, frames=40, fps=None)
    assert "the run ended at 2.6 s, before the scenario's last scripted event at 12 s" in warning
    assert short_run_warning(lead_brake, frames=None, fps=None) is None


def test_criteria_that_check_nothing_are_refused(tmp_path):
    from pydantic import ValidationError

    from scenarios.catalogue import ScenarioError, load_scenario

    with pytest.raises(ValidationError, match="criteria check nothing"):
        CriteriaSpec(no_collision=False, min_ttc_s=None)
    path = small_scenario(
        tmp_path,
        "lead_brake",
        criteria={**dict.fromkeys(CriteriaSpec.model_fields), "no_collision": False, "min_recall": {}},
    )
    with pytest.raises(ScenarioError, match=r"lead_brake\.yaml:\n  criteria: .*criteria check nothing"):
        load_scenario(path)


def _case(results, error=None):
    return {"scenario": "lead_brake", "name": "lyapunov[seed=1]", "time_s": 1.0, "results": results, "error": error}


def test_junit_marks_an_unmeasured_case_skipped_with_its_reasons():
    import xml.etree.ElementTree as ET

    from flowdet_plugin.closedloop.criteria import CriterionResult
    from flowdet_plugin.closedloop.junit import junit_xml

    ok = CriterionResult(name="min_gap_m", value=40.0, limit=2.0, passed=True).to_record()
    unmeasured = CriterionResult(
        name="min_ttc_s", value=None, limit=1.5, passed=False, skipped="no leader closed in"
    ).to_record()
    broken = CriterionResult(name="max_queue_max", value=30.0, limit=20.0, passed=False).to_record()
    root = ET.fromstring(junit_xml([_case([ok, unmeasured]), {**_case([unmeasured, broken]), "name": "odn[seed=1]"}]))
    suite = root.find("testsuite")
    assert (suite.get("tests"), suite.get("skipped"), suite.get("failures")) == ("2", "1", "1")
    skipped_case, failed_case = suite.findall("testcase")
    assert skipped_case.find("skipped").get("message") == "not measured: no leader closed in (min_ttc_s)"
    assert skipped_case.find("failure") is None and failed_case.find("skipped") is None
    assert failed_case.find("failure").text == "max_queue_max: 30.0 (limit 20.0)"
    props = {p.get("name"): p.get("value") for p in skipped_case.iter("property")}
    assert props == {"min_gap_m": "40.0", "min_ttc_s": "not measured"}


@pytest.mark.slow
def test_a_short_scenario_test_warns_is_skipped_and_an_interrupted_rerun_keeps_the_old_junit(
    tmp_path, capsys, monkeypatch
):
    from flowdet_plugin.cli import main
    from flowdet_plugin.sweep import runner

    scenario = small_scenario(tmp_path, "lead_brake")
    out = tmp_path / "tests"
    argv = ["test-scenarios", str(scenario), "--frames", "4", "--workers", "1", "--out", str(out)]
    assert main(argv) == 0  # skipped is not failed
    captured = capsys.readouterr()
    assert (
        "warning: lead_brake: the run ended at 0.2 s, before the scenario's last scripted event at 12 s" in captured.err
    )
    assert "SKIP the run ended at 0.2 s" in captured.out and "0/1 passed, 1 skipped (not measured)" in captured.out
    junit = (out / "junit.xml").read_text()
    assert 'skipped="1"' in junit and '<skipped message="not measured: the run ended at 0.2 s' in junit

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(runner, "run_local", killed)
    earlier = {name: (out / name).read_bytes() for name in ("junit.xml", "report.html")}
    assert main([*argv, "--seed", "2"]) == 130  # a rerun with a new run to do, interrupted
    assert {name: (out / name).read_bytes() for name in earlier} == earlier  # they describe the runs they name
    assert "junit.xml, report.html left as they were" in capsys.readouterr().err


@pytest.mark.slow
def test_closed_loop_run_is_deterministic_and_the_acc_reacts_to_detections():
    from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop

    cfg = ClosedLoopConfig(scenario="lead_brake", seed=4, frames=12)
    trace, summary = run_closed_loop(cfg)
    again, _ = run_closed_loop(cfg)
    assert [r["closed_loop"] for r in trace] == [r["closed_loop"] for r in again]
    assert [r["decision"] for r in trace] == [r["decision"] for r in again]
    estimates = [r["closed_loop"]["estimate"] for r in trace]
    assert estimates[0] is None and any(e is not None for e in estimates)  # the first result is not available at once
    seen = next(e for e in estimates if e is not None)
    assert seen["gap_m"] == pytest.approx(40.0, rel=0.15)  # the lead, ranged from its detected box
    assert not summary["collision"] and len(trace) == 12


def test_a_closed_loop_at_another_frame_rate_keeps_the_trade_off():
    from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop

    trace, summary = run_closed_loop(ClosedLoopConfig(frames=4, fps=30.0))
    assert [round(r["t"], 4) for r in trace] == [round(i / 30.0, 4) for i in range(len(trace))]
    point = summary["operating_point"]
    assert (
        point["fps"] == 30.0
        and point["platform_scale"] == 12.0
        and point["loads"]["odn"] == pytest.approx(0.8963, abs=1e-4)
    )


@pytest.mark.slow
def test_the_threshold_controls_drive_odn_alone_at_their_threshold():
    from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
    from flowdet_plugin.selection.controls import UNIFORM_C_TH

    base = {"scenario": "lead_brake", "seed": 4, "frames": 10, "actions": "paper", "scheduler": "fifo"}
    _, lyapunov = run_closed_loop(ClosedLoopConfig(**base, policy="lyapunov"))
    uniform_trace, uniform = run_closed_loop(ClosedLoopConfig(**base, policy="odn_uniform"))
    same_trace, same = run_closed_loop(ClosedLoopConfig(**base, policy="odn_same_mean"))
    assert UNIFORM_C_TH == pytest.approx(0.5 / 3.71828)
    assert uniform["mean_threshold"] == pytest.approx(UNIFORM_C_TH, abs=1e-6)
    assert lyapunov["action_share"]["hybrid"] > 0 and lyapunov["mean_threshold"] < 0.5  # Hybrid frames lower it
    assert same["mean_threshold"] == pytest.approx(lyapunov["mean_threshold"], abs=1e-6)
    for trace in (uniform_trace, same_trace):
        assert {r["decision"]["action"] for r in trace} == {"odn"}
    # a lower threshold lets more candidates through than ODN at 0.5 on the same frames
    _, odn = run_closed_loop(ClosedLoopConfig(**base, policy="odn"))
    assert odn["mean_threshold"] == 0.5
    candidates = [sum(r["decision"]["candidates"] for r in trace) for trace in (uniform_trace, same_trace)]
    assert candidates[0] > candidates[1]


def test_a_closed_loop_under_latest_skips_frames_and_feeds_only_results():
    from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop

    trace, summary = run_closed_loop(ClosedLoopConfig(scenario="lead_brake", seed=4, frames=12, scheduler="latest"))
    skipped = [r for r in trace if r["decision"]["action"] == "skipped"]
    assert skipped and summary["queue"]["skipped_frames"] == len(skipped) and summary["queue"]["scheduler"] == "latest"
    assert all(r["detections"] == [] and "timely_scores" not in r for r in skipped)
    assert max(r["decision"]["backlog_before"] for r in trace if r not in skipped) < 1.0
