"""The pages of a protocol suite run (``flowdet test-scenarios SUITE``): the suite page from DIR/suite.json,
and one page per case from its folder DIR/runs/KEY/ (summary.json, trace.jsonl, closed_loop.png).

Speeds are km/h, times s (sim time from the case's start), gaps m, as the suite's files hold them.
"""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.export.staging import read_manifest
from flowdet_plugin.protocols.results import (
    DEFAULT_FUNCTION,
    JUNIT,
    SUITE_COMMAND,
    SUITE_JSON,
    function_of,
    function_reason,
    functions_of,
    settings,
)
from flowdet_plugin.protocols.scoring import UNDECIDED
from flowdet_plugin.report.grids import (
    BAND_MARKS,
    BAND_MEANING,
    BANDS,
    FUNCTION_ERROR_BAND,
    band_css,
    band_styles,
    by_function,
    family_grids,
)
from flowdet_plugin.report.pages import (
    REPORT,
    ReportError,
    figures,
    read_json,
    read_jsonl,
    require,
    run_link,
    settings_table,
)
from flowdet_plugin.report.tables import Cell, Table, key_values, verdict
from flowdet_plugin.report.timeline import TIMELINE_PNG, closest_gap_m, frames_of, plot_timeline, target_of

CASE_KEYS = ("name", "family", "perception", "seed", "key", "band", "points", "passed")


def _g(value) -> str:
    """A measured number as text: '–' for none, else to 3 decimals without trailing zeros."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    return f"{round(value, 3) + 0.0:g}" if isinstance(value, float) else str(value)


def function_table(function: dict | None) -> Table:
    """The driving function's settings, one row each ('aeb fcw_ttc_s', 2.6; TTCs s, decelerations m/s^2,
    gaps m); a part that is off (``acc: null``) says so."""
    rows = []
    for part, config in (function or {}).items():
        if isinstance(config, dict):
            rows += [[f"{part} {k}", _g(v)] for k, v in config.items()]
        else:
            rows.append([part, "off" if config is None else _g(config)])
    return Table(name="function", header=("driving function", "value"), rows=rows)


# --- the suite page -------------------------------------------------------------------------------------


def _cases(data: dict, where: Path) -> list[dict]:
    """suite.json's case records, each holding what the grids and the table show."""
    if not isinstance(data["cases"], list):
        raise ReportError(f"{where}: cases is not a list; the report needs one record per case")
    return [require(c, f"{where} cases[{i}]", *CASE_KEYS) for i, c in enumerate(data["cases"])]


def _label(band: str | None) -> str:
    """A band's (or look's) name in words: 'function error', 'grey' (an error)."""
    return "grey" if band is None else band.replace("_", " ")


def totals_table(totals: list[dict]) -> Table:
    """Per function x perception condition: each family's points / cases, the suite's points and share, passes,
    errors (the function column where more than one function ran; function errors where a function failed)."""
    families = list(dict.fromkeys(f for t in totals for f in t["families"]))
    many = len({t.get("function") or DEFAULT_FUNCTION for t in totals}) > 1
    failed = any(t["suite"].get("function_errors") for t in totals)
    rows = []
    for t in totals:
        s = t["suite"]
        cells = [
            f"{_g(t['families'][f]['points'])} / {t['families'][f]['cases']}" if f in t["families"] else "–"
            for f in families
        ]
        share = "–" if s["share"] is None else f"{100 * s['share']:.0f} %"
        passed = Cell(f"{s['passed']} / {s['cases']}", css="pass" if s["passed"] == s["cases"] else "fail")
        first = [t.get("function") or DEFAULT_FUNCTION] if many else []
        row = [*first, t["perception"], *cells, f"{_g(s['points'])} / {s['cases']}", share, passed, s["errors"]]
        if failed:
            n = s.get("function_errors", 0)
            row.append(Cell(n, css=band_css(FUNCTION_ERROR_BAND)) if n else n)
        rows.append(row)
    header = ("perception", *(f"{f} points / cases" for f in families), "suite points / cases", "share", "passed")
    header = (*(("function",) if many else ()), *header, "errors", *(("function errors",) if failed else ()))
    caption = "Points: 1 a case at full score (the band's points, or the protocol's rule for ACC and UN R152)."
    if failed:
        caption += " A function error (the function raised or answered out of contract) fails its case, 0 points."
    return Table(name="totals", header=header, rows=rows, caption=caption)


