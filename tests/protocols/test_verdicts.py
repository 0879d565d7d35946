"""A suite's verdicts are earned and its run keys are its content: no pass without an outcome, no collision
that passes, options checked before anything starts, every run in every output."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from flowdet_plugin.export.staging import OutputDirError, write_manifest
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.results import case_records, junit_xml
from flowdet_plugin.protocols.run import run_suite, suite_tasks
from flowdet_plugin.protocols.scoring import FUNCTION_ERROR, score, totals
from flowdet_plugin.protocols.suite import SuiteError, is_suite, load_suite, suite_names
from flowdet_plugin.protocols.summary import suite_markdown
from flowdet_plugin.sweep import keys
from flowdet_plugin.sweep.runner import check_backend
from flowdet_plugin.sweep.store import RunStore

BASE = {
    "name": "mine",
    "protocol": "a test",
    "function": {"acc": None, "aeb": {"fcw_ttc_s": 2.6, "brake_deceleration": 3.5}},
    "camera": {"fps": 15, "width": 160, "height": 96},
    "sensor": {},
}


def _write(tmp_path, name="mine.yaml", **over) -> str:
    path = tmp_path / name
    path.write_text(yaml.safe_dump({**BASE, **over}))
    return str(path)


def test_a_case_that_cannot_reach_its_outcome_in_time_is_refused_when_loaded(tmp_path):
    moving = {"name": "M", "kind": "moving", "scoring": "ncap_band", "ego_kmh": [30], "target_kmh": 20}
    braking = {"name": "B", "kind": "braking", "scoring": "ncap_band", "ego_kmh": [50], "headway_m": [12]}
    for family, why in [
        ({**moving, "start_ttc_s": 20}, "case M_30kmh_o100: it lasts 12 s .* first at 20 s"),
        ({**braking, "deceleration": [4], "steady_s": 15}, "case B_50kmh_d4_h12: it lasts 12 s .* first at 17.4 s"),
    ]:
        with pytest.raises(SuiteError, match=why):
            expand(load_suite(_write(tmp_path, max_duration_s=12, families=[family])))
    for name in suite_names():  # the shipped suites reach every outcome
        assert expand(load_suite(name))


@pytest.mark.parametrize("rule", ["ncap_band", "acc", "r152"])
def test_no_rule_passes_a_case_cut_by_its_time_limit(rule):
    verdict = score(rule, 30.0, None, speed_reduction_kmh=29.0, end="time limit")
    assert verdict == {"band": None, "points": 0.0, "passed": False, "outcome": "undecided"}
    assert score(rule, 30.0, None, speed_reduction_kmh=29.0, end="decided")["passed"]


def test_a_collision_passes_under_no_rule_and_no_family():
    assert score("acc", 50, 1.5, speed_reduction_kmh=48.5, end="impact") == {
        "band": "yellow",
        "points": 0.5,
        "passed": False,
        "outcome": "impact",
    }
    assert score("acc", 8, 0.32, speed_reduction_kmh=7.7, end="impact")["passed"] is False  # the crashed cut-in
    kinds = set()
    for name in suite_names():
        for case in expand(load_suite(name)):
            relative = case.params["relative_kmh"]
            for impact in (0.0, 0.3, relative / 2):
                v = score(case.scoring, relative, impact, speed_reduction_kmh=relative - impact, end="impact")
                regulated = case.scoring == "r152" and relative > 40  # R152 accepts an impact under its maximum
                assert v["passed"] is (regulated and impact <= v["limit_kmh"]), (case.name, impact, v)
                assert v["outcome"] == ("mitigated" if v["passed"] else "impact")
            kinds.add((case.kind, case.scoring))
    assert len(kinds) >= 7  # every family kind under each rule the shipped suites use


def test_suite_files_in_any_yaml_style_or_json_are_suites_and_their_errors_name_the_field(tmp_path):
    family = {"name": "S", "kind": "stationary", "scoring": "ncap_band", "ego_kmh": [20]}
    as_json = tmp_path / "mine.json"
    as_json.write_text(json.dumps({**BASE, "families": [family]}))
    flow = tmp_path / "flow.yaml"
    flow.write_text(yaml.safe_dump({**BASE, "families": [family]}, default_flow_style=True))
    assert is_suite(str(as_json)) and is_suite(str(flow))
    assert [c.name for c in expand(load_suite(str(as_json)))] == ["S_20kmh_o100"]
    missing = _write(tmp_path, "missing.yaml")
    assert is_suite(missing)
    with pytest.raises(SuiteError, match="families: Field required"):
        load_suite(missing)
    with pytest.raises(SuiteError, match=r"ego_kmh: expected a number, got \[True\]"):
        load_suite(_write(tmp_path, families=[{**family, "ego_kmh": [True]}]))
    assert not is_suite("scenarios/catalogue/cruise.yaml")


def test_options_are_checked_before_anything_starts(tmp_path):
    for fps in (0, -5, 200):
        with pytest.raises(ValidationError, match="fps"):
            suite_tasks("un_r152", fps=fps)
    with pytest.raises(ValueError, match="--perception reinforce with --actions sizes"):
        suite_tasks("un_r152", perceptions=["reinforce"], actions="sizes")
    with pytest.raises(ValueError, match="a name on both sides"):
        suite_tasks("un_r152", perceptions=["ground_truth_delayed:"])
    with pytest.raises(ValueError, match="runs the same condition as ground_truth_delayed"):
        suite_tasks("un_r152", perceptions=["ground_truth_delayed", "ground_truth_delayed:lyapunov"])
    with pytest.raises(ValueError, match="--address 1.2.3.4:6379: .* only with --backend ray"):
        check_backend("local", 2, "1.2.3.4:6379")
    out = tmp_path / "out"
    with pytest.raises(ValidationError):
        run_suite("un_r152", out, fps=0)
    assert not out.exists()


def test_a_suite_refuses_a_folder_of_scenario_tests(tmp_path):
    out = tmp_path / "tests"
    out.mkdir()
    write_manifest(out, "test-scenarios")
    (out / "report.html").write_text("the scenario tests' page")
    with pytest.raises(OutputDirError, match="written by flowdet test-scenarios, not test-scenarios suite"):
        run_suite("un_r152", out, cases=["Stationary_20kmh_o100"], perceptions=["none"])
    assert (out / "report.html").read_text() == "the scenario tests' page"


def test_run_keys_hold_the_content_never_the_path_nor_the_version(tmp_path, monkeypatch):
    shipped = tmp_path / "un_r152.yaml"
    shutil.copy(next(p for p in _suite_files() if p.name == "un_r152.yaml"), shipped)
    (tmp_path / "sub").mkdir()
    copy = tmp_path / "sub" / "my_copy.yaml"
    shutil.copy(shipped, copy)
    monkeypatch.chdir(tmp_path)

    def keyed(ref):
        return [k for k, _ in keys.keyed_tasks(suite_tasks(ref, perceptions=["none"]))]

    first = keyed("un_r152")
    assert keyed("un_r152.yaml") == keyed("./un_r152.yaml") == keyed(str(shipped)) == keyed("sub/my_copy.yaml") == first
    data = yaml.safe_load(copy.read_text())
    data["families"][0]["start_ttc_s"] = 4.0
    copy.write_text(yaml.safe_dump(data))
    assert keyed(str(copy)) != first
    monkeypatch.setattr(keys, "code_digest", lambda: "other code")
    assert keyed("un_r152") != first
    assert "version" not in json.dumps(suite_tasks("un_r152")[0])


def _suite_files():
    from importlib import resources

    return [p for p in (resources.files("scenarios") / "suites").iterdir() if p.name.endswith(".yaml")]


def test_a_failed_run_shows_in_every_grid_and_the_settings_in_every_output(tmp_path):
    tasks = suite_tasks("un_r152", cases=["Stationary_*"], perceptions=["none"], fps=20.0)
    keyed = keys.keyed_tasks(tasks)
    store = RunStore(tmp_path)
    store.write(keyed[0][0], {"params": keyed[0][1], "status": "error", "error": "RuntimeError: boom"})
    cases = case_records(tmp_path, keyed)
    assert [c["outcome"] for c in cases] == ["error"] and cases[0]["params"]["ego_kmh"] == 20
    header = {
        "name": "un_r152",
        "protocol": "p",
        "options": {"actions": "paper", "scheduler": "fifo", "platform": "measured-here", "fps": 20.0, "compute": None},
        "selection": {"cases": ["Stationary_*"], "perceptions": ["none"], "seeds": None},
        "filtered": True,
        "sha256": "abc",
    }
    text = suite_markdown({"suite": header, "cases": cases, "totals": totals(cases)})
    assert "| 20 | ! |" in text and "suite points (filtered)" in text
    assert "--fps 20.0" in text and "--cases Stationary_*" in text
    junit = junit_xml(header, cases)
    assert '<property name="fps" value="20.0"' in junit and '<property name="filtered" value="true"' in junit
    # one function: the names of before --function (a CI's test ids stay), the function a property
    (testcase,) = ET.fromstring(junit).iter("testcase")
    assert (testcase.get("classname"), testcase.get("name")) == (
        "flowdet.un_r152.Stationary",
        "Stationary_20kmh_o100[none]",
    )
    assert _props(testcase)["function"] == "reference" and cases[0]["function"] == "reference"
    assert "| function |" not in text and "--function the suite's" in text  # no function column for one function


def _props(node) -> dict[str, str]:
    return {p.get("name"): p.get("value") for p in node.iter("property")}


def _ok_record(task: dict, *, impact_kmh: float | None = None, function_error: str | None = None) -> dict:
    """A run record as a worker writes a protocol case's (``protocols/task.run_case``): hit at ``impact_kmh``
    (None: stopped short), or its function failed with ``function_error``."""
    case = task["spec"]["case"]
    end = "impact" if impact_kmh is not None else "decided"
    verdict = score(case["scoring"], case["params"]["relative_kmh"], impact_kmh, speed_reduction_kmh=5.0, end=end)
    if function_error is not None:
        verdict = {"band": None, "points": 0.0, "passed": False, "outcome": FUNCTION_ERROR}
    result = {
        **{k: case[k] for k in ("name", "family", "cell", "params")},
        **{k: task[k] for k in ("function", "perception")},
        "function_error": function_error,
        **{"end": end, "impact": impact_kmh is not None, "impact_speed_kmh": impact_kmh, "min_ttc_s": 0.8},
        **{"first_detection_m": 30.0, "end_s": 4.0, "tolerances": {"ego_kmh": {"held": True}}},
        **verdict,
        "summary": {},
    }
    return {"params": task, "status": "ok", "result": result, "timing": {"task_s": 1.5}}


def test_two_functions_are_told_apart_in_totals_failed_first_suite_md_and_junit(tmp_path):
    """Two functions x two perception conditions: four totals rows, what failed first from the same
    function's ground-truth run only, and a function error an F in suite.md and a failure with its reason."""
    my_aeb = Path(__file__).resolve().parents[2] / "examples" / "my_aeb.py"
    tasks = suite_tasks(
        "un_r152",
        cases=["Stationary_20kmh_o100", "Stationary_40kmh_o100"],
        perceptions=["ground_truth", "lyapunov"],
        functions=["suite", f"{my_aeb}:MyAeb"],
    )
    keyed = keys.keyed_tasks(tasks)
    outcomes = {  # (case, function, perception): impact speed, or a function error
        ("Stationary_20kmh_o100", "reference", "ground_truth"): {},
        ("Stationary_20kmh_o100", "reference", "lyapunov"): {"impact_kmh": 5.0},
        ("Stationary_20kmh_o100", "MyAeb", "ground_truth"): {"impact_kmh": 15.0},
        ("Stationary_20kmh_o100", "MyAeb", "lyapunov"): {"impact_kmh": 18.0},
        ("Stationary_40kmh_o100", "reference", "ground_truth"): {},
        ("Stationary_40kmh_o100", "reference", "lyapunov"): {},
        ("Stationary_40kmh_o100", "MyAeb", "ground_truth"): {},
        ("Stationary_40kmh_o100", "MyAeb", "lyapunov"): {"function_error": "step: acceleration nan is not a number"},
    }
    store = RunStore(tmp_path)
    for key, task in keyed:
        store.write(key, _ok_record(task, **outcomes[task["case"], task["function"], task["perception"]]))
    cases = case_records(tmp_path, keyed)
    at = {(c["name"], c["function"], c["perception"]): c for c in cases}
    assert [c["function"] for c in cases[:4]] == ["reference", "reference", "MyAeb", "MyAeb"]
    # the reference passes with ground truth (its own run, not MyAeb's, which hits): its perception failed
    assert at["Stationary_20kmh_o100", "reference", "lyapunov"]["failed_first"] == "perception"
    assert at["Stationary_20kmh_o100", "MyAeb", "lyapunov"]["failed_first"] == "controller"
    failed = at["Stationary_40kmh_o100", "MyAeb", "lyapunov"]
    assert (failed["outcome"], failed["band"], failed["points"], failed["passed"]) == (
        "function error",
        None,
        0.0,
        False,
    )
    assert failed["failed_first"] is None and failed["error"] is None

    rows = totals(cases)
    assert [(t["function"], t["perception"]) for t in rows] == [
        ("reference", "ground_truth"),
        ("reference", "lyapunov"),
        ("MyAeb", "ground_truth"),
        ("MyAeb", "lyapunov"),
    ]
    assert [t["suite"]["passed"] for t in rows] == [2, 1, 1, 0]
    assert [t["suite"]["function_errors"] for t in rows] == [0, 0, 0, 1] and rows[3]["suite"]["errors"] == 0

    header = {
        "name": "un_r152",
        "protocol": "p",
        "sha256": "abc",
        "selection": {"cases": None, "perceptions": ["ground_truth", "lyapunov"], "functions": ["reference", "MyAeb"]},
    }
    text = suite_markdown({"suite": header, "cases": cases, "totals": rows})
    assert "| function | perception | Stationary | suite points | passed | function errors |" in text
    assert "| MyAeb | lyapunov | 0 / 2 | 0 / 2 (0 %) | 0 | 1 |" in text
    assert (
        "| ego km/h | reference / ground_truth | reference / lyapunov | MyAeb / ground_truth | MyAeb / lyapunov |"
        in text
    )
    assert "| 40 | G | G | G | F |" in text and "F: a function error" in text
    assert "| Stationary_20kmh_o100 | reference | lyapunov | yellow | 5 | 0.8 | 30 | perception |" in text
    assert "| Stationary_40kmh_o100 | MyAeb | lyapunov | function error |" in text
    assert "- Stationary_40kmh_o100 (MyAeb, lyapunov): step: acceleration nan is not a number" in text
    assert "--function reference MyAeb" in text

    root = ET.fromstring(junit_xml(header, cases))
    names = [s.get("name") for s in root.iter("testsuite")]
    assert names == [
        f"un_r152.{f}.Stationary[{p}]" for f in ("reference", "MyAeb") for p in ("ground_truth", "lyapunov")
    ]
    testcases = {(t.get("classname"), t.get("name")): t for t in root.iter("testcase")}
    assert len(testcases) == 8  # each id once: the function in the classname
    error = testcases["flowdet.un_r152.MyAeb.Stationary", "Stationary_40kmh_o100[lyapunov]"]
    (failure,) = error.iter("failure")
    assert failure.get("message") == "step: acceleration nan is not a number" and not list(error.iter("error"))
    assert _props(error)["function"] == "MyAeb" and _props(error)["outcome"] == "function error"
    mine = next(s for s in root.iter("testsuite") if s.get("name") == "un_r152.MyAeb.Stationary[lyapunov]")
    assert (mine.get("failures"), mine.get("errors")) == ("2", "0")


