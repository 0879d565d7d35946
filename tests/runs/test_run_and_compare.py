"""`flowdet run` and `flowdet compare`: every promised file, bad input refused."""

from __future__ import annotations

import json

import pytest


def test_flowdet_run_writes_every_promised_file_and_rejects_bad_input(tmp_path, capsys):
    from flowdet_plugin.cli import main

    out = tmp_path / "run"
    assert main(["run", "stop_and_go", "--frames", "8", "--seed", "4", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [
        "annotated.mp4",
        "flowdet-manifest.json",
        "frames.jsonl",
        "ground_truth.coco.json",
        "latency_cdf.png",
        "queue.png",
        "report.html",
        "results.stream.json",
        "summary.json",
    ]
    from flowdet_plugin.scoring.streaming import streaming_ap_of_folder

    written = json.loads((out / "summary.json").read_text())
    # the stream file holds each result as delivered: it rescores to the sAP without the consumer's forecast
    assert written["config"]["forecast"] == "flow"
    assert streaming_ap_of_folder(out, written["scenario_fps"]) == written["streaming_as_delivered"]
    assert {"sAP50", "miss", "in_time", "mean_lag_frames"} <= set(written["streaming"]["overall"])
    gt = json.loads((out / "ground_truth.coco.json").read_text())
    assert len(gt["images"]) == 8 and all("t" in im for im in gt["images"])
    records = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert len(records) == 8 and {"decision", "detections", "scores", "timely_scores", "regime", "available_t"} <= set(
        records[0]
    )
    summary = json.loads((out / "summary.json").read_text())
    assert (
        summary["frames"] == 8
        and summary["decision_flops"] == 12  # lyapunov over the paper's pair
        and {"capture", "timely"} <= set(summary["overall"])
    )
    world = {"setup", "simulation", "render", "ground_truth"}  # timed in the render process
    camera = {"ground_truth_flow", "sensor_effects", "perception", "consumer_motion", "scoring_and_writing", "video"}
    assert set(summary["wall_ms_per_frame"]) == world | camera | {"streaming_scores"}
    assert summary["config"]["render_process"] is True and summary["frames_per_second"] > 0
    assert "frames/s" in capsys.readouterr().out
    assert main(["run", "stop_and_go", "--policy", "greedy", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "unknown 'greedy'" in capsys.readouterr().err
    assert main(["run", "stop_and_go", "--V", "-1", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "V: Input should be greater than or equal to 0" in capsys.readouterr().err
    assert main(["run", "stop_and_go", "--size", "320by192", "--frames", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "size: expected WIDTHxHEIGHT in pixels" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()  # nothing half-written


def test_flowdet_run_under_latest_skips_frames_and_streams_only_results(tmp_path, capsys):
    from flowdet_plugin.cli import main
    from flowdet_plugin.scoring.streaming import streaming_ap_of_folder

    out = tmp_path / "latest"
    argv = ["run", "stop_and_go", "--frames", "10", "--seed", "4", "--no-video", "--scheduler", "latest"]
    assert main([*argv, "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    records = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    skipped = [r for r in records if r["decision"]["action"] == "skipped"]
    stream = json.loads((out / "results.stream.json").read_text())
    assert summary["config"]["scheduler"] == "latest" and summary["queue"]["skipped_frames"] == len(skipped) > 0
    assert len(stream) == len(records) - len(skipped)  # one output per processed frame
    assert summary["overall"]["capture"]["frames"] == len(records) - len(skipped)  # scores count the processed
    assert streaming_ap_of_folder(out, 15.0) == summary["streaming_as_delivered"]
    assert "skipped" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stopped:
        main([*argv[:-1], "newest", "--out", str(tmp_path / "bad")])
    assert stopped.value.code == 2 and "invalid choice: 'newest'" in capsys.readouterr().err


@pytest.mark.slow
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
                "--actions",
                "paper",
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "compare.json").read_text())
    assert list(data["policies"]) == ["odn", "hybrid", "lyapunov"]
    assert data["policies"]["odn"]["action_share"] == {"odn": 1.0, "hybrid": 0.0}
    printed = capsys.readouterr().out
    assert (tmp_path / "compare_fig4.png").exists() and "| lyapunov |" in printed and "| sAP50 | miss |" in printed
    assert all("sAP50" in p["streaming"]["overall"] for p in data["policies"].values())
    ceiling = data["timely_ceiling"]
    assert ceiling["achieved"] <= ceiling["upper"] and "timely found / ceiling" in printed
    for p in data["policies"].values():  # no policy finds more timely than the bound
        assert p["timely_ceiling"]["found"] <= ceiling["upper"]
    assert main(["compare", "--frames", "6", "--out", str(tmp_path / "bad"), "--policies", "greedy"]) == 2


def test_results_that_arrive_after_the_clip_are_missed_and_dropped_frames_count_frames(tmp_path):
    """At 2000x the calibrated cost every result comes seconds after the 0.6 s clip has ended."""
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.runs.run import run_scenario

    cfg = RunConfig(scenario="stop_and_go", frames=10, size="160x96", platform_scale=2000.0, video=False)
    summary = run_scenario(cfg, tmp_path / "late")
    records = [json.loads(line) for line in (tmp_path / "late" / "frames.jsonl").read_text().splitlines()]
    end = records[-1]["t"]
    assert all(r["available_t"] > end and r["scored_against_frame"] is None for r in records)
    timely, capture = summary["overall"]["timely"], summary["overall"]["capture"]
    assert capture["recall"] > 0.5 and timely["found"] == 0 and timely["recall"] == 0.0
    assert summary["streaming"]["overall"]["miss"] == 10  # no frame of the clip met a result
    queue = summary["queue"]
    assert 0 < queue["dropped_frames"] <= 10 and isinstance(queue["dropped_frames"], int)
    assert queue["dropped_work"] > 10  # the backlog it discarded, in Q's unit, can exceed the clip


@pytest.mark.slow
def test_the_ceiling_bounds_the_results_as_computed_when_a_forecast_rescores_them(tmp_path, capsys):
    from flowdet_plugin.cli import main

    argv = ["compare", "roundabout", "--frames", "30", "--size", "160x96", "--forecast", "kalman"]
    assert main([*argv, "--policies", "odn", "hybrid", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "compare.json").read_text())
    upper = data["timely_ceiling"]["upper"]
    for policy in data["policies"].values():
        assert policy["timely_ceiling"]["found"] <= upper and policy["timely_ceiling"]["fraction"] <= 1.0
    # the tracker's forecast finds more than any schedule of the results as computed: not compared with the ceiling
    assert data["policies"]["odn"]["overall"]["timely"]["found"] > upper
    assert "not forecast" in (tmp_path / "compare.md").read_text()


@pytest.mark.slow
def test_a_scenarios_compute_profile_slows_the_cycles_that_start_in_a_burst_and_the_cli_overrides_it(tmp_path, capsys):
    import yaml

    from flowdet_plugin.cli import main
    from scenarios.catalogue import load_scenario

    spec = load_scenario("stop_and_go").model_dump(mode="json")
    spec["compute"] = {"profile": "bursty", "period_s": 0.4, "burst_s": 0.2}  # 0.2-0.4 s, 0.6-0.8 s, ... slower
    path = tmp_path / "bursty_road.yaml"
    path.write_text(yaml.safe_dump(spec))
    base = ["run", str(path), "--frames", "12", "--size", "160x96", "--policy", "odn", "--no-video"]
    assert main([*base, "--out", str(tmp_path / "bursty")]) == 0
    assert "compute bursty: every 0.4 s, 0.2 s at 1.8x slower" in capsys.readouterr().err
    summary = json.loads((tmp_path / "bursty" / "summary.json").read_text())
    assert summary["compute"]["profile"] == "bursty"
    records = [json.loads(line) for line in (tmp_path / "bursty" / "frames.jsonl").read_text().splitlines()]
    for r in records:  # a cycle is slowed where the processor starts it: at its result's time less its cycle
        d = r["decision"]
        start = d["available_t"] - d["latency_ms"] / 1e3
        in_burst = start % 0.4 >= 0.2 - 1e-9
        profile = summary["profile"]  # odn's modelled cost at the camera's platform scale
        base_ms = profile["platform_scale"] * (
            profile["base_ms"]["odn"] + profile["per_candidate_ms"]["odn"] * d["candidates"]
        )
        assert d["latency_ms"] == pytest.approx(base_ms * (1.8 if in_burst else 1.0), rel=1e-6)
    assert sum(r["decision"]["latency_ms"] > 200 for r in records) >= 3  # bursts were met
    assert main([*base, "--compute", "steady", "--out", str(tmp_path / "steady")]) == 0
    steady = [json.loads(line) for line in (tmp_path / "steady" / "frames.jsonl").read_text().splitlines()]
    assert max(r["decision"]["latency_ms"] for r in steady) < 150.0  # --compute steady overrides the scenario
