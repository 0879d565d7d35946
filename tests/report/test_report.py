"""report.html: every result folder gets a page built from its files, escaped, and right in a real browser.

The browser half loads pages made by short real runs in headless Chromium (Debian's ``chromium``;
``.ci/run`` installs it and sets FLOWDET_REQUIRE_BROWSER=1, so there a missing browser fails rather
than skips) and reads the rendered DOM: the tables hold the files' numbers, every image has loaded,
the video has a duration and steps by frames, and a failing scenario case is marked failed.
"""

from __future__ import annotations

import json
import os
from html.parser import HTMLParser
from pathlib import Path

import pytest
import yaml
from helpers import copy_tree, small_scenario

from flowdet_plugin.cli import main
from flowdet_plugin.export.staging import write_manifest
from flowdet_plugin.report import REPORT, ReportError, rebuild_reports, write_report
from flowdet_plugin.report.browser import chromium_path
from flowdet_plugin.report.grids import BAND_COLOURS, family_grids
from flowdet_plugin.report.timeline import TIMELINE_PNG, frames_of, target_of

HOSTILE_NAME = '<script>window.__owned = 1</script> & "quoted" <b>bold</b>'


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """One short real run of each command that writes a report (about 40 s on 2 cores)."""
    root = tmp_path_factory.mktemp("reports")
    hostile = small_scenario(root, "stop_and_go", file_name="hostile.yaml", name=HOSTILE_NAME)
    assert main(["run", str(hostile), "--frames", "12", "--out", str(root / "run")]) == 0
    # 1.4 s: 20 frames see all of it; the lead does not close in (no TTC: skipped in the failing case)
    passing = small_scenario(
        root, "lead_brake", file_name="lead_brake_pass.yaml", duration=1.4, criteria={"min_ttc_s": None}
    )
    failing = small_scenario(
        root, "lead_brake", file_name="lead_brake_fail.yaml", duration=1.4, criteria={"min_gap_m": 1000.0}
    )
    argv = ["test-scenarios", str(passing), str(failing), "--frames", "20", "--out", str(root / "tests")]
    assert main(argv) == 1  # the impossible gap fails its case
    sweep = root / "sweep.yaml"
    sweep.write_text(
        yaml.safe_dump(
            {
                "name": "tiny",
                "kind": "run",
                "scenarios": [str(small_scenario(root, "stop_and_go"))],
                "seeds": [3, 4],
                "policies": ["lyapunov"],
                "frames": 20,
            }
        )
    )
    assert main(["sweep", str(sweep), "--workers", "1", "--out", str(root / "sweep")]) == 0
    argv = ["compare", str(small_scenario(root)), "--frames", "10", "--policies", "odn", "lyapunov"]
    assert main([*argv, "--out", str(root / "compare")]) == 0
    assert main(["experiment", "vsweep", "--frames", "6", "--seed", "4", "--out", str(root / "experiment")]) == 0
    return {name: root / name for name in ("run", "tests", "sweep", "compare", "experiment")}


@pytest.mark.slow  # real runs of every command, shared by the module
def test_every_command_leaves_a_report_and_report_rebuilds_it_from_the_files_alone(folders, capsys):
    pages = {name: folder / REPORT for name, folder in folders.items()}
    assert all(p.is_file() for p in pages.values())
    cases = sorted((folders["tests"] / "runs").glob(f"*/{REPORT}"))
    runs = sorted((folders["sweep"] / "runs").glob(f"*/{REPORT}"))
    assert len(cases) == 2 and len(runs) == 2  # each case and each sweep run has its own page
    before = {p: p.read_text() for p in [*pages.values(), *cases, *runs]}
    for p in before:
        p.unlink()
    for name in folders:
        assert main(["report", str(folders[name])]) == 0
    assert "wrote" in capsys.readouterr().out
    assert {p: p.read_text() for p in before} == before  # the same page, from the files alone


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_hostile_scenario_name_is_text_in_the_page(folders):
    html = (folders["run"] / REPORT).read_text()
    assert HOSTILE_NAME not in html and "<script>window.__owned" not in html
    assert "&lt;script&gt;window.__owned = 1&lt;/script&gt; &amp; &#34;quoted&#34; &lt;b&gt;bold&lt;/b&gt;" in html


@pytest.mark.slow  # real runs of every command, shared by the module
def test_report_refuses_what_is_not_a_flowdet_result_and_writes_nothing_there(tmp_path, folders, capsys):
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "summary.json").write_text("{}")
    assert main(["report", str(foreign)]) == 2
    assert "not a folder that flowdet wrote" in capsys.readouterr().err
    assert sorted(p.name for p in foreign.iterdir()) == ["summary.json"]
    clip = tmp_path / "clip"
    assert main(["render", str(small_scenario(tmp_path)), "--frames", "2", "--out", str(clip)]) == 0
    with pytest.raises(ReportError, match="written by `flowdet render`, which has no report"):
        write_report(clip)
    assert not (clip / REPORT).exists()
    with pytest.raises(ReportError, match="no such folder"):
        rebuild_reports(tmp_path / "absent")


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_damaged_result_file_is_named(tmp_path, folders):
    copy = tmp_path / "run"
    copy.mkdir()
    for p in folders["run"].iterdir():
        if p.name != REPORT:
            (copy / p.name).write_bytes(p.read_bytes())
    (copy / "summary.json").write_text('{"config": ')
    with pytest.raises(ReportError, match=r"summary\.json: cannot be read as JSON"):
        write_report(copy)
    (copy / "summary.json").unlink()
    with pytest.raises(ReportError, match=r"summary\.json: missing"):
        write_report(copy)
    assert not (copy / REPORT).exists()


