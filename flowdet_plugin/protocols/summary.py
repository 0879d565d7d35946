"""A suite run in text (suite.md, the command's output): the totals per function x perception condition, what did
not pass, and each family's grid (from suite.json's data).

Where more than one function ran, a ``function`` column comes first (totals, what did not pass) and each grid's
columns are FUNCTION / PERCEPTION; with one, no function column (the settings line names it).
"""

from __future__ import annotations

from flowdet_plugin.export.report import markdown_table
from flowdet_plugin.protocols.results import DEFAULT_FUNCTION, function_of, function_reason, functions_of, settings
from flowdet_plugin.protocols.scoring import FUNCTION_ERROR, UNDECIDED

BAND_MARK = {
    "green": "G",
    "yellow": "Y",
    "orange": "O",
    "brown": "B",
    "red": "R",
    UNDECIDED: "U",
    FUNCTION_ERROR: "F",
    None: "!",
}


def _many_functions(data: dict) -> bool:
    """Whether more than one function ran (then the tables name each case's)."""
    named = {t.get("function") or DEFAULT_FUNCTION for t in data.get("totals") or []}
    return len(named) > 1 or len(functions_of(data.get("cases") or [])) > 1


def totals_table(data: dict) -> str:
    """Per function x perception condition: each family's points / cases and the suite's, with passes (the
    suite's column says "filtered" when not every case of the suite ran; a function column where more than one
    function ran, a function errors column where a function failed)."""
    families = list(dict.fromkeys(f for t in data["totals"] for f in t["families"]))
    many = _many_functions(data)
    failed = any(t["suite"].get("function_errors") for t in data["totals"])
    rows = []
    for t in data["totals"]:
        cells = [
            f"{t['families'][f]['points']:g} / {t['families'][f]['cases']}" if f in t["families"] else "-"
            for f in families
        ]
        s = t["suite"]
        first = [t.get("function") or DEFAULT_FUNCTION] if many else []
        row = [*first, t["perception"], *cells, f"{s['points']:g} / {s['cases']} ({100 * s['share']:.0f} %)"]
        rows.append([*row, s["passed"], *([s.get("function_errors", 0)] if failed else [])])
    suite = "suite points (filtered)" if data["suite"].get("filtered") else "suite points"
    header = [*(["function"] if many else []), "perception", *families, suite, "passed"]
    return markdown_table([*header, *(["function errors"] if failed else [])], rows)


def settings_line(suite: dict) -> str:
    """The options every run shared and the selection, in one line (``results.settings``), and the suite file."""
    where = suite.get("file") or "shipped"
    shared = ", ".join(f"{flag} {value}" for flag, value in settings(suite).items())
    return f"Settings: {shared}; suite file {where} (sha256 {str(suite.get('sha256'))[:12]})."


def family_grid(data: dict, family: str, seed=None) -> str:
    """One family as the protocols draw it, every function x perception condition side by side: a row per
    test speed (or per case, where the cases differ by more than speed and overlap: a braking target's headway
    and deceleration, cut-ins), a column per condition (FUNCTION / CONDITION where more than one function ran);
    a cell holds each overlap's band letter, in the order of the header, with the relative impact speed [km/h]
    where there was one."""
    mine = [c for c in data["cases"] if c["family"] == family and c["seed"] == seed and "params" in c]
    columns = list(dict.fromkeys((function_of(c), c["perception"]) for c in mine))
    overlaps = sorted({c["params"]["overlap_pct"] for c in mine})
    names = list(dict.fromkeys(c["name"] for c in mine))
    by_speed = len({(c["params"]["ego_kmh"], c["params"]["overlap_pct"]) for c in mine}) == len(names)
    rows = []
    for key in sorted({c["params"]["ego_kmh"] for c in mine}) if by_speed else names:
        row = [f"{key:g}" if by_speed else key]
        for column in columns:
            hits = [
                c
                for c in mine
                if (function_of(c), c["perception"]) == column
                and (c["params"]["ego_kmh"] if by_speed else c["name"]) == key
            ]
            hits.sort(key=lambda c: c["params"]["overlap_pct"])
            row.append(" ".join(_mark(c) for c in hits))
        rows.append(row)
    first = "ego km/h" if by_speed else "case"
    order = " / ".join(f"{o:g} %" for o in overlaps)
    many = _many_functions(data)
    named = [f"{f} / {p}" if many else p for f, p in columns]
    return markdown_table([f"{first} (overlap {order})" if len(overlaps) > 1 else first, *named], rows)


