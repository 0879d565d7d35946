"""Suite runs end to end: a case cut by its time limit fails as undecided, a suite file edited during a run
is refused without mixing contents, and Ctrl-C stops a suite at once, keeping what finished."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest
import yaml

from flowdet_plugin.protocols import run as suite_run
from flowdet_plugin.protocols.run import run_suite
from flowdet_plugin.protocols.suite import SuiteError

ACC = {
    "acc": {"time_headway_s": 1.0, "comfortable_deceleration": 3.0, "max_deceleration": 8.0},
    "aeb": {"fcw_ttc_s": 2.6, "brake_deceleration": 3.5},
}
SMALL = {"protocol": "a test", "camera": {"fps": 15, "width": 160, "height": 96}, "sensor": {}}


def _suite(tmp_path, name: str, **over) -> str:
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump({"name": name, **SMALL, **over}))
    return str(path)


@pytest.mark.slow
def test_a_case_cut_by_its_time_limit_is_undecided_and_fails(tmp_path):
    family = {"name": "CCRm", "kind": "moving", "scoring": "acc", "ego_kmh": [50], "target_kmh": 20, "start_ttc_s": 4.5}
    path = _suite(tmp_path, "short", function=ACC, max_duration_s=4.6, families=[family])
    data = run_suite(path, tmp_path / "out", perceptions=["ground_truth"])
    (case,) = data["cases"]
    assert case["end"] == "time limit" and not case["impact"]  # braking still, slower than at the start
    assert (case["outcome"], case["band"], case["points"], case["passed"]) == ("undecided", None, 0.0, False)
    assert data["totals"][0]["suite"]["undecided"] == 1
    assert "| 50 | U |" in (tmp_path / "out" / "suite.md").read_text()
    assert "undecided: the time limit came at" in (tmp_path / "out" / "junit.xml").read_text()


@pytest.mark.slow
def test_a_suite_file_edited_during_its_run_is_refused_and_nothing_is_mixed(tmp_path, monkeypatch):
    family = {"name": "Mod", "kind": "moving", "scoring": "ncap_band", "ego_kmh": [30], "target_kmh": 20}
    path = _suite(tmp_path, "edited", function=ACC, families=[{**family, "start_ttc_s": 13.5}])
    real = suite_run.run_tasks

    def edit_then_run(tasks, out, **kwargs):
        data = yaml.safe_load(open(path))
        data["families"][0]["start_ttc_s"] = 3.0
        open(path, "w").write(yaml.safe_dump(data))  # as a user saving the file while the suite runs
        return real(tasks, out, **kwargs)

    monkeypatch.setattr(suite_run, "run_tasks", edit_then_run)
    out = tmp_path / "out"
    with pytest.raises(SuiteError, match="changed during the run"):
        run_suite(path, out, perceptions=["none"])
    (record,) = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    assert record["status"] == "ok" and record["result"]["params"]["start_gap_m"] == 37.5  # the content read at start
    assert not (out / "suite.json").exists()


@pytest.mark.slow
def test_ctrl_c_stops_a_suite_at_once_keeps_finished_runs_and_the_earlier_outputs(tmp_path):
    family = {"name": "S", "kind": "stationary", "scoring": "ncap_band", "ego_kmh": [10, 20, 30, 40, 50, 60]}
    path = _suite(tmp_path, "stop", function=ACC, families=[family])
    out = tmp_path / "out"
    command = [sys.executable, "-m", "flowdet_plugin.cli", "test-scenarios", path, "--perception", "none"]
    first = subprocess.run([*command, "--cases", "S_10kmh_o100", "--out", str(out)], capture_output=True, text=True)
    assert first.returncode == 1, first.stderr  # blind: it hits
    earlier = {name: (out / name).read_bytes() for name in ("suite.json", "junit.xml", "report.html")}
    proc = subprocess.Popen([*command, "--workers", "1", "--out", str(out)], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while len(list((out / "runs").glob("*.json"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and time.monotonic() - sent < 15, err
    records = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    assert 2 <= len(records) < 6 and all(r["status"] == "ok" for r in records)  # finished ones kept, the rest not run
    assert "stopped:" in err and "left as they were" in err and "the same command resumes" in err
    assert {name: (out / name).read_bytes() for name in earlier} == earlier