def _report_fails(folder: Path, capsys, expected: str) -> None:
    assert main(["report", str(folder)]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err
    assert not (folder / REPORT).exists()


@pytest.mark.slow  # real runs of every command, shared by the module
def test_report_on_files_without_what_the_page_shows_fails_naming_the_file(tmp_path, folders, capsys):
    def run_copy(name: str) -> Path:
        copy = copy_tree(folders["run"], tmp_path / name)
        (copy / REPORT).unlink()
        return copy

    listing = run_copy("listing")
    (listing / "summary.json").write_text("[]")
    _report_fails(listing, capsys, f"{listing / 'summary.json'}: expected a JSON object, got list")
    empty = run_copy("empty")
    (empty / "frames.jsonl").write_text("")
    _report_fails(empty, capsys, f"{empty / 'frames.jsonl'}: empty; the report needs its records")
    unplotted = run_copy("unplotted")
    (unplotted / "queue.png").unlink()
    _report_fails(unplotted, capsys, f"{unplotted / 'queue.png'}: missing; the report needs it")
    sweep = copy_tree(folders["sweep"], tmp_path / "sweep")
    (sweep / REPORT).unlink()
    key = json.loads((sweep / "aggregate.json").read_text())["keys"][0]
    record = json.loads((sweep / "runs" / f"{key}.json").read_text())
    (sweep / "runs" / f"{key}.json").write_text(json.dumps({k: v for k, v in record.items() if k != "params"}))
    _report_fails(sweep, capsys, f"{sweep / 'runs' / f'{key}.json'}: no params; the report needs it")


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_run_that_raised_is_an_error_row_with_its_traceback_on_both_pages(folders, tmp_path):
    """Pages are made from the files: a run record that says error (as a crashed worker leaves it) is shown."""
    for kind in ("tests", "sweep"):
        copy = copy_tree(folders[kind], tmp_path / kind)
        key = json.loads((copy / "aggregate.json").read_text())["keys"][0]
        record_path = copy / "runs" / f"{key}.json"
        record = json.loads(record_path.read_text())
        broken = {"params": record["params"], "status": "error", "error": "RuntimeError: <b>boom</b>"}
        record_path.write_text(
            json.dumps({**broken, "traceback": "Traceback (most recent call last): ...", "attempts": 2})
        )
        html = write_report(copy).read_text()
        assert '<td class="error">ERROR</td>' in html if kind == "tests" else '<td class="error">error</td>' in html
        assert "RuntimeError: &lt;b&gt;boom&lt;/b&gt;" in html and "<b>boom</b>" not in html
        if kind == "tests":
            assert "Traceback (most recent call last)" in html


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_criterion_not_measured_is_shown_skipped_not_passed(folders, tmp_path):
    html = (folders["tests"] / REPORT).read_text()
    assert '<td class="skipped">skipped: no leader closed in (limit 1.5)</td>' in html  # the failing case's TTC
    copy = copy_tree(folders["tests"], tmp_path / "tests")
    for record_path in (copy / "runs").glob("*.json"):
        record = json.loads(record_path.read_text())
        criteria = record["result"]["criteria"]
        if all(c["passed"] for c in criteria):  # the passing case: its gap now unmeasured
            gap = next(c for c in criteria if c["name"] == "min_gap_m")
            gap.update(passed=False, skipped="no leader in the ego's lane")
            record_path.write_text(json.dumps(record))
    html = write_report(copy).read_text()
    assert "0 of 2 cases passed, 1 skipped (not measured)" in html and '<td class="skipped">skipped</td>' in html
    assert '<td class="skipped">skipped: no leader in the ego&#39;s lane (limit 2)</td>' in html


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_reason_every_criterion_shares_is_said_once_in_the_result_cell(folders, tmp_path):
    copy = copy_tree(folders["tests"], tmp_path / "tests")
    why = "the run ended at 1.3 s, before the scenario's last scripted event at 12 s"
    for record_path in (copy / "runs").glob("*.json"):
        record = json.loads(record_path.read_text())
        for c in record["result"]["criteria"]:
            c.update(passed=False, skipped=why)
        record_path.write_text(json.dumps(record))
    html = write_report(copy).read_text()
    said = why.replace("'", "&#39;")
    assert html.count(f'<td class="skipped">skipped: {said}</td>') == 2  # once per case, in its result cell
    assert f"skipped: {said} (limit" not in html and '<td class="skipped">skipped (limit 1.5)</td>' in html


def test_an_experiments_markdown_cannot_run_script_or_fetch_from_the_network(tmp_path):
    folder = tmp_path / "experiment"
    folder.mkdir()
    write_manifest(folder, "experiment")
    (folder / "hostile.json").write_text("{}")
    (folder / "hostile.md").write_text(
        "# <script>window.__owned = 1</script>\n\n| a | b |\n|---|---|\n| <img src=x onerror=alert(1)> | 2 |\n\n"
        "![tracker](http://example.com/pixel.png) [link](javascript:alert(1))\n"
    )
    html = write_report(folder).read_text()
    assert "<script>window" not in html and "&lt;script&gt;window.__owned = 1&lt;/script&gt;" in html
    assert "<img src=x" not in html and "&lt;img src=x onerror=alert(1)&gt;" in html  # a table cell's raw HTML
    assert "<img" not in html.split('<div class="markdown">')[1].split("</div>")[0]  # no image is fetched
    assert 'href="javascript:' not in html and 'src="http://example.com' not in html


def test_a_page_that_cannot_be_made_costs_the_run_nothing(tmp_path, monkeypatch, capsys):
    from flowdet_plugin.report import registry

    def broken(folder):
        raise KeyError("a page bug")

    monkeypatch.setitem(registry.PAGES, "run", broken)
    out = tmp_path / "run"
    assert main(["run", str(small_scenario(tmp_path)), "--frames", "3", "--no-video", "--out", str(out)]) == 0
    assert "warning: report.html not written (KeyError" in capsys.readouterr().err
    assert (out / "summary.json").is_file() and (out / "frames.jsonl").is_file() and not (out / REPORT).exists()


# --- a protocol suite's pages --------------------------------------------------------------------------

SUITE_CASES = ("CCRs_10kmh_o100", "CCRs_20kmh_o100", "CCRb_50kmh_d6_h12")


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory) -> Path:
    """``flowdet test-scenarios SUITE`` on three Euro NCAP AEB cases (two CCRs grid cells, one CCRb case) with no
    perception and with ground truth, at a small camera (about 15 s on 2 cores)."""
    from importlib import resources

    root = tmp_path_factory.mktemp("suite")
    data = yaml.safe_load((resources.files("scenarios") / "suites" / "euro_ncap_aeb.yaml").read_text())
    data["camera"].update(width=256, height=160)  # the physics does not depend on the camera's size
    (root / "aeb_small.yaml").write_text(yaml.safe_dump(data))
    argv = ["test-scenarios", str(root / "aeb_small.yaml"), "--cases", *SUITE_CASES]
    argv += ["--perception", "none", "ground_truth", "--workers", "1", "--out", str(root / "out")]
    assert main(argv) == 1  # with no perception the ego hits
    return root / "out"