def _row_key(case: dict, by_speed: bool):
    return case["params"]["ego_kmh"] if by_speed else case["name"]


def _mark(case: dict) -> str:
    if case.get("outcome") == FUNCTION_ERROR:
        return BAND_MARK[FUNCTION_ERROR]  # no verdict of the case: its function failed
    mark = BAND_MARK[UNDECIDED if case.get("outcome") == UNDECIDED else case["band"]]
    impact = case.get("impact_speed_kmh") if case.get("impact") else None
    return f"{mark}{round(impact, 1):g}" if impact else mark


def not_passed_table(data: dict) -> str:
    """Every case that did not pass, under the policies (not the fixed conditions): its function (where more than
    one ran), band, impact speed [km/h], minimum TTC [s], first detection [m] and what failed first."""
    fixed = ("ground_truth", "none")
    many = _many_functions(data)
    rows = [
        [
            c["name"],
            *([function_of(c)] if many else []),
            c["perception"],
            c["band"] or c.get("outcome") or "error",
            _blank(c.get("impact_speed_kmh")),
            _blank(c.get("min_ttc_s")),
            _blank(c.get("first_detection_m")),
            c.get("failed_first") or "-",
        ]
        for c in data["cases"]
        if not c["passed"] and c["perception"] not in fixed
    ]
    if not rows:
        ran = any(c["perception"] not in fixed for c in data["cases"])
        if not ran:
            return "No policy or delayed condition ran (ground_truth and none: see the grids)."
        return "Every case passed under every policy and delayed condition that ran."
    headers = ["case", *(["function"] if many else []), "perception", "band", "impact [km/h]", "min TTC [s]"]
    return markdown_table([*headers, "first detection [m]", "failed first"], rows)


def function_errors_list(data: dict) -> str | None:
    """Every case whose function failed (under any condition), with its reason; None when there is none."""
    failed = [c for c in data["cases"] if function_reason(c) is not None]
    if not failed:
        return None
    lines = []
    for c in failed:
        seed = "" if c.get("seed") is None else f", seed {c['seed']}"
        lines.append(f"- {c['name']} ({function_of(c)}, {c['perception']}{seed}): {function_reason(c)}")
    return "\n".join(lines)


def _blank(value) -> str:
    return "-" if value is None else f"{value:g}"


def suite_markdown(data: dict) -> str:
    """suite.md: the totals, what did not pass (and why each function error), and each family's grid per
    function x perception condition."""
    suite = data["suite"]
    lines = [f"# {suite['name']}", "", suite["protocol"], "", settings_line(suite), "", totals_table(data)]
    lines += ["", "## Not passed", "", not_passed_table(data), ""]
    errors = function_errors_list(data)
    if errors:
        said = "The function under test raised or answered out of contract:"
        lines += ["## Function errors", "", said, "", errors, ""]
    lines += ["## Grids", "", GRID_LEGEND, "", *([FUNCTION_ERROR_LEGEND, ""] if errors else [])]
    for seed in dict.fromkeys(c["seed"] for c in data["cases"]):
        for family in dict.fromkeys(c["family"] for c in data["cases"]):
            where = "" if seed is None else f", seed {seed}"
            lines += [f"### {family}{where}", "", family_grid(data, family, seed), ""]
    return "\n".join(lines)


GRID_LEGEND = (
    "Cells: G green (no impact), Y yellow (impact under 10 km/h), O orange (10-20), B brown (20-30), R red (30 "
    "and over), U undecided (its time ran out before the outcome), ! an error; the number after a letter is the "
    "relative impact speed [km/h]."
)
FUNCTION_ERROR_LEGEND = (
    "F: a function error (the function under test raised or answered out of contract; failed, 0 points; its "
    "reason under Function errors)."
)
