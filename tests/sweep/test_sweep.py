"""Sweeps: spec validation, resume, failure isolation, Ray == local, aggregates with confidence intervals."""

from __future__ import annotations

import json
import socket
import subprocess
import sys

import pytest
import yaml

from flowdet_plugin.sweep.aggregate import mean_ci
from flowdet_plugin.sweep.keys import keyed_tasks
from flowdet_plugin.sweep.runner import run_sweep
from flowdet_plugin.sweep.spec import SweepSpec, SweepSpecError, load_sweep_spec

TINY = {
    "name": "tiny",
    "scenarios": ["stop_and_go"],
    "seeds": [3, 4],
    "policies": ["odn", "lyapunov"],
    "frames": 3,
    "size": "160x96",
    "schedulers": ["fifo"],
    "actions": "paper",
}


def _results(out):
    return {p.name: json.loads(p.read_text()) for p in (out / "runs").glob("*.json")}


@pytest.mark.slow
def test_sweep_runs_every_combination_and_resume_skips_what_is_done(tmp_path):
    spec = SweepSpec.model_validate(TINY)
    data = run_sweep(spec, tmp_path, "local", workers=2)
    assert data["counts"] == {**data["counts"], "runs": 4, "skipped": 0, "ok": 4, "error": 0}
    first = _results(tmp_path)
    assert {r["params"]["policy"] for r in first.values()} == {"odn", "lyapunov"} and all(
        r["status"] == "ok" for r in first.values()
    )
    assert {f"{key}.json" for key in data["keys"]} == set(first)
    mtimes = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    again = run_sweep(spec, tmp_path, "local", workers=2)
    assert again["counts"]["skipped"] == 4 and again["counts"]["ok"] == 0
    assert {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")} == mtimes  # nothing rerun
    odn = next(r for r in again["rows"] if r["policy"] == "odn")
    assert (
        odn["seeds"] == [3, 4]
        and odn["metrics"]["queue_mean"]["mean"] == 0.0
        and odn["metrics"]["hybrid_share"]["mean"] == 0.0
    )
    assert "sAP50[overall]" in odn["metrics"]  # streaming AP is averaged like every score (3-frame runs may miss all)
    assert (tmp_path / "aggregate.md").exists() and (tmp_path / "aggregate_timely_recall.png").exists()


@pytest.mark.slow
def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    scenario = tmp_path / "mine.yaml"
    from scenarios.catalogue import load_scenario

    scenario.write_text(json.dumps(load_scenario("stop_and_go").model_dump(mode="json")))
    spec = SweepSpec.model_validate(
        {**TINY, "scenarios": ["stop_and_go", str(scenario)], "seeds": [3], "policies": ["odn"]}
    )
    scenario.write_text("camera: {fps: -1")  # broken after the spec was checked
    data = run_sweep(spec, tmp_path / "out", "local", workers=2)
    assert data["counts"]["ok"] == 1 and data["counts"]["error"] == 1
    failed = [r for r in _results(tmp_path / "out").values() if r["status"] == "error"]
    assert len(failed) == 1 and failed[0]["params"]["scenario"] == str(scenario) and "mine.yaml" in failed[0]["error"]
    assert "mine.yaml" in (tmp_path / "out" / "aggregate.md").read_text()


@pytest.mark.slow
def test_ray_backend_matches_local_run_for_run(tmp_path):
    pytest.importorskip("ray")
    spec = SweepSpec.model_validate({**TINY, "seeds": [3]})
    run_sweep(spec, tmp_path / "local", "local", workers=2)
    run_sweep(spec, tmp_path / "ray", "ray", workers=2)
    local, ray = _results(tmp_path / "local"), _results(tmp_path / "ray")
    assert set(local) == set(ray) and len(local) == 2
    assert all(local[k]["result"] == ray[k]["result"] for k in local)


@pytest.mark.slow
def test_a_ray_address_where_nothing_answers_fails_naming_it(tmp_path):
    pytest.importorskip("ray")
    with socket.socket() as probe:  # a port nothing listens on: bound, then closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    spec = tmp_path / "tiny.yaml"
    spec.write_text(yaml.safe_dump({**TINY, "seeds": [3]}))
    launch = "import sys; from flowdet_console import main; sys.exit(main())"
    argv = ["sweep", str(spec), "--backend", "ray", "--address", f"127.0.0.1:{port}", "--out", str(tmp_path / "out")]
    done = subprocess.run([sys.executable, "-c", launch, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert f"flowdet: error: --address 127.0.0.1:{port}: no Ray cluster answers there" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.yaml"]  # refused before anything was created


def _assert_spec_errors(folder, cases: dict[str, str]) -> None:
    """Each ``line`` ("key: value") set in a one-scenario, one-seed spec file is refused by an error naming
    the file and holding its ``message``."""
    base = "name: t\nscenarios: [stop_and_go]\nseeds: [1]\n"
    for i, (line, message) in enumerate(cases.items()):
        path, key = folder / f"spec{i}.yaml", line.split(":")[0]
        path.write_text("\n".join(x for x in base.splitlines() if not x.startswith(key + ":")) + "\n" + line + "\n")
        with pytest.raises(SweepSpecError, match=path.name) as err:
            load_sweep_spec(path)
        assert message in str(err.value), (line, str(err.value))


def test_bad_sweep_specs_get_clear_errors(tmp_path):
    cases = {
        "seeds: [12000]": "held-out seeds",
        "policies: [greedy]": "unknown ['greedy']",
        "scenarios: [no_such_scenario]": "no_such_scenario",
        "kind: closed_loop": "has no criteria",
        "seeds: 'a:b'": "START:STOP",
        "V: [-1]": "V must be >= 0",
        "colour: red": "colour",
        "schedulers: [newest]": "schedulers.0",
        "platform: paper-tpu": "platform",
        "policies: [odn_uniform]": "closed-loop sweeps (kind closed_loop) only",
    }
    _assert_spec_errors(tmp_path, cases)
    (tmp_path / "broken.yaml").write_text("name: [unclosed")
    with pytest.raises(SweepSpecError, match="invalid YAML in sweep spec"):
        load_sweep_spec(tmp_path / "broken.yaml")
    with pytest.raises(SweepSpecError, match="no such file"):
        load_sweep_spec(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="backend"):
        run_sweep(SweepSpec.model_validate(TINY), tmp_path / "x", "slurm")


def test_schedulers_are_a_grid_axis_and_the_platform_reaches_every_run():
    spec = SweepSpec.model_validate(
        {**TINY, "schedulers": ["fifo", "latest"], "platform": "paper-cpu", "policies": ["odn", "lyapunov"]}
    )
    tasks = spec.tasks()
    assert len(tasks) == 2 * 2 * len(spec.seeds) * len(spec.V) * len(spec.platform_scale)
    assert {(t["policy"], t["scheduler"]) for t in tasks} == {
        (p, s) for p in ("odn", "lyapunov") for s in ("fifo", "latest")
    }
    assert {t["platform"] for t in tasks} == {"paper-cpu"}
    keys = keyed_tasks(tasks)
    assert len({k for k, _ in keys}) == len(tasks)  # the scheduler and the platform are part of each run's key


def test_mean_and_student_t_interval():
    m = mean_ci([1.0, 2.0, 3.0])
    half = 4.303 * 1.0 / 3**0.5
    assert m["mean"] == 2.0 and m["n"] == 3
    assert m["low"] == pytest.approx(2.0 - half, abs=1e-3) and m["high"] == pytest.approx(2.0 + half, abs=1e-3)
    assert mean_ci([5.0])["low"] is None and mean_ci([None])["n"] == 0


def test_intervals_of_bounded_metrics_stay_in_their_range():
    from flowdet_plugin.sweep.aggregate import format_interval, metric_ci

    recall = metric_ci("timely_recall[overall]", [0.0, 1.0])  # two seeds: t's interval is 0.5 +- 6.4
    assert (recall["mean"], recall["low"], recall["high"]) == (0.5, 0.0, 1.0)
    for name in ("capture_precision[moving]", "sAP50[overall]", "hybrid_share", "queue_mean"):
        m = metric_ci(name, [0.05, 0.9])
        assert m["low"] == 0.0 and (m["high"] <= 1.0 or name == "queue_mean"), name
    assert metric_ci("min_ttc_s", [0.5, 3.0])["low"] < 0.0  # unbounded: t's interval as it is
    passed = metric_ci("passed", [1.0] * 10)  # every seed passed: Wilson's interval, not a zero-width one
    assert passed["mean"] == 1.0 and passed["low"] == pytest.approx(0.7225, abs=1e-4) and passed["high"] == 1.0
    assert format_interval(recall) == "0.500 [0.000, 1.000]" and format_interval(metric_ci("x", [0.2])) == "0.200"


def test_a_repeated_grid_entry_is_an_error_naming_the_field_and_the_entry(tmp_path):
    repeats = {
        "seeds: [1, 1]": "seeds: Value error, 1 is listed more than once",
        "scenarios: [stop_and_go, stop_and_go]": "scenarios: Value error, 'stop_and_go' is listed more than once",
        "policies: [odn, lyapunov, odn]": "policies: Value error, 'odn' is listed more than once",
        "V: [0.1, 0.1]": "V: Value error, 0.1 is listed more than once",
    }
    _assert_spec_errors(tmp_path, repeats)


def test_without_seeds_each_scenario_runs_its_own_seed(tmp_path):
    from helpers import small_scenario

    spec = SweepSpec.model_validate(
        {**TINY, "scenarios": ["stop_and_go", "cruise"], "seeds": None, "policies": ["odn"]}
    )
    assert [(t["scenario"], t["seed"]) for t in spec.tasks()] == [("stop_and_go", 1), ("cruise", 2)]
    with pytest.raises(ValueError, match=r"held-out seeds 0\.\.9999.*\[12000\]"):
        SweepSpec.model_validate({**TINY, "scenarios": [str(small_scenario(tmp_path, seed=12000))], "seeds": None})


class _Planned(Exception):
    """Raised by a stand-in for run_sweep: the spec that test-scenarios planned, without running it."""


def test_test_scenarios_gives_each_scenario_its_own_seed_and_refuses_a_repeated_seed(tmp_path, monkeypatch, capsys):
    from helpers import small_scenario

    from flowdet_plugin.cli import main
    from flowdet_plugin.sweep import runner

    def planned(spec, *args, **kwargs):
        raise _Planned([(t["scenario"], t["seed"]) for t in spec.tasks()])

    monkeypatch.setattr(runner, "run_sweep", planned)
    a = small_scenario(tmp_path, "lead_brake", file_name="a.yaml", seed=5)
    b = small_scenario(tmp_path, "lead_brake", file_name="b.yaml", seed=7)
    with pytest.raises(_Planned) as seen:
        main(["test-scenarios", str(a), str(b), "--out", str(tmp_path / "out")])
    assert seen.value.args[0] == [(str(a), 5), (str(b), 7)]
    assert main(["test-scenarios", str(a), "--seed", "3", "--seed", "3", "--out", str(tmp_path / "out")]) == 2
    assert "seeds: 3 is listed more than once" in capsys.readouterr().err


def die_on_first_attempt(params: dict, out: str, threads: int) -> dict:
    """A worker task that kills its process the first time it runs (a marker file remembers)."""
    import os
    from pathlib import Path

    marker = Path(out) / "attempted"
    if not marker.exists():
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.write_text("1")
        os._exit(1)  # the worker dies, as on an OOM kill
    return {"params": params, "status": "ok", "result": {"seed": params["seed"]}}


@pytest.mark.slow
def test_runs_lost_with_a_dead_worker_are_retried(tmp_path):
    from flowdet_plugin.sweep.backends import run_local

    records = {}
    tasks = [(f"k{i}", {"seed": i}, str(tmp_path / f"k{i}")) for i in range(2)]
    run_local(tasks, 1, lambda key, rec: records.__setitem__(key, rec), attempts=3, execute=die_on_first_attempt)
    assert {k: r["status"] for k, r in records.items()} == {"k0": "ok", "k1": "ok"}
    assert records["k0"]["attempts"] >= 2 and records["k0"]["result"] == {"seed": 0}
    never = {}
    run_local(
        [("k9", {"seed": 9}, str(tmp_path / "k9"))],
        1,
        lambda key, rec: never.__setitem__(key, rec),
        attempts=1,
        execute=die_on_first_attempt,
    )
    assert never["k9"]["status"] == "error" and "worker died" in never["k9"]["error"]


def test_a_case_that_was_not_measured_is_left_out_of_the_pass_rate():
    from flowdet_plugin.sweep.aggregate import aggregate

    def record(seed: int, criteria: list[dict]) -> dict:
        result = {
            "queue": {"time_average": 0.1, "max": 0.2},
            "switches": 0,
            "action_share": {},
            "overall": {w: {"recall": 0.5, "precision": 0.5} for w in ("capture", "timely")},
            "per_regime": {},
            "measured": {"collision": False, "min_ttc_s": None, "min_gap_m": 3.0},
            "criteria": criteria,
            "passed": all(c["passed"] for c in criteria),
        }
        return {"status": "ok", "params": {"scenario": "s", "policy": "odn", "seed": seed}, "result": result}

    passed = [{"name": "min_gap_m", "passed": True, "skipped": None}]
    failed = [{"name": "min_gap_m", "passed": False, "skipped": None}]
    skipped = [{"name": "min_ttc_s", "passed": False, "skipped": "no leader closed in"}]
    (row,) = aggregate([record(1, passed), record(2, failed), record(3, skipped)])
    assert row["metrics"]["passed"]["mean"] == 0.5 and row["metrics"]["passed"]["n"] == 2  # 1 of the 2 measured


def test_a_policy_that_v_does_not_change_runs_once_however_many_v_are_listed():
    from flowdet_plugin.selection.registry import reads_V

    spec = SweepSpec.model_validate({**TINY, "policies": ["odn", "lyapunov", "hybrid"], "V": [0.1, 1.0, 3.0]})
    runs = [(t["policy"], t["V"]) for t in spec.tasks() if t["seed"] == spec.tasks()[0]["seed"]]
    assert runs == [("odn", None), ("lyapunov", 0.1), ("lyapunov", 1.0), ("lyapunov", 3.0), ("hybrid", None)]
    assert len(spec.tasks()) == 5 * len(spec._seeds["stop_and_go"])
    assert [reads_V(p) for p in ("lyapunov_timely", "literal", "reinforce", "odn_same_mean")] == [True] * 4
    assert [reads_V(p) for p in ("odn", "hybrid", "odn_800", "odn_uniform")] == [False] * 4


def test_the_tables_show_v_as_given_as_the_default_or_not_at_all():
    from flowdet_plugin.sweep.aggregate import V_shown

    assert V_shown("lyapunov", 0.5) == "0.5" and V_shown("odn", 0.1) == "0.1"  # a stored run that recorded one
    assert V_shown("lyapunov", None) == "0.1 (default)" and V_shown("lyapunov_timely", None) == "3 (default)"
    assert V_shown("odn", None) == "–" and V_shown("odn_uniform", None) == "–"