def suite_settings_table(suite: dict) -> Table:
    """What every run shared (the options) and what was selected (cases, perception conditions, seeds), with
    the suite's file and digest: a filtered or non-default run says so."""
    rows = {
        "suite file": suite.get("file") or "(shipped with flowdet)",
        "suite sha256": suite.get("sha256"),
        **settings(suite),
        "filtered": "yes: totals cover the selected cases only" if suite.get("filtered") else "no",
    }
    return key_values("settings", rows)


def summary_line(cases: list[dict], timing: dict | None) -> str:
    """What happened, in one line: cases (x functions) x conditions (x seeds), then per function and condition
    its bands and passes."""
    names = list(dict.fromkeys(c["name"] for c in cases))
    functions = functions_of(cases)
    perceptions = list(dict.fromkeys(c["perception"] for c in cases))
    seeds = list(dict.fromkeys(c["seed"] for c in cases))
    head = f"{len(names)} case{'s' if len(names) != 1 else ''}"
    if len(functions) > 1:
        head += f" x {len(functions)} functions"
    head += f" x {len(perceptions)} perception condition" + ("s" if len(perceptions) != 1 else "")
    if seeds != [None]:
        head += f" x {len(seeds)} seed{'s' if len(seeds) != 1 else ''}"
    parts = []
    for f, p in dict.fromkeys((function_of(c), c["perception"]) for c in cases):
        mine = [c for c in cases if (function_of(c), c["perception"]) == (f, p)]
        counts = [f"{sum(1 for c in mine if c['band'] == b)} {b}" for b in BANDS if any(c["band"] == b for c in mine)]
        errors = sum(1 for c in mine if c.get("error"))
        counts += [f"{errors} error{'s' if errors != 1 else ''}"] if errors else []
        failed = sum(1 for c in mine if function_reason(c) is not None)
        counts += [f"{failed} function error{'s' if failed != 1 else ''}"] if failed else []
        undecided = sum(1 for c in mine if c.get("outcome") == UNDECIDED)
        counts += [f"{undecided} undecided"] if undecided else []
        passed = sum(1 for c in mine if c["passed"])
        under = f"{p} with {f}" if len(functions) > 1 else p
        parts.append(f"{', '.join(counts)} under {under} ({passed} of {len(mine)} passed)")
    wall = f" Ran in {_g(timing['wall_s'])} s." if timing and timing.get("wall_s") is not None else ""
    return f"{head}; " + "; ".join(parts) + "." + wall


CASE_HEADER = (
    "case",
    "function",
    "perception",
    "seed",
    "band",
    "impact speed [km/h]",
    "speed reduction [km/h]",
    "min TTC [s]",
    "FCW onset [s]",
    "AEB onset [s]",
    "first detection [s]",
    "first detection [m]",
    "points",
    "result",
    "failed first",
    "time [s]",
)


def cases_table(cases: list[dict], href) -> Table:
    """Every case record, one row each, linked to its page (or, for an error, to its traceback); the function
    column only where more than one function ran, the seed column only where a seed was given, what failed
    first only where a case has it (a function error has none: its reason is in the page's list of them)."""
    shown = {
        "function": len(functions_of(cases)) > 1,
        "seed": any(c["seed"] is not None for c in cases),
        "failed first": any(c.get("failed_first") for c in cases),
    }
    rows = []
    for c in cases:
        outcome = "error" if c.get("error") else "passed" if c["passed"] else "failed"
        reason = function_reason(c)
        band = c["band"] or (UNDECIDED if c.get("outcome") == UNDECIDED else None)
        band = FUNCTION_ERROR_BAND if reason is not None else band
        rows.append(
            [
                Cell(c["name"], href=href(c)),
                function_of(c),
                c["perception"],
                c["seed"],
                Cell(_label(band) if band else "error", css=band_css(band)),
                *(_g(c.get(k)) for k in ("impact_speed_kmh", "speed_reduction_kmh", "min_ttc_s", "fcw_s", "aeb_s")),
                *(_g(c.get(k)) for k in ("first_detection_s", "first_detection_m")),
                _g(c["points"]),
                verdict(outcome),
                c.get("failed_first") or "",
                _g(c.get("time_s")),
            ]
        )
    caption = (
        "Times from the case's start; first detection: when a result that saw the target first arrived, and the "
        "true distance to it then. Failed first (a policy's case that did not pass): controller (it fails with "
        "ground truth too), delay (it passes with ground truth, fails with the true boxes delayed) or detection, "
        "each against the same function's runs."
    )
    keep = [i for i, h in enumerate(CASE_HEADER) if shown.get(h, True)]
    return Table(
        name="cases",
        header=tuple(CASE_HEADER[i] for i in keep),
        rows=[[row[i] for i in keep] for row in rows],
        caption=caption,
    )


