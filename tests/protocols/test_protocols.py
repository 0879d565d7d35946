"""Protocol suites: the grids expand as the protocols say, the scoring rules, scripted vehicles (offset,
lane changes), the AEB, and the physics sanity of the suite with perfect and with no perception."""

from __future__ import annotations

import json

import pytest
import yaml

from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.run import run_suite, suite_tasks
from flowdet_plugin.protocols.scoring import band, r152_limit, score
from flowdet_plugin.protocols.suite import SuiteError, load_suite, select, suite_names
from scenarios.simulation import ScenarioSimulation

SMALL_CAMERA = {"width": 160, "height": 96}  # the physics depends on neither the camera's size nor its effects


def test_the_shipped_suites_expand_into_the_protocols_grids():
    assert suite_names() == ["euro_ncap_acc", "euro_ncap_aeb", "un_r152"]
    aeb = expand(load_suite("euro_ncap_aeb"))
    families = [c.family for c in aeb]
    assert len(aeb) == 82 and families.count("CCRs") == 45 and families.count("CCRm") == 33
    assert families.count("CCRb") == 4
    names = {c.name for c in aeb}
    assert {"CCRs_40kmh_o75", "CCRm_80kmh_o50", "CCRb_50kmh_d6_h12"} <= names
    cells = {c.name: c.cell for c in aeb}
    assert cells["CCRs_50kmh_o100"] == "AEB" and cells["CCRs_55kmh_o100"] == "FCW"
    case = next(c for c in aeb if c.name == "CCRs_40kmh_o75")
    assert case.scenario.lead.lateral_offset == pytest.approx(0.5)  # 25 % of a 2 m ego off the centre
    assert case.scenario.lead.gap == pytest.approx(40 / 3.6 * 4.5)  # TTC 4.5 s at t = 0
    acc = {c.family for c in expand(load_suite("euro_ncap_acc"))}
    assert acc == {"CCRs", "CCRm", "CCRb", "CutIn", "CutOut"}
    assert len(expand(load_suite("un_r152"))) == 6
    assert [c.name for c in select(aeb, ["CCRb_*"])] == [c.name for c in aeb if c.family == "CCRb"]
    with pytest.raises(SuiteError, match="matches no case"):
        select(aeb, ["CCRx_*"])


def test_scoring_follows_the_protocols_tables():
    assert [band(v) for v in (None, 0.0, 9.9, 10.0, 19.9, 20.0, 29.9, 30.0, 70.0)] == [
        "green",
        "yellow",
        "yellow",
        "orange",
        "orange",
        "brown",
        "brown",
        "red",
        "red",
    ]  # fmt: skip  (an impact at 0 km/h relative is an impact)
    assert score("ncap_band", 40.0, 12.0, speed_reduction_kmh=28.0, end="impact") == {
        "band": "orange",
        "points": 0.5,
        "passed": False,
        "outcome": "impact",
    }
    assert score("acc", 50.0, None, speed_reduction_kmh=48.5, end="decided")["points"] == 1.0  # reduction > 50 - 2
    assert score("acc", 50.0, None, speed_reduction_kmh=20.0, end="decided")["points"] == 0.5  # > 15 km/h
    assert score("acc", 50.0, 40.0, speed_reduction_kmh=10.0, end="impact")["points"] == 0.0
    assert [r152_limit(v) for v in (20, 40, 42, 45, 50, 55, 60)] == [0, 0, 10, 15, 25, 30, 35]
    assert (
        score("r152", 42.0, 9.5, speed_reduction_kmh=32.5, end="impact")["passed"]
        and not score("r152", 40.0, 1.0, speed_reduction_kmh=39.0, end="impact")["passed"]
    )
    with pytest.raises(ValueError, match="above 60"):
        r152_limit(70.0)


def test_a_suite_yaml_error_names_the_file_and_field(tmp_path):
    data = yaml.safe_load(open(next(p for p in _suite_files() if p.name == "un_r152.yaml")))
    data["families"][0]["overlaps_pct"] = [120]
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SuiteError, match=r"bad.yaml(.|\n)*overlaps_pct must lie in"):
        load_suite(str(path))
    data["families"][0].update(overlaps_pct=[100], start_ttc_s=13.0)  # 60 km/h x 13 s: 217 m, past the 200 m limit
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SuiteError, match=r"family Stationary, case Stationary_60kmh_o100: .*lead.gap"):
        expand(load_suite(str(path)))
    for change, message in [
        ({"kind": "braking", "headway_m": [12], "deceleration": [0]}, "greater than 0"),
        ({"ego_kmh": [20, 40, 80]}, "UN R152 gives limits up to 60 km/h relative, got 80"),
        ({"ego_kmh": [20, 20]}, "ego_kmh lists a speed more than once"),
    ]:
        bad = {**data, "families": [{**data["families"][0], **change}]}
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(SuiteError, match=message):
            load_suite(str(path))
    with pytest.raises(ValueError, match="--perception odn_typo"):
        suite_tasks("un_r152", perceptions=["odn_typo"])


def _suite_files():
    from importlib import resources

    return [p for p in (resources.files("scenarios") / "suites").iterdir() if p.name.endswith(".yaml")]


