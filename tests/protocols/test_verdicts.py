"""A suite's verdicts are earned and its run keys are its content: no pass without an outcome, no collision
that passes, options checked before anything starts, every run in every output."""

from __future__ import annotations

import json
import shutil

import pytest
import yaml
from pydantic import ValidationError

from flowdet_plugin.export.staging import OutputDirError, write_manifest
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.results import case_records, junit_xml
from flowdet_plugin.protocols.run import run_suite, suite_tasks
from flowdet_plugin.protocols.scoring import score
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
    from flowdet_plugin.protocols.scoring import totals

    text = suite_markdown({"suite": header, "cases": cases, "totals": totals(cases)})
    assert "| 20 | ! |" in text and "suite points (filtered)" in text
    assert "--fps 20.0" in text and "--cases Stationary_*" in text
    junit = junit_xml(header, cases)
    assert '<property name="fps" value="20.0"' in junit and '<property name="filtered" value="true"' in junit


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