def functions_tables(suite: dict, cases: list[dict]) -> list[tuple[str, Table]]:
    """Each function's configuration (suite.json's ``suite.functions``, in the selection's order), one table
    each; a suite.json whose cases name no function has only the reference."""
    configs = suite.get("functions") or {}
    order = [*((suite.get("selection") or {}).get("functions") or []), *configs, *functions_of(cases)]
    tables = []
    for label in dict.fromkeys(order):
        config = configs.get(label) if configs else suite.get("function")
        table = function_table(config)
        tables.append((label, Table(name=f"function-{label}", header=table.header, rows=table.rows)))
    return tables


def suite_page(folder: Path) -> tuple[str, dict]:
    """``flowdet test-scenarios SUITE``: the totals, each family's grid per function x perception condition,
    every case, each function's settings."""
    path = folder / SUITE_JSON
    data = read_json(path, "suite", "cases", "totals")
    suite = require(data["suite"], f"{path} suite", "name", "protocol")
    cases = _cases(data, path)

    def href(case: dict) -> str | None:
        return run_link(folder, case["key"]) or (f"#error-{case['key']}" if case.get("error") else None)

    many = len(functions_of(cases)) > 1

    def named(c: dict) -> str:
        return f"{c['name']} [{function_of(c) + ', ' if many else ''}{c['perception']}]"

    errors = [{"id": f"error-{c['key']}", "name": named(c), "text": c["error"]} for c in cases if c.get("error")]
    function_errors = [
        {"name": named(c), "href": href(c), "reason": function_reason(c)}
        for c in cases
        if function_reason(c) is not None and not c.get("error")
    ]
    return "suite.html.j2", {
        "title": f"suite · {suite['name']}",
        "scenario": None,
        "protocol": suite["protocol"],
        "description": suite.get("description"),
        "summary": summary_line(cases, data.get("timing")),
        "totals": totals_table(data["totals"]),
        "many_functions": many,
        "families": {f: by_function(grids) for f, grids in family_grids(cases, href).items()},
        "legend": [
            (b or "error", BAND_MARKS.get(b, ""), _label(b), BAND_MEANING[b])
            for b in (*BANDS, UNDECIDED, FUNCTION_ERROR_BAND, None)
        ],
        "settings": suite_settings_table(suite),
        "filtered": bool(suite.get("filtered")),
        "band_styles": band_styles(),
        "cases": cases_table(cases, href),
        "errors": errors,
        "function_errors": function_errors,
        "functions": functions_tables(suite, cases),
        "junit": JUNIT,
    }


# --- a case's page --------------------------------------------------------------------------------------

PARAM_LABELS = {
    "ego_kmh": "test speed (ego) [km/h]",
    "overlap_pct": "overlap [%]",
    "target_kmh": "target speed [km/h]",
    "lead_kmh": "lead speed (it cuts out) [km/h]",
    "relative_kmh": "relative test speed [km/h]",
    "start_gap_m": "gap at the start [m]",
    "headway_m": "headway [m]",
    "deceleration": "target deceleration [m/s²]",
    "brake_at_s": "target brakes at [s]",
    "lane_change_ttc_s": "lane change at TTC [s]",
}
MEASURED = (
    ("impact", "impact"),
    ("impact_speed_kmh", "impact speed (relative) [km/h]"),
    ("start_speed_kmh", "ego speed at the start [km/h]"),
    ("end_speed_kmh", "ego speed at impact or end [km/h]"),
    ("speed_reduction_kmh", "speed reduction [km/h]"),
    ("min_ttc_s", "min TTC [s]"),
    ("closest_gap_m", "closest true gap (target in the ego's lane) [m]"),
    ("fcw_s", "FCW onset [s]"),
    ("fcw_ttc_s", "TTC at FCW onset [s]"),
    ("aeb_s", "AEB onset [s]"),
    ("aeb_ttc_s", "TTC at AEB onset [s]"),
    ("first_detection_s", "first detection of the target [s]"),
    ("first_detection_m", "true distance at first detection [m]"),
    ("end_s", "end of the case [s]"),
    ("limit_kmh", "UN R152 maximum impact speed [km/h]"),
)
TOLERANCE_LABELS = {
    "ego_kmh": "ego speed [km/h]",
    "target_kmh": "target speed [km/h]",
    "headway_m": "headway when the target brakes [m]",
}