def _trace(ego_speeds: list[float], target_speed: float) -> list[dict]:
    """A protocol case's trace reduced to what ``measure`` reads: the ego's speed and the target ahead."""
    return [
        {
            "t": i / 15,
            "ego_speed": v,
            "closed_loop": {
                "scripted": [{"name": "lead", "speed": target_speed, "lane": 0, "gap_m": 10.0, "crashed": False}],
                "crashed": False,
                "command": None,
                "acting": False,
                "set_speed": v,
                "arrived": [],
            },
        }
        for i, v in enumerate(ego_speeds)
    ]


def test_a_trace_ends_decided_only_once_the_ego_is_no_faster_than_the_target():
    from flowdet_plugin.protocols.measure import measure

    case = next(c for c in expand(load_suite("un_r152")) if c.name == "Moving_30kmh_o100")  # 30 v 20 km/h
    still_closing = measure(case, _trace([30 / 3.6, 30 / 3.6 + 1e-4], 20 / 3.6))
    assert still_closing["end"] == "time limit" and str(still_closing["speed_reduction_kmh"]) == "0.0"  # not -0.0
    slowed = measure(case, _trace([30 / 3.6, 20.5 / 3.6], 20 / 3.6))
    assert slowed["end"] == "decided" and slowed["speed_reduction_kmh"] == 9.5
