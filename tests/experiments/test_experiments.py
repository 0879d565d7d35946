"""The paper's experiments: the shadow run scores exactly what the real Hybrid outputs, the controls
and counts are computed as docs/design.md §4.1 / §4.3 define them, and `flowdet experiment` writes its files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from flowdet_plugin.detectors.dense import Candidates, DenseGrid, decode

CLASSES = ("car", "truck", "bus")


def random_grids(rng: np.random.Generator) -> list[DenseGrid]:
    grids = []
    for rows, cols in ((6, 10), (3, 5)):
        xy = rng.uniform(0, 200, (rows, cols, 2, 2))  # (rows, cols, K=2 anchors, x / y)
        wh = rng.uniform(5, 60, (rows, cols, 2, 2))
        boxes = np.concatenate([xy, xy + wh], axis=-1).astype(np.float32)
        grids.append(
            DenseGrid(rng.uniform(0, 1, (rows, cols, 2)).astype(np.float32), rng.integers(0, 3, (rows, cols, 2)), boxes)
        )
    return grids


def test_gathering_at_a_floor_then_selecting_equals_decoding_at_the_threshold():
    rng = np.random.default_rng(4)
    grids = random_grids(rng)
    pool = Candidates.gather(grids, 0.05)
    maps = [rng.uniform(0.05, 0.9, g.shape).astype(np.float32) for g in grids]
    for thresholds in (0.5, 0.2, maps):
        direct = decode(grids, thresholds, CLASSES)
        via_pool = pool.passing(thresholds).suppress(CLASSES)
        assert via_pool.to_records() == direct.to_records()
        assert len(direct) > 0


def test_table5_counts_and_tpr_follow_the_definitions():
    from flowdet_plugin.scoring.counts import counts_summary

    s = counts_summary(
        {"detections": 10, "correct": 6, "overlapped": 1, "false": 2, "ignored": 1, "objects": 8, "found": 6}, frames=5
    )
    assert s["tpr"] == pytest.approx(6 / (10 - 1 - 1), abs=1e-4)
    assert s["precision"] == pytest.approx(6 / 9, abs=1e-4) and s["recall"] == pytest.approx(6 / 8, abs=1e-4)
    assert s["detections_per_frame"] == 2.0
    empty = counts_summary(
        {"detections": 0, "correct": 0, "overlapped": 0, "false": 0, "ignored": 0, "objects": 0, "found": 0}, frames=1
    )
    assert empty["tpr"] is None and empty["recall"] is None


def test_separation_auc_is_one_when_object_cells_are_lowered_and_half_when_not():
    from flowdet_plugin.experiments.shadow import SeparationStats

    objects = np.zeros((4, 4), bool)
    objects[1, 1] = objects[2, 3] = True
    lowered = np.where(objects, 0.1, 0.5).astype(np.float32)
    flat = np.full((4, 4), 0.3, np.float32)
    sep = SeparationStats(c_th=0.5)
    sep.update([lowered], [objects], "moving")
    sep.update([flat], [objects], "stopped")
    out = sep.compute()
    assert out["moving"]["auc_object_lower"] == pytest.approx(1.0)
    assert out["stopped"]["auc_object_lower"] == pytest.approx(0.5)
    assert out["moving"]["median_threshold_object"] == pytest.approx(0.1, abs=0.002)
    assert out["overall"]["object_cells"] == 4 and out["overall"]["other_cells"] == 28


@pytest.fixture(scope="module")
def shadow_run():
    from flowdet_plugin.experiments.config import HybridExperimentConfig
    from flowdet_plugin.experiments.shadow import collect

    cfg = HybridExperimentConfig(
        clips=[{"scenario": "cruise", "seed": 6}],
        frames=5,
        models=["tiny"],
        estimators=["dis_ultrafast_x0.5", "ground_truth"],
        variants=["paper", "calibrated"],
    )
    return collect(cfg)


@pytest.mark.slow
def test_shadow_run_outputs_are_exactly_what_the_hybrid_detector_and_odn_output(shadow_run):
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.flow.estimators import make_estimator
    from flowdet_plugin.hybrid.detector import HybridDetector
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    odn = load_detector("tiny", "cpu")
    hybrids = {
        (e, v): HybridDetector(odn, make_estimator(e), 0.5, variant=v)
        for e in ("dis_ultrafast_x0.5", "ground_truth")
        for v in ("paper", "calibrated")
    }
    frames = list(SimulatedClip(load_scenario("cruise"), seed=6, frames=5, with_flow=True))
    threshold_sums = {key: [0.0, 0] for key in hybrids}
    for i, frame in enumerate(frames):
        assert shadow_run.outputs["tiny"][i].to_records() == odn.detect(frame.rgb, 0.5).to_records()
        assert (
            shadow_run.outputs["tiny @ c/(1+e)"][i].to_records() == odn.detect(frame.rgb, 0.5 / (1 + np.e)).to_records()
        )
        for (e, v), hybrid in hybrids.items():
            result = hybrid(frame)
            assert shadow_run.outputs[f"tiny+{e}:{v}"][i].to_records() == result.detections.to_records(), (i, e, v)
            if result.used_flow:
                threshold_sums[(e, v)][0] += sum(float(m.sum(dtype=np.float64)) for m in result.thresholds)
                threshold_sums[(e, v)][1] += sum(m.size for m in result.thresholds)
    for (e, v), (total, count) in threshold_sums.items():  # the same threshold maps, not just the same detections
        assert shadow_run.mean_thresholds[f"tiny+{e}:{v}"] == pytest.approx(total / count, rel=1e-9)
    mean = shadow_run.mean_thresholds["tiny+ground_truth:paper"]
    assert 0.5 / (1 + np.e**2) < mean <= 0.5 / (1 + np.e)  # docs/design.md §4.1: every paper threshold is here
    last = frames[-1]
    assert (
        shadow_run.outputs["tiny @ mean of tiny+ground_truth:paper"][-1].to_records()
        == odn.detect(last.rgb, mean).to_records()
    )


def test_oracle_cells_only_add_detections_in_object_cells(shadow_run):
    plain, oracle = shadow_run.outputs["tiny"], shadow_run.outputs["tiny oracle-cells"]
    assert sum(len(d) for d in oracle) >= sum(len(d) for d in plain)
    ground_truth_flow = shadow_run.flow_epe["ground_truth"]["overall"]
    assert ground_truth_flow["epe_px"] == 0.0 and ground_truth_flow["pixels"] > 0


def test_tables_from_a_shadow_run_carry_the_controls_and_the_claims(shadow_run, tmp_path):
    from flowdet_plugin.experiments.hybrid_tables import table3, table5
    from flowdet_plugin.experiments.scores import score_run
    from flowdet_plugin.export.report import write_outputs

    scores = score_run(shadow_run)
    assert {
        "tiny",
        "tiny @ c/(1+e)",
        "tiny oracle-cells",
        "tiny @ 0.01 (ranking)",
        "tiny+ground_truth:calibrated",
        "tiny @ mean of tiny+ground_truth:paper",
    } <= set(scores)
    data, markdown, figures = table3(shadow_run, scores)
    paths = write_outputs(tmp_path, "table3", data, markdown=markdown, figures=figures)
    data, markdown, figures = table5(shadow_run, scores)
    paths += write_outputs(tmp_path, "table5", data, markdown=markdown, figures=figures)
    assert sorted(p.name for p in paths) == [
        "table3.json",
        "table3.md",
        "table3_map50.png",
        "table5.json",
        "table5.md",
        "table5_precision_recall.png",
    ]
    data = json.loads((tmp_path / "table5.json").read_text())
    claim = next(c for c in data["claims"] if c["variant"] == "paper" and c["regime"] == "overall")
    odn, hybrid = data["counts"]["tiny"]["overall"], data["counts"]["tiny+dis_ultrafast_x0.5:paper"]["overall"]
    assert claim["model"] == "tiny" and hybrid["detections"] >= odn["detections"]
    assert "| tiny @ c/(1+e) | odn_uniform |" in (tmp_path / "table3.md").read_text()
    assert (tmp_path / "table3_map50.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_experiment_cli_times_the_three_pipelines_and_rejects_bad_input(tmp_path, capsys):
    from flowdet_plugin.cli import main

    assert main(["experiment", "table4", "fig3", "--out", str(tmp_path), "--timing-frames", "8"]) == 0
    data = json.loads((tmp_path / "table4.json").read_text())
    names = set(data["results"][0]["pipelines"])
    assert names == {"Hybrid dis_ultrafast", "Hybrid dis_ultrafast_x0.5", "ODN (real-time)", "ODN (complex)"}
    assert all(len(v) == 3 for v in data["per_frame"][0]["totals_ms"].values())  # 8 frames - 5 warm-up
    assert (tmp_path / "fig3_cdf_cpu.png").exists()
    assert "wrote" in capsys.readouterr().out
    assert main(["experiment", "table9", "--out", str(tmp_path)]) == 2
    assert "unknown ['table9']" in capsys.readouterr().err
    assert main(["experiment", "table3", "--out", str(tmp_path), "--seed", "10003"]) == 2
    assert "seed: experiments use held-out seeds < 10000" in capsys.readouterr().err
    assert main(["experiment", "table3", "--out", str(tmp_path), "--estimators", "raft"]) == 2
    assert "unknown flow estimator" in capsys.readouterr().err
    assert main(["experiment", "forecast", "--out", str(tmp_path / "fc"), "--fps", "10", "15"]) == 2
    assert "--fps: forecast runs at one frame rate" in capsys.readouterr().err and not (tmp_path / "fc").exists()


def test_vsweep_spans_odn_to_hybrid_and_writes_the_tradeoff_plot(tmp_path):
    from flowdet_plugin.cli import main

    assert main(["experiment", "vsweep", "--frames", "8", "--seed", "4", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "vsweep.json").read_text())
    by_v = {p["V"]: p for p in data["points"]}
    assert by_v[0.0]["hybrid_share"] == 0.0 and data["ends"]["hybrid"]["hybrid_share"] == 1.0
    assert by_v[90.0]["utility"] >= by_v[0.0]["utility"]
    assert (tmp_path / "vsweep_tradeoff.png").exists()


@pytest.mark.slow
def test_streaming_experiment_scores_both_schedulers_against_the_ceiling(tmp_path):
    from flowdet_plugin.experiments.streaming import CONTROL, StreamingConfig, figures_of, streaming

    cfg = StreamingConfig(
        clips=[{"scenario": "stop_and_go", "seed": 4}],
        fps=[15.0],
        frames=12,
        policies=["odn", "lyapunov"],
        V_values=[0.0, 1.0],
        workers=1,
    )
    data, markdown, figures = streaming(cfg)
    (run,) = data["runs"]
    assert set(run["by"]) == {"fifo", "latest"}
    for scheduler, entry in run["by"].items():
        ceiling = entry["ceiling"]
        assert ceiling["achieved"] <= ceiling["upper"]
        for policy in ("odn", "lyapunov"):
            assert entry["policies"][policy]["timely_found"] <= ceiling["upper"], (scheduler, policy)
        assert set(entry["V"]) == {"0.0", "1.0"}
        # V = 0 makes lyapunov plain ODN (the penalty weighs nothing)
        assert entry["V"]["0.0"]["overall"]["sAP50"] == entry["policies"]["odn"]["overall"]["sAP50"]
    assert (
        run["by"]["latest"]["policies"]["odn"]["skipped_frames"]
        > 0
        == run["by"]["fifo"]["policies"]["odn"]["skipped_frames"]
    )
    assert "## Scheduler `fifo`" in markdown and "## Scheduler `latest`" in markdown and f"| {CONTROL} |" in markdown
    assert set(figures) == set(figures_of(json.loads(json.dumps(data)))) == {"regimes", "v"}


@pytest.mark.slow
def test_forecast_experiment_without_a_forecast_scores_what_compare_scores():
    from flowdet_plugin.experiments.forecasting import ForecastConfig, _actions, forecast
    from flowdet_plugin.replays.recording import record_clip
    from flowdet_plugin.replays.scoring import score_policies
    from scenarios.catalogue import load_scenario

    cfg = ForecastConfig(
        clips=[{"scenario": "stop_and_go", "seed": 4}],
        frames=10,
        workers=1,
        schedulers=["latest"],
        gains=[1.0],
        deadbands_px=[0.5, 1.0],
        accels_px_s2=[30.0],
    )
    data, markdown, _ = forecast(cfg)
    assert data["tuning"]["clip"] == {"scenario": "stop_and_go", "seed": 10003}
    assert set(data["tuning"]["sAP50"]) == {"none", "flow@1,0.5", "flow@1,1", "kalman@30"}
    flow = data["tuning"]["chosen"]["flow"]
    scores = data["runs"][0]["by"]["latest"]["odn"]
    assert set(scores) == {"none", flow, "kalman@30"} and "## Scheduler `latest`" in markdown
    single, _, _, profile, _ = _actions(15.0, "measured-here")
    recorded, gt = record_clip(load_scenario("stop_and_go"), 4, 10, selection=single["odn"], c_th=0.5)
    summary, _, _ = score_policies(
        recorded, gt, single["odn"], profile=profile, policies=["odn"], scheduler="latest", capacity=300.0, fps=15.0
    )
    assert scores["none"]["overall"]["sAP50"] == summary["odn"]["streaming"]["overall"]["sAP50"]
    assert scores["none"]["overall"]["timely_recall"] == summary["odn"]["overall"]["timely"]["recall"]
    with pytest.raises(ValueError, match="training seed"):
        ForecastConfig(tune_seed=3)


@pytest.mark.slow
def test_switching_experiment_holds_every_set_rule_and_forecaster_and_bounds_them():
    from flowdet_plugin.experiments.switching import CONTROL, SwitchingConfig, switching

    cfg = SwitchingConfig(
        clips=[{"scenario": "stop_and_go", "seed": 4}],
        frames=10,
        workers=1,
        schedulers=["latest"],
        computes=["steady", "bursty"],
        sets=["paper", "sizes"],
        forecasters=["none", "flow"],
    )
    data, markdown, figures = switching(cfg)
    assert set(data["runs"][0]["by"]) == {"latest, steady", "latest, bursty"}
    entry = data["runs"][0]["by"]["latest, steady"]
    # the recording holds the actions of the chosen sets and the control only (complex is in neither)
    assert set(entry["fixed"]) == {"odn_320", "odn", "odn_640", "odn_800", "hybrid", CONTROL}
    for set_name in ("paper", "sizes"):
        s = entry["sets"][set_name]
        assert set(s["rules"]) == {"lyapunov", "lyapunov_timely", "lyapunov_function"}
        for rule in s["rules"].values():
            assert rule["timely_found"] <= s["ceiling"]["upper"] and set(rule["forecast"]) == {"none", "flow"}
    pooled = data["pooled"]["latest, steady"]["sets"]["sizes"]
    assert pooled["best_fixed"]["none"] in {"odn_320", "odn", "odn_640", "odn_800"}
    assert "## Scheduler `latest`, compute `bursty`" in markdown
    assert "### Against the best fixed action" in markdown and set(figures) == {"shares"}