class _Cells(HTMLParser):
    """The grid cells of a suite page: one dict a cell with its grid, case, band, class, text and link."""

    def __init__(self):
        super().__init__()
        self.grid, self.cells, self.ids = None, [], set()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.add(a["id"])
        if "data-grid" in a:
            self.grid = a["data-grid"]
        elif "data-case" in a and self.grid:
            self.cells.append({"grid": self.grid, "case": a["data-case"], "band": a["data-band"], "css": a["class"]})
            self.cells[-1].update(title=a["title"], href=None, text="")
        elif tag == "a" and self.cells and self.cells[-1]["href"] is None and self.cells[-1].get("open", True):
            self.cells[-1]["href"] = a["href"]

    def handle_endtag(self, tag):
        if tag in ("td", "li") and self.cells:
            self.cells[-1]["open"] = False

    def handle_data(self, data):
        if self.cells and self.cells[-1].get("open", True):
            self.cells[-1]["text"] += data


def _grid_cells(html: str) -> tuple[dict[tuple[str, str], dict], set[str]]:
    parser = _Cells()
    parser.feed(html)
    return {(c["grid"], c["case"]): c for c in parser.cells}, parser.ids


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_suite_folder_gets_grids_per_perception_linked_to_a_page_per_case(suite_run):
    html = (suite_run / REPORT).read_text()
    data = json.loads((suite_run / "suite.json").read_text())
    cells, _ = _grid_cells(html)
    assert len(cells) == len(data["cases"]) == 6
    assert "3 cases x 2 perception conditions; " in html and "green: no impact" in html
    assert data["suite"]["protocol"] in html
    none_10, none_20 = cells["CCRs[none]", "CCRs_10kmh_o100"], cells["CCRs[none]", "CCRs_20kmh_o100"]
    assert (none_10["band"], none_10["css"], none_10["text"]) == ("orange", "band band-orange", "10")  # 10 km/h
    assert (none_20["band"], none_20["css"], none_20["text"]) == ("brown", "band band-brown", "20")
    for name in SUITE_CASES[:2]:
        truth = cells["CCRs[ground_truth]", name]
        assert (truth["band"], truth["css"], truth["text"]) == ("green", "band band-green", "")
    assert '<td class="band band-orange" data-case="CCRs_10kmh_o100"' in html  # a test-speed x overlap grid
    assert '<li class="band band-' in html.split('data-family="CCRb"')[1]  # headway x deceleration: case by case
    for case in data["cases"]:
        cell = cells[f"{case['family']}[{case['perception']}]", case["name"]]
        assert cell["band"] == case["band"] and cell["href"] == f"runs/{case['key']}/{REPORT}"
        page = (suite_run / cell["href"]).read_text()  # the link works: the case's page is there
        assert f"suite case · {case['name']} · {case['perception']}" in page
        assert f'data-field="verdict">{case["band"]}:' in page and f'href="../../{REPORT}"' in page
        assert (suite_run / "runs" / case["key"] / TIMELINE_PNG).is_file()


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_case_page_holds_its_measured_values_and_the_detection_timeline_of_its_target(suite_run):
    data = json.loads((suite_run / "suite.json").read_text())
    case = next(c for c in data["cases"] if c["name"] == "CCRs_20kmh_o100" and c["perception"] == "ground_truth")
    folder = suite_run / "runs" / case["key"]
    html = (folder / REPORT).read_text()
    for label, key in (("AEB onset [s]", "aeb_s"), ("true distance at first detection [m]", "first_detection_m")):
        assert f"<td>{label}</td><td>{round(case[key], 3) + 0.0:g}</td>" in html
    assert "<td>ego speed [km/h]</td>" in html and '<td class="pass">pass</td>' in html  # a tolerance held
    assert html.count('<img src="data:image/png;base64,') == 2  # the timeline and closed_loop.png
    trace = [json.loads(line) for line in (folder / "trace.jsonl").read_text().splitlines()]
    frames = frames_of(trace, "lead")
    assert [f.true_gap_m for f in frames] == [r["closed_loop"]["scripted"][0]["gap_m"] for r in trace]
    assert sum(len(f.arrived) for f in frames) > 0 and frames[0].estimate_m is None  # a track needs two hits
    assert frames[1].estimate_m is not None  # ground truth arrives at once: confirmed on the second frame
    assert target_of({"ego_kmh": 70.0, "lead_kmh": 50.0}) == "scripted[0]" and target_of(case["params"]) == "lead"
    vehicles = [{"name": "lead", "gap_m": 9.0, "lane": 0}, {"name": "scripted[0]", "gap_m": 40.0, "lane": 0}]
    cut_out = [{"t": 0.0, "closed_loop": {"scripted": vehicles, "arrived": [[0.0, None]], "estimate": None}}]
    (frame,) = frames_of(cut_out, "scripted[0]")
    assert (frame.true_gap_m, frame.estimate_m, frame.arrived) == (40.0, None, ((0.0, None),))


