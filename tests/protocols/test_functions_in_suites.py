"""A user's driving function in a suite: named on the command line or in the YAML, keyed by its code, failing
only its own case, side by side with the suite's own."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest

from flowdet_plugin.protocols.run import resolve_functions, suite_tasks
from flowdet_plugin.protocols.suite import read_suite
from flowdet_plugin.sweep.keys import keyed_tasks

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my_aeb.py"
CASE = "Stationary_20kmh_o100"  # UN R152: 20 km/h against a standing car, a few seconds

FAILING = """
from flowdet_plugin.closedloop.contract import Command


class Raises:
    def reset(self, spec):
        self.after = spec.params.get("after_s", 0.5)

    def step(self, t, ego, objects):
        if t > self.after:
            raise ZeroDivisionError("division by zero\\nand a second line")
        return None


class Nan:
    level = "detections"

    def reset(self, spec):
        pass

    def step(self, t, ego, objects):
        return Command(float("nan")) if t > 0.3 else None
"""


def _keys(tasks):
    return [key for key, _ in keyed_tasks(tasks)]


def test_a_function_is_keyed_by_its_code_and_params_not_its_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "aeb.py").write_bytes(EXAMPLE.read_bytes())
    source = read_suite("un_r152")
    first = suite_tasks(source, cases=[CASE], perceptions=["ground_truth"], functions=["aeb.py:MyAeb"])
    (tmp_path / "moved").mkdir()
    shutil.move(tmp_path / "aeb.py", tmp_path / "moved" / "aeb.py")
    moved = suite_tasks(source, cases=[CASE], perceptions=["ground_truth"], functions=["moved/aeb.py:MyAeb"])
    assert _keys(first) == _keys(moved)  # the same bytes elsewhere: the same run
    assert first[0]["locations"]["function"] != moved[0]["locations"]["function"]
    (tmp_path / "moved" / "aeb.py").write_text(EXAMPLE.read_text() + "\n# edited\n")
    edited = suite_tasks(source, cases=[CASE], perceptions=["ground_truth"], functions=["moved/aeb.py:MyAeb"])
    assert _keys(edited) != _keys(moved)
    (tmp_path / "p.yaml").write_text('function: {class: "moved/aeb.py:MyAeb", params: {brake_ttc_s: 1.4}}\n')
    with_params = suite_tasks(source, cases=[CASE], perceptions=["ground_truth"], functions=["p.yaml"])
    assert _keys(with_params) != _keys(edited)
    assert with_params[0]["spec"]["function"]["params"] == {"brake_ttc_s": 1.4}


def test_a_bad_function_reference_is_a_one_line_error(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.py").write_text(FAILING)
    (tmp_path / "broken.py").write_text("import nothing_by_this_name\n")
    (tmp_path / "bad.yaml").write_text("function: {class: f.py:Raises, colour: red}\n")
    source = read_suite("un_r152")
    for refs, message in [
        (["nope.py:Aeb"], "no file"),
        (["f.py:Missing"], "no class Missing"),
        (["broken.py:Aeb"], "importing it raised ModuleNotFoundError"),
        (["f.py"], "choose suite \\(its own\\), FILE.py:Class"),
        (["f.py:Raises", "f.py:Raises"], "listed more than once"),
        (["bad.yaml"], "--function bad.yaml: class.colour: Extra inputs are not permitted"),
        (["absent.yaml"], "--function absent.yaml: no such file"),
    ]:
        with pytest.raises(ValueError, match=message) as err:
            resolve_functions(refs, source)
        assert "\n" not in str(err.value)


def test_a_function_file_changed_after_keying_is_refused_where_it_runs(tmp_path, monkeypatch):
    from flowdet_plugin.closedloop.functions import FUNCTION, make_function

    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.py").write_text(FAILING)
    (task,) = suite_tasks(read_suite("un_r152"), cases=[CASE], perceptions=["ground_truth"], functions=["f.py:Nan"])
    config = FUNCTION.validate_python(task["spec"]["function"])
    function, level = make_function(config, task["locations"]["function"])
    assert level == "detections" and type(function).__name__ == "Nan"
    (tmp_path / "f.py").write_text(FAILING + "\n# edited\n")
    with pytest.raises(ValueError, match="changed since the run began"):
        make_function(config, task["locations"]["function"])


@pytest.mark.slow
def test_a_failing_function_fails_its_own_cases_beside_the_suites_and_a_users(tmp_path, monkeypatch):
    from flowdet_plugin.protocols.run import run_suite

    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.py").write_text(FAILING)
    data = run_suite(
        "un_r152",
        tmp_path / "out",
        workers=2,
        cases=[CASE],
        perceptions=["ground_truth"],
        functions=["suite", str(EXAMPLE) + ":MyAeb", "f.py:Raises", "f.py:Nan"],
    )
    by = {c["function"]: c for c in data["cases"]}
    assert set(by) == {"reference", "MyAeb", "Raises", "Nan"}
    assert by["reference"]["passed"] and by["MyAeb"]["passed"]  # 20 km/h: a TTC-only AEB stops in time too
    raised, nan = by["Raises"], by["Nan"]
    assert raised["outcome"] == "function error" and not raised["passed"] and raised["points"] == 0.0
    assert raised["function_error"] == "step at t=0.533 s raised ZeroDivisionError: division by zero"
    assert nan["function_error"] == "step at t=0.333 s: acceleration request nan is not a finite number"
    runs = {json.loads(p.read_text())["function"]: p.parent for p in (tmp_path / "out" / "runs").glob("*/summary.json")}
    trace = [json.loads(line) for line in (runs["Raises"] / "trace.jsonl").read_text().splitlines()]
    assert trace[-1]["t"] == pytest.approx(0.533, abs=1e-3)  # the run ended where the function failed
    record = json.loads((runs["MyAeb"].parent / f"{runs['MyAeb'].name}.json").read_text())
    step_ms = record["timing"]["function_step_ms"]
    assert 0.0 < step_ms["median"] <= step_ms["max"] and math.isfinite(step_ms["max"])  # measured, not scored
    trace = [json.loads(line) for line in (runs["MyAeb"] / "trace.jsonl").read_text().splitlines()]
    applied = [r["closed_loop"]["applied"] for r in trace]
    steps = [b - a for a, b in zip(applied, applied[1:])]
    assert min(applied) >= -9.5 and min(steps) >= -9.5 / 0.4 / 15 - 2e-4  # the actuator's limit and rate (4 decimals)