def _range(pair) -> str:
    return " – ".join(_g(float(v)) for v in pair) if isinstance(pair, list | tuple) else _g(pair)


def tolerances_table(tolerances: dict) -> Table:
    """Each protocol tolerance: what the run held before the function acted (min – max), its limits, held."""
    rows = [
        [
            TOLERANCE_LABELS.get(k, k),
            _range(t["value"]),
            _range(t["limits"]),
            verdict("passed" if t["held"] else "failed"),
        ]
        for k, t in tolerances.items()
    ]
    caption = "Over the frames before the function first acted (and, for a braking target, before it braked)."
    return Table(
        name="tolerances", header=("tolerance", "measured (min – max)", "limits", "held"), rows=rows, caption=caption
    )


def _suite_link(folder: Path) -> str | None:
    """'../../report.html' for a case folder DIR/runs/KEY/ of a suite run (its page is the suite's)."""
    parent = folder.resolve().parent
    manifest = read_manifest(parent.parent) if parent.name == "runs" else None
    return f"../../{REPORT}" if manifest is not None and manifest.get("command") == SUITE_COMMAND else None


def protocol_case_page(folder: Path) -> tuple[str, dict]:
    """One case of a suite under one perception condition: its measured values, tolerances, plots and the
    detection timeline (drawn from trace.jsonl as ``detection_timeline.png`` beside it)."""
    path = folder / "summary.json"
    summary = read_json(path, "name", "family", "params", "perception", "band", "points", "passed")
    params = require(summary["params"], f"{path} params")
    trace_path = folder / "trace.jsonl"
    trace = [require(r, trace_path, "t", "closed_loop") for r in read_jsonl(trace_path)]
    target = target_of(params)
    frames = frames_of(trace, target)
    plot = figures(folder, {"closed_loop.png": "Closed loop: speeds, true and estimated gap, and the queue"})
    plot_timeline(frames, folder / TIMELINE_PNG)
    timeline = (
        f"Detection timeline: the true gap to the target ({target}), the estimated gap, and each result as it arrived"
    )
    values = {**summary, "closest_gap_m": closest_gap_m(frames)}
    measured = [[label, _g(values[k])] for k, label in MEASURED if k in values]
    run = summary.get("summary") or {}
    config, scenario = run.get("config") or {}, run.get("scenario") or {}
    seed = config.get("seed")
    undecided = summary.get("outcome") == UNDECIDED
    reason = function_reason(summary)
    band = FUNCTION_ERROR_BAND if reason is not None else UNDECIDED if undecided else summary["band"]
    impact = f"impact at {_g(summary.get('impact_speed_kmh'))} km/h" if summary.get("impact") else "no impact"
    if undecided:
        impact = f"its time ran out at {_g(summary.get('end_s'))} s before the outcome"
    if reason is not None:
        impact = reason
    result = "passed" if summary["passed"] else "not passed"
    return "suite_case.html.j2", {
        "title": f"suite case · {summary['name']} · "
        + ("" if summary.get("function") in (None, DEFAULT_FUNCTION) else f"{summary['function']} · ")
        + summary["perception"]
        + ("" if seed is None else f" seed {seed}"),
        "scenario": summary["name"],
        "suite_link": _suite_link(folder),
        "banner": {
            "css": band_css(band),
            "text": f"{_label(band)}: {impact} · points {_g(summary['points'])} · {result}",
        },
        "band_styles": band_styles(),
        "case": key_values(
            "case",
            {
                "family": summary["family"],
                "protocol cell": summary.get("cell"),
                "function": function_of(summary),
                "perception": summary["perception"],
                "target (scored against)": target,
                **{PARAM_LABELS.get(k, k): _g(v) for k, v in params.items()},
            },
            ("field", "value"),
        ),
        "measured": Table(name="measured", header=("measured", "value"), rows=measured),
        "tolerances": tolerances_table(summary.get("tolerances") or {}),
        "figures": [*figures(folder, {TIMELINE_PNG: timeline}), *plot],
        "settings": settings_table({k: v for k, v in config.items() if k != "function"}, scenario),
        "function": function_table(config.get("function")),
    }