@pytest.mark.slow  # real runs of every command, shared by the module
def test_report_rebuilds_the_suite_page_and_every_case_page_from_the_files_alone(suite_run, tmp_path):
    copy = copy_tree(suite_run, tmp_path / "suite")
    pages = sorted(copy.rglob(REPORT))
    assert len(pages) == 7
    before = {p: p.read_text() for p in pages}
    for p in [*pages, *copy.rglob(TIMELINE_PNG)]:
        p.unlink()
    written = rebuild_reports(copy)
    assert sorted(written) == pages and written[-1] == copy / REPORT  # the case pages first
    assert {p: p.read_text() for p in pages} == before  # the same pages, from the files alone
    (copy / "runs" / json.loads((copy / "suite.json").read_text())["cases"][0]["key"] / REPORT).unlink()
    write_report(copy)  # the suite page makes a case page it links that is missing
    assert {p: p.read_text() for p in pages} == before


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_suite_case_that_raised_is_a_grey_cell_linked_to_its_error_and_file_text_is_escaped(suite_run, tmp_path):
    copy = copy_tree(suite_run, tmp_path / "suite")
    data = json.loads((copy / "suite.json").read_text())
    i, case = next((i, c) for i, c in enumerate(data["cases"]) if c["name"] == "CCRs_20kmh_o100")
    data["cases"][i] = {  # as protocols/results.case_records writes a run that raised (no params)
        **{k: case[k] for k in ("name", "perception", "seed", "key", "family")},
        **{"error": "RuntimeError: <b>boom</b>\nTraceback ...", "band": None, "points": 0.0, "passed": False},
        **{"time_s": 0.0, "failed_first": None},
    }
    data["suite"]["protocol"] = HOSTILE_NAME
    (copy / "suite.json").write_text(json.dumps(data))
    for p in (copy / "runs" / case["key"]).iterdir():  # a run that raised leaves no folder
        p.unlink()
    (copy / "runs" / case["key"]).rmdir()
    html = write_report(copy).read_text()
    cells, ids = _grid_cells(html)
    error = cells[f"CCRs[{case['perception']}]", "CCRs_20kmh_o100"]  # in the grid: its params from the other run
    assert (error["band"], error["css"], error["text"]) == ("error", "band band-error", "!")
    assert error["href"] == f"#error-{case['key']}" and f"error-{case['key']}" in ids
    assert f'<td><a href="#error-{case["key"]}">CCRs_20kmh_o100</a></td>' in html  # its row in the cases table
    assert "RuntimeError: &lt;b&gt;boom&lt;/b&gt;" in html and "<b>boom</b>" not in html
    assert HOSTILE_NAME not in html and "&lt;script&gt;window.__owned = 1&lt;/script&gt;" in html
    assert "1 error under" in html


@pytest.mark.slow  # real runs of every command, shared by the module
def test_a_case_whose_function_failed_says_why_on_its_page_and_in_its_cell(suite_run, tmp_path):
    copy = copy_tree(suite_run, tmp_path / "suite")
    data = json.loads((copy / "suite.json").read_text())
    assert {c["function"] for c in data["cases"]} == {"reference"} and data["suite"]["functions"].keys() == {
        "reference"
    }
    i, case = next((i, c) for i, c in enumerate(data["cases"]) if c["name"] == "CCRs_20kmh_o100")
    failed = {"band": None, "points": 0.0, "passed": False, "outcome": "function error", "failed_first": None}
    data["cases"][i] = {**case, **failed, "function_error": FUNCTION_REASON}  # as the worker writes one
    (copy / "suite.json").write_text(json.dumps(data))
    summary = copy / "runs" / case["key"] / "summary.json"
    summary.write_text(json.dumps({**json.loads(summary.read_text()), **failed, "function_error": FUNCTION_REASON}))
    case_page = write_report(copy / "runs" / case["key"]).read_text()
    assert f'data-field="verdict">function error: {FUNCTION_REASON} · points 0 · not passed' in case_page
    cells, _ = _grid_cells(write_report(copy).read_text())
    cell = cells[f"CCRs[{case['perception']}]", "CCRs_20kmh_o100"]  # one function: the grid's name of before
    assert (cell["band"], cell["text"], cell["href"]) == ("function_error", "F", f"runs/{case['key']}/{REPORT}")
    assert f"function error: {FUNCTION_REASON}" in cell["title"]


def test_families_beyond_speed_and_overlap_are_drawn_case_by_case():
    def case(name, family, **params):
        base = {"perception": "ground_truth", "seed": None, "key": name, "band": "green", "points": 1.0}
        return {"name": name, "family": family, "params": params, **base, "passed": True, "impact": False}

    cases = [
        case("CCRs_10kmh_o50", "CCRs", ego_kmh=10.0, overlap_pct=50.0, target_kmh=0.0, start_gap_m=6.2),
        case("CCRs_10kmh_o100", "CCRs", ego_kmh=10.0, overlap_pct=100.0, target_kmh=0.0, start_gap_m=6.2),
        case("CCRb_50kmh_d6_h12", "CCRb", ego_kmh=50.0, overlap_pct=100.0, target_kmh=50.0, headway_m=12.0),
        case("CutIn_50v10kmh", "CutIn", ego_kmh=50.0, overlap_pct=100.0, target_kmh=10.0, lane_change_ttc_s=2.5),
        case("CutIn_120v70kmh", "CutIn", ego_kmh=120.0, overlap_pct=100.0, target_kmh=70.0, lane_change_ttc_s=3.0),
    ]
    grids = family_grids(cases, lambda c: None)
    (ccrs,) = grids["CCRs"]
    assert ccrs.columns == ("50 %", "100 %") and [label for label, _ in ccrs.rows] == ["10"]
    assert [g.cells and [c.name for c in g.cells] for g in grids["CCRb"] + grids["CutIn"]] == [
        ["CCRb_50kmh_d6_h12"],
        ["CutIn_50v10kmh", "CutIn_120v70kmh"],
    ]