def test_scripted_vehicles_keep_their_offset_and_change_lane_on_their_trigger():
    acc = {c.name: c for c in expand(load_suite("euro_ncap_acc"))}
    cut_in = acc["CutIn_50v10kmh_ttc2.5"].scenario
    sim = ScenarioSimulation(cut_in)
    states = []
    for _ in range(int(cut_in.duration * cut_in.camera.fps)):
        states.append(sim.scripted_states()[0])
        sim.step()  # the ego follows its profile with its leader guard
        if sim.ego.crashed:
            break
    started = [s for s in states if s["lane_change_s"] is not None]
    assert states[0]["lane"] == 1 and started and states[-1]["lane"] == 0
    first = started[0]
    closing = (50 - 10) / 3.6
    assert first["gap_m"] / closing == pytest.approx(2.5, abs=closing / 15 / closing + 0.1)  # TTC at the trigger
    offset = expand(load_suite("euro_ncap_aeb"))[0].scenario  # CCRs_10kmh_o50: 1 m to the left
    sim = ScenarioSimulation(offset)
    lane = sim.ego.lane
    lateral = [lane.local_coordinates(sim.scripted[0].vehicle.position)[1]]
    for _ in range(10):
        sim.step()
        lateral.append(lane.local_coordinates(sim.scripted[0].vehicle.position)[1])
    assert lateral == pytest.approx([-1.0] * 11, abs=1e-6)  # highway-env's lateral axis points right


@pytest.fixture(scope="module")
def small_aeb_suite(tmp_path_factory):
    folder = tmp_path_factory.mktemp("suite")
    data = yaml.safe_load(open(next(p for p in _suite_files() if p.name == "euro_ncap_aeb.yaml")))
    data["camera"].update(SMALL_CAMERA)
    data["sensor"] = {}
    path = folder / "aeb_small.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.slow
def test_physics_sanity_perfect_perception_avoids_every_aeb_cell_and_none_hits_at_the_test_speed(
    small_aeb_suite, tmp_path
):
    """With ground truth every CCRs / CCRm AEB cell at 10-50 km/h (every 10 km/h, every overlap) is green; with
    no perception every case's impact speed is its relative test speed (within 2 km/h): the suite can fail."""
    aeb_cells = [f"CCRs_{v}kmh_o*" for v in range(10, 55, 10)] + [f"CCRm_{v}kmh_o*" for v in range(30, 55, 10)]
    truth = run_suite(str(small_aeb_suite), tmp_path / "truth", cases=aeb_cells, perceptions=["ground_truth"])
    assert len(truth["cases"]) == 24
    assert [c["name"] for c in truth["cases"] if c["band"] != "green"] == []
    blind = ["CCRs_*0kmh_o100", "CCRm_*0kmh_o100", "CCRb_*"]  # every 10 km/h
    none = run_suite(str(small_aeb_suite), tmp_path / "none", cases=blind, perceptions=["none"])
    assert len(none["cases"]) == 8 + 6 + 4
    for c in none["cases"]:
        if c["family"] == "CCRb":  # the target brakes, the ego holds 50 km/h: it hits
            assert c["impact"] and c["band"] != "green", c["name"]
            continue
        assert c["impact"] and c["impact_speed_kmh"] == pytest.approx(c["params"]["relative_kmh"], abs=2.0), c["name"]
    suite = json.loads((tmp_path / "none" / "suite.json").read_text())
    assert suite["totals"][0]["suite"]["passed"] == 0 and (tmp_path / "none" / "junit.xml").is_file()


@pytest.mark.slow
def test_the_suite_command_writes_its_results_resumes_and_refuses_a_foreign_folder(small_aeb_suite, tmp_path, capsys):
    from flowdet_plugin.cli import main

    out = tmp_path / "out"
    args = ["test-scenarios", str(small_aeb_suite), "--cases", "CCRs_10kmh_o100", "--perception", "none"]
    assert main([*args, "--out", str(out)]) == 1  # blind: it hits, the case fails
    printed = capsys.readouterr().out
    assert "1 runs: 0 already done, 1 ok" in printed and "| none | 0.5 / 1 |" in printed
    junit = (out / "junit.xml").read_text()
    assert 'name="CCRs_10kmh_o100[none]"' in junit and "band orange, impact at 10.0 km/h" in junit
    assert 'name="impact_speed_kmh" value="10.0"' in junit
    (case,) = json.loads((out / "suite.json").read_text())["cases"]
    assert case["band"] == "orange" and case["impact_speed_kmh"] == pytest.approx(10.0, abs=2.0)
    assert (out / "report.html").is_file() and (out / "runs" / case["key"] / "report.html").is_file()
    assert main([*args, "--out", str(out)]) == 1
    assert "1 runs: 1 already done" in capsys.readouterr().out
    assert main([*args, "--policy", "odn", "--out", str(tmp_path / "p")]) == 2
    assert "--perception odn" in capsys.readouterr().err and not (tmp_path / "p").exists()
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main([*args, "--out", str(foreign)]) == 2
    assert (foreign / "notes.txt").read_text() == "mine" and sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]