REFERENCE = {"acc": None, "aeb": {"fcw_ttc_s": 2.6, "brake_deceleration": 3.5}, "path_margin_m": 0.8}
MY_AEB = {"class": "examples/my_aeb.py:MyAeb", "params": {"brake_ttc_s": 1.4}, "sha256": "0123456789abcdef"}
FUNCTION_REASON = "step at 1.2 s: acceleration nan is not a number"


def _hand_case(name: str, family: str, function: str | None, perception: str, params: dict, **verdict) -> dict:
    """A case record as ``protocols/results.case_records`` writes one; ``function`` None: one of a suite.json of
    before --function (no ``function``, no ``function_error``); ``impact``: the impact speed [km/h];
    ``failed``: a function error with that reason."""
    impact, failed = verdict.get("impact"), verdict.get("failed")
    band = (
        None
        if failed
        else "green"
        if impact is None
        else ("yellow", "orange", "brown", "red")[min(3, int(impact // 10))]
    )
    points = 0.0 if failed else {"green": 1.0, "yellow": 0.75, "orange": 0.5, "brown": 0.25, "red": 0.0}[band]
    outcome = "function error" if failed else "avoided" if impact is None else "impact"
    key = f"{name}-{function or 'old'}-{perception}"
    record = {
        **{"name": name, "family": family, "cell": "AEB", "params": params, "perception": perception, "seed": None},
        **{"key": key, "end": "decided" if impact is None else "impact", "impact": impact is not None},
        **{"impact_speed_kmh": impact, "min_ttc_s": 0.9, "first_detection_m": 35.0, "end_s": 5.0},
        **{"outcome": outcome, "band": band, "points": points, "passed": band == "green", "time_s": 2.0},
        **{"error": None, "failed_first": verdict.get("failed_first")},
    }
    if function is not None:
        record.update(function=function, function_error=failed)
    return record


def _hand_made_suite(folder: Path, *, functions=("reference", "MyAeb"), old: bool = False) -> Path:
    """A suite folder made by hand, no runs: CCRs (10 and 20 km/h x 50 and 100 % overlap) and one CCRb case under
    each function x ground_truth and odn; MyAeb's CCRs_20kmh_o50 under odn a function error, its
    CCRb case a hit. ``old``: suite.json as written before --function (no function per case, no header's
    functions)."""
    from flowdet_plugin.protocols.results import SUITE_COMMAND
    from flowdet_plugin.protocols.scoring import totals

    grid = {
        (v, o): {"ego_kmh": v, "overlap_pct": o, "target_kmh": 0.0, "start_gap_m": v / 3.6 * 4, "relative_kmh": v}
        for v in (10.0, 20.0)
        for o in (50.0, 100.0)
    }
    ccrb = {"ego_kmh": 50.0, "overlap_pct": 100.0, "target_kmh": 50.0, "headway_m": 12.0, "deceleration": 6.0}
    outcomes = {  # (function, perception, case): impact speed / function error, what failed first
        ("reference", "odn", "CCRs_20kmh_o100"): {"impact": 8.0, "failed_first": "detection"},
        ("MyAeb", "ground_truth", "CCRb_50kmh_d6_h12"): {"impact": 12.0},
        ("MyAeb", "odn", "CCRs_20kmh_o50"): {"failed": FUNCTION_REASON},
        ("MyAeb", "odn", "CCRb_50kmh_d6_h12"): {"impact": 21.5, "failed_first": "controller"},
    }
    cases = []
    for function in functions:
        for perception in ("ground_truth", "odn"):
            named = [(f"CCRs_{v:g}kmh_o{o:g}", "CCRs", grid[v, o]) for v, o in grid]
            for name, family, params in [*named, ("CCRb_50kmh_d6_h12", "CCRb", ccrb)]:
                verdict = outcomes.get((function, perception, name), {})
                cases.append(_hand_case(name, family, None if old else function, perception, params, **verdict))
    header = {
        "name": "euro_ncap_aeb",
        "protocol": "Euro NCAP AEB Car-to-Car (by hand)",
        "file": None,
        "sha256": "feedbeef" * 8,
        "function": REFERENCE,
        "options": {"actions": "paper", "scheduler": "fifo", "platform": "measured-here", "fps": None, "compute": None},
        "selection": {"cases": None, "perceptions": ["ground_truth", "odn"], "seeds": None},
        "filtered": False,
    }
    if not old:
        configs = {"reference": REFERENCE, "MyAeb": MY_AEB}
        header["functions"] = {f: configs[f] for f in functions}
        header["selection"]["functions"] = list(functions)
    data = {"suite": header, "cases": cases, "totals": totals(cases), "timing": {"wall_s": 12.0, "case_s": 40.0}}
    if old:
        for t in data["totals"]:
            del t["function"]
    folder.mkdir(parents=True, exist_ok=True)
    write_manifest(folder, SUITE_COMMAND)
    (folder / "suite.json").write_text(json.dumps(data))
    return folder


def _rows(html: str, table: str) -> list[str]:
    """The body rows of a page's table ``table``, as HTML."""
    body = html.split(f'<table data-table="{table}"', 1)[1].split("</table>", 1)[0].split("<tbody>", 1)[1]
    return [row.split("</tr>", 1)[0] for row in body.split("<tr>")[1:]]


def test_two_functions_x_two_conditions_give_four_totals_rows_and_four_grids_a_family(tmp_path):
    html = write_report(_hand_made_suite(tmp_path / "suite")).read_text()
    totals = _rows(html, "totals")
    assert len(totals) == 4
    assert [row.split("</td>")[:2] for row in totals] == [
        ["<td>reference", "<td>ground_truth"],
        ["<td>reference", "<td>odn"],
        ["<td>MyAeb", "<td>ground_truth"],
        ["<td>MyAeb", "<td>odn"],
    ]
    assert "<th>function</th><th>perception</th>" in html and "<th>function errors</th>" in html
    cells, _ = _grid_cells(html)
    grids = list(dict.fromkeys(grid for grid, _ in cells))
    assert grids == [
        f"{family}[{p},function={f}]"
        for family in ("CCRs", "CCRb")
        for f in ("reference", "MyAeb")
        for p in ("ground_truth", "odn")
    ]
    assert len(cells) == 20 and html.count('class="function-row" data-function="MyAeb"') == 2  # a row a family
    hit = cells["CCRs[odn,function=reference]", "CCRs_20kmh_o100"]
    assert (hit["band"], hit["text"]) == ("yellow", "8") and "failed first: detection" in hit["title"]
    assert "with reference" in hit["title"]
    assert cells["CCRs[odn,function=MyAeb]", "CCRs_20kmh_o100"]["band"] == "green"  # the other function's
    assert "5 cases x 2 functions x 2 perception conditions; " in html
    assert "1 function error under odn with MyAeb (3 of 5 passed)" in html
    # each function's settings, from the header's functions
    assert _rows(html, "function-MyAeb")[0] == "<td>class</td><td>examples/my_aeb.py:MyAeb</td>"
    assert "<td>params brake_ttc_s</td><td>1.4</td>" in "".join(_rows(html, "function-MyAeb"))
    assert "<td>aeb fcw_ttc_s</td><td>2.6</td>" in "".join(_rows(html, "function-reference"))
    assert "<td>--function</td><td>reference MyAeb</td>" in html


def test_a_function_error_is_its_own_cell_with_its_reason_on_the_suite_page(tmp_path):
    html = write_report(_hand_made_suite(tmp_path / "suite")).read_text()
    cells, _ = _grid_cells(html)
    failed = cells["CCRs[odn,function=MyAeb]", "CCRs_20kmh_o50"]
    assert (failed["band"], failed["css"], failed["text"]) == ("function_error", "band band-function_error", "F")
    assert failed["title"] == f"CCRs_20kmh_o50 under odn with MyAeb: function error: {FUNCTION_REASON}; not passed"
    assert "F&nbsp;</span>function error: the function under test raised" in html  # in the legend
    assert f"CCRs_20kmh_o50 [MyAeb, odn]: {FUNCTION_REASON}" in html  # the list of function errors
    row = next(r for r in _rows(html, "cases") if "CCRs_20kmh_o50" in r and "function error" in r)
    assert '<td class="band band-function_error">function error</td>' in row
    assert '<td class="fail">FAIL</td>' in row
    assert ".band-function_error { background: #7b2d8e;" in html


def test_a_suite_json_of_before_functions_still_renders_as_the_references(tmp_path):
    old = write_report(_hand_made_suite(tmp_path / "old", functions=("reference",), old=True)).read_text()
    one = write_report(_hand_made_suite(tmp_path / "one", functions=("reference",))).read_text()
    cells, _ = _grid_cells(old)
    assert list(dict.fromkeys(grid for grid, _ in cells)) == [
        "CCRs[ground_truth]",
        "CCRs[odn]",
        "CCRb[ground_truth]",
        "CCRb[odn]",
    ]
    assert "<th>function</th>" not in old and 'class="function-row"' not in old
    assert "5 cases x 2 perception conditions; " in old and "under reference" not in old
    assert "<td>aeb fcw_ttc_s</td><td>2.6</td>" in "".join(_rows(old, "function-reference"))
    assert len(_rows(old, "totals")) == 2
    # one function, new or old suite.json: the same grids, totals and cases
    assert _grid_cells(one)[0] == cells and _rows(one, "totals") == _rows(old, "totals")
    assert _rows(one, "cases") == _rows(old, "cases")


# --- in a real browser -------------------------------------------------------------------------------

needs_browser = pytest.mark.skipif(
    chromium_path() is None and not os.environ.get("FLOWDET_REQUIRE_BROWSER"),
    reason="no Chromium here (apt-get install chromium; .ci/run installs it)",
)


@pytest.fixture(scope="module")
def page():
    from flowdet_plugin.report.browser import headless_chromium

    with headless_chromium() as p:
        yield p


def _open(page, path: Path) -> None:
    page.goto(path.resolve().as_uri())
    page.wait_for_load_state("load")  # images included


def _table(page, name: str) -> list[dict[str, str]]:
    """A table of the rendered page as one dict per row, header -> the cell's visible text."""
    return page.evaluate(
        """(name) => {
            const t = document.querySelector(`table[data-table="${name}"]`);
            const head = [...t.querySelectorAll("thead th")].map((th) => th.innerText.trim());
            return [...t.querySelectorAll("tbody tr")].map((tr) =>
                Object.fromEntries([...tr.children].map((td, i) => [head[i], td.innerText.trim()])));
        }""",
        name,
    )


def _cell_classes(page, name: str, column: str) -> list[str]:
    return page.evaluate(
        """([name, column]) => {
            const t = document.querySelector(`table[data-table="${name}"]`);
            const i = [...t.querySelectorAll("thead th")].findIndex((th) => th.innerText.trim() === column);
            return [...t.querySelectorAll("tbody tr")].map((tr) => tr.children[i].className);
        }""",
        [name, column],
    )


def _images_loaded(page) -> list[int]:
    widths = page.evaluate("[...document.images].map((img) => img.complete ? img.naturalWidth : 0)")
    assert widths, "the page has no images"
    return widths


def _close(text: str, value) -> bool:
    if value is None:
        return text == "–"
    return abs(float(text) - value) <= 5e-5


@needs_browser
@pytest.mark.slow  # real runs of every command, shared by the module
def test_run_page_in_a_browser_shows_the_summary_the_plots_and_a_steppable_video(folders, page):
    summary = json.loads((folders["run"] / "summary.json").read_text())
    _open(page, folders["run"] / REPORT)
    assert page.inner_text('[data-field="scenario"]') == HOSTILE_NAME
    assert page.evaluate("window.__owned") is None  # the name's <script> never ran
    rows = {r["regime"]: r for r in _table(page, "scores")}
    assert set(rows) == {"overall", "stopped", "moving", "transition"}  # every regime, scored or said empty
    for regime in {"stopped", "moving", "transition"} - set(summary["per_regime"]):
        assert rows.pop(regime)["capture recall"] == "no frames in this regime"
    headline = page.inner_text('[data-field="headline"]')
    assert headline.startswith(f"{summary['frames']} frames, {summary['config']['policy']}: sAP50 ")
    assert f"{summary['streaming']['overall']['sAP50']:.3f}" in headline
    assert f"{summary['switches']} switches" in headline
    settings = {r["setting"]: r["value"] for r in _table(page, "settings")}
    assert summary["config"]["V"] is None and settings["V"] == f"{summary['in_force']['V']} (default)"
    assert summary["config"]["size"] is None and settings["size"] == f"{summary['in_force']['size']} (default)"
    assert settings["platform_scale"] == f"{summary['operating_point']['platform_scale']} (default)"  # not "-"
    for regime, row in rows.items():
        scores = summary["overall"] if regime == "overall" else summary["per_regime"][regime]
        stream = summary["streaming"][regime]
        assert int(row["frames"]) == scores["capture"]["frames"]
        for when in ("capture", "timely"):
            for what in ("recall", "precision"):
                assert _close(row[f"{when} {what}"], scores[when][what]), (regime, when, what)
        assert _close(row["sAP50"], stream["sAP50"]) and _close(row["sAP50:95"], stream["sAP50_95"])
        assert _close(row["mean lag [frames]"], stream["mean_lag_frames"])
    queue = {r["queue"]: r["value"] for r in _table(page, "queue")}
    assert _close(queue["time-average backlog [frames]"], summary["queue"]["time_average"])
    assert int(queue["switches"]) == summary["switches"]
    assert all(w > 0 for w in _images_loaded(page))
    page.wait_for_function("document.getElementById('video').readyState >= 1", timeout=20_000)
    duration = page.evaluate("document.getElementById('video').duration")
    assert duration == pytest.approx(summary["frames"] / summary["scenario_fps"], abs=1.5 / summary["scenario_fps"])
    records = [json.loads(line) for line in (folders["run"] / "frames.jsonl").read_text().splitlines()]
    for _ in range(3):
        page.click("button[data-step='1']")
        page.wait_for_function("document.getElementById('video').seeking === false")
    page.wait_for_function("document.getElementById('frame-readout').innerText.startsWith('frame 3 ')")
    readout = page.inner_text("#frame-readout")
    assert f"· {records[3]['regime']} · {records[3]['decision']['action']} ·" in readout
    assert f"{len(records[3]['detections'])} detections" in readout


@needs_browser
@pytest.mark.slow  # real runs of every command, shared by the module
def test_scenario_tests_page_marks_the_failing_case_and_links_each_case_page(folders, page):
    from flowdet_plugin.closedloop.criteria import record_outcome

    _open(page, folders["tests"] / REPORT)
    assert page.inner_text('[data-field="verdict"]') == "1 of 2 cases passed"
    suites = page.eval_on_selector_all("table[data-table]", "ts => ts.map((t) => t.dataset.table)")
    failing = next(s for s in suites if s.endswith("lead_brake_fail.yaml"))
    passing = next(s for s in suites if s.endswith("lead_brake_pass.yaml"))
    (bad,), (good,) = _table(page, failing), _table(page, passing)
    assert bad["result"] == "FAIL" and _cell_classes(page, failing, "result") == ["fail"]
    assert good["result"] == "pass" and _cell_classes(page, passing, "result") == ["pass"]
    assert bad["min_gap_m"].endswith("(limit 1000)") and _cell_classes(page, failing, "min_gap_m") == ["fail"]
    assert _cell_classes(page, failing, "no_collision") == ["pass"]  # the other criteria still pass
    assert all(w > 0 for w in _images_loaded(page))
    page.click(f'table[data-table="{failing}"] a')  # the case's own page
    page.wait_for_load_state("load")
    assert page.inner_text('[data-field="verdict"]') == "FAILED"
    summary = json.loads((Path(page.url.removeprefix("file://")).parent / "summary.json").read_text())
    shown = {r["criterion"]: r for r in _table(page, "criteria")}
    for c in summary["criteria"]:
        assert (
            shown[c["name"]]["result"] == {"passed": "pass", "failed": "FAIL", "skipped": "skipped"}[record_outcome(c)]
        )
        assert shown[c["name"]]["limit"] == str(c["limit"]) or _close(shown[c["name"]]["limit"], c["limit"])
    assert all(w > 0 for w in _images_loaded(page))


@needs_browser
@pytest.mark.slow  # real runs of every command, shared by the module
def test_sweep_page_shows_the_aggregate_and_links_every_run(folders, page):
    data = json.loads((folders["sweep"] / "aggregate.json").read_text())
    _open(page, folders["sweep"] / REPORT)
    (row,) = _table(page, "aggregate")
    seeds, metric = data["rows"][0]["seeds"], data["rows"][0]["metrics"]["timely_recall[overall]"]
    interval = f"{metric['mean']:.3f}" + (
        "" if metric["low"] is None else f" [{metric['low']:.3f}, {metric['high']:.3f}]"
    )
    assert row["timely recall"] == interval + ("" if metric["n"] == len(seeds) else f" (n={metric['n']})")
    assert row["seeds"] == ", ".join(map(str, seeds))
    runs = _table(page, "runs")
    assert [r["run"] for r in runs] == data["keys"] and {r["status"] for r in runs} == {"ok"}
    links = page.eval_on_selector_all('table[data-table="runs"] a', "as => as.map((a) => a.href)")
    assert len(links) == 2
    for link in links:
        page.goto(link)
        page.wait_for_load_state("load")
        assert page.title().startswith("flowdet run")
        assert all(w > 0 for w in _images_loaded(page))


@needs_browser
@pytest.mark.slow  # real runs of every command, shared by the module
def test_compare_and_experiment_pages_hold_their_files_numbers(folders, page):
    data = json.loads((folders["compare"] / "compare.json").read_text())
    _open(page, folders["compare"] / REPORT)
    rows = {r["policy"]: r for r in _table(page, "policies")}
    assert set(rows) == set(data["policies"])
    for policy, s in data["policies"].items():
        assert _close(rows[policy]["timely recall"], s["overall"]["timely"]["recall"])
        assert _close(rows[policy]["sAP50"], s["streaming"]["overall"]["sAP50"])
    assert all(w > 0 for w in _images_loaded(page))
    assert page.inner_text('[data-field="headline"]').startswith(f"{len(data['policies'])} policies on ")
    page.set_viewport_size({"width": 1280, "height": 800})  # the table is wider than the page: it scrolls in its box
    box = "document.querySelector('table[data-table=\"policies\"]').parentElement"
    assert page.evaluate(f"{box}.scrollWidth > {box}.clientWidth")
    first = "document.querySelector('table[data-table=\"policies\"] tbody td').getBoundingClientRect().left"
    before = page.evaluate(first)
    page.evaluate(f"{box}.scrollLeft = 10000")
    assert page.evaluate(f"{box}.scrollLeft") > 0 and page.evaluate(first) == pytest.approx(before, abs=1)
    _open(page, folders["experiment"] / REPORT)
    assert page.eval_on_selector_all("section[data-experiment]", "s => s.map((x) => x.dataset.experiment)") == [
        "vsweep"
    ]
    assert page.eval_on_selector_all("section table tbody tr", "rows => rows.length") > 0
    assert all(w > 0 for w in _images_loaded(page))


@needs_browser
@pytest.mark.slow  # real runs of every command, shared by the module
def test_suite_grids_render_in_their_band_colours_uncut_and_each_cell_opens_its_case_page(suite_run, page):
    _open(page, suite_run / REPORT)
    cells = page.eval_on_selector_all(
        "[data-grid] [data-case]",
        "cs => cs.map((c) => ({case: c.dataset.case, band: c.dataset.band, bg: getComputedStyle(c).backgroundColor}))",
    )
    assert len(cells) == 6
    for c in cells:
        hex_colour = BAND_COLOURS[c["band"]].lstrip("#")
        assert c["bg"] == "rgb({}, {}, {})".format(*(int(hex_colour[i : i + 2], 16) for i in (0, 2, 4))), c
    cut = page.evaluate(
        """() => [...document.querySelectorAll("[data-grid]")].filter((g) =>
            g.getBoundingClientRect().right > document.documentElement.clientWidth
            || g.scrollWidth > g.clientWidth + 1).map((g) => g.dataset.grid)"""
    )
    assert cut == [] and page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")
    page.click('[data-grid="CCRs[none]"] [data-case="CCRs_20kmh_o100"] a')
    page.wait_for_load_state("load")
    assert page.inner_text('[data-field="verdict"]').startswith("brown: impact at 20")
    assert len(_images_loaded(page)) == 2 and all(w > 0 for w in _images_loaded(page))
    measured = {r["measured"]: r["value"] for r in _table(page, "measured")}
    assert measured["impact"] == "yes" and measured["impact speed (relative) [km/h]"] == "20"
    page.click('[data-field="suite-link"]')
    page.wait_for_load_state("load")
    assert page.title() == "flowdet suite · euro_ncap_aeb"


@needs_browser
@pytest.mark.slow  # a browser
def test_two_functions_render_a_row_of_grids_each_and_a_function_error_its_own_colour(tmp_path, page):
    folder = _hand_made_suite(tmp_path / "suite")
    write_report(folder)
    _open(page, folder / REPORT)
    totals = _table(page, "totals")
    assert [(r["function"], r["perception"]) for r in totals] == [
        ("reference", "ground_truth"),
        ("reference", "odn"),
        ("MyAeb", "ground_truth"),
        ("MyAeb", "odn"),
    ]
    assert [r["function errors"] for r in totals] == ["0", "0", "0", "1"]
    cells = page.eval_on_selector_all(
        "[data-grid] [data-case]",
        "cs => cs.map((c) => ({band: c.dataset.band, bg: getComputedStyle(c).backgroundColor, text: c.innerText}))",
    )
    assert len(cells) == 20
    for c in cells:
        hex_colour = BAND_COLOURS[c["band"]].lstrip("#")
        assert c["bg"] == "rgb({}, {}, {})".format(*(int(hex_colour[i : i + 2], 16) for i in (0, 2, 4))), c
    assert [c["text"].strip() for c in cells if c["band"] == "function_error"] == ["F"]
    failed = page.get_attribute('[data-grid="CCRs[odn,function=MyAeb]"] [data-case="CCRs_20kmh_o50"]', "title")
    assert f"function error: {FUNCTION_REASON}" in failed
    # the two grids of a function side by side, the functions one above the other
    boxes = {
        g: page.locator(f'[data-grid="CCRs[{g}]"]').bounding_box()
        for g in ("ground_truth,function=reference", "odn,function=reference", "ground_truth,function=MyAeb")
    }
    assert boxes["odn,function=reference"]["x"] > boxes["ground_truth,function=reference"]["x"]
    assert boxes["ground_truth,function=MyAeb"]["y"] > boxes["ground_truth,function=reference"]["y"]
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")
    settings = {r["driving function"]: r["value"] for r in _table(page, "function-MyAeb")}
    assert settings["class"] == "examples/my_aeb.py:MyAeb" and settings["params brake_ttc_s"] == "1.4"
