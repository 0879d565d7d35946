"""A suite's families as the protocols draw them: test speed [km/h] (rows) x overlap [%] (columns), a cell per
case coloured by its Euro NCAP band; one grid per function x perception condition (and seed), a row of grids
per function (``by_function``).

A family whose cases differ by more than the grid's two parameters (CCRb's headway and deceleration,
cut-in and cut-out cases, whose other car's speed and lane-change TTC go with each test speed) is
drawn as one cell per case, labelled by its name. Plain data from suite.json's ``cases``; the
template only lays it out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from flowdet_plugin.protocols.results import function_of, function_reason, functions_of
from flowdet_plugin.protocols.scoring import UNDECIDED

BANDS = ("green", "yellow", "orange", "brown", "red")
BAND_COLOURS = {  # Euro NCAP's grid colours; an error (no band) grey
    "green": "#00a651",
    "yellow": "#ffde00",
    "orange": "#f7941d",
    "brown": "#8c5b2e",
    "red": "#e2231a",
    "undecided": "#5b6b8c",
    "function_error": "#7b2d8e",
    "error": "#9e9e9e",
}
FUNCTION_ERROR_BAND = "function_error"  # a function error's cell: its own look, 'F', its reason in the title
BAND_TEXT = {"yellow": "#1d232a", "orange": "#1d232a"}  # dark text on the light bands, white on the rest
BAND_MEANING = {
    "green": "no impact",
    "yellow": "impact under 10 km/h",
    "orange": "impact 10 to under 20 km/h",
    "brown": "impact 20 to under 30 km/h",
    "red": "impact 30 km/h and over",
    "undecided": "the case's time ran out before its outcome (failed, 0 points)",
    FUNCTION_ERROR_BAND: "the function under test raised or answered out of contract (failed, 0 points)",
    None: "the run raised an error (no result)",
}
BAND_MARKS = {UNDECIDED: "?", FUNCTION_ERROR_BAND: "F", None: "!"}  # a cell's text where it has no impact speed
AXES = ("ego_kmh", "overlap_pct")
# besides the axes, all that a grid's case may have: what follows from its test speed, and the target's speed
# (one for the family); a braking target's headway and deceleration, a lane change, a lead that cuts out, do not
GRID_PARAMS = (*AXES, "start_gap_m", "relative_kmh", "target_kmh")


@dataclass(frozen=True, kw_only=True)
class GridCell:
    """One case in a grid: its ``text`` (the impact speed [km/h], '!' for an error, '' otherwise), CSS class
    by band, a link (``href``, relative to the suite page; None when the case has no page) and a ``title``
    that says it all in words."""

    name: str
    key: str
    band: str | None
    text: str
    css: str
    href: str | None
    title: str


@dataclass(frozen=True, kw_only=True)
class Grid:
    """One family under one function and perception condition (and seed). As a grid: ``columns`` (overlap
    headers) and ``rows`` (test-speed label, one cell or None per column); else ``cells``, one a case.
    ``function``: the function's label, None where it was the only one that ran (then nothing names it)."""

    family: str
    perception: str
    seed: int | None
    function: str | None = None
    columns: tuple[str, ...] = ()
    rows: tuple[tuple[str, tuple[GridCell | None, ...]], ...] = ()
    cells: tuple[GridCell, ...] = ()

    @property
    def label(self) -> str:
        """The grid's caption: its perception condition (and seed); the row of grids names the function."""
        return self.perception + ("" if self.seed is None else f", seed {self.seed}")

    @property
    def name(self) -> str:
        """The grid's ``data-grid`` in the page: FAMILY[PERCEPTION] (with ',function=F' where more than one
        function ran, and ',seed=S')."""
        function = "" if self.function is None else f",function={self.function}"
        return f"{self.family}[{self.perception}{function}" + ("" if self.seed is None else f",seed={self.seed}") + "]"


def band_styles() -> list[tuple[str, str, str]]:
    """(band, background, text colour) for the pages' CSS: ``.band-BAND``."""
    return [(b, colour, BAND_TEXT.get(b, "#ffffff")) for b, colour in BAND_COLOURS.items()]


def band_css(band: str | None) -> str:
    """The CSS classes of a cell in ``band`` (``band-error`` for a case that did not run)."""
    return f"band band-{band}" if band else "band band-error"


def _g(value) -> str:
    """A speed [km/h] or overlap [%] as text: 12.5, 40 (a value that is not a number as it is)."""
    return f"{value:g}" if isinstance(value, int | float) and not isinstance(value, bool) else str(value)


def cell_of(case: dict, href: str | None, *, named: bool = False) -> GridCell:
    """A case's grid cell: the impact speed where it hit, '?' where it was undecided, 'F' where its function
    failed, '!' where it raised (``named``: its title names the function)."""
    where = f"{case['name']} under {case['perception']}" + (f" with {function_of(case)}" if named else "")
    band, text, title = _look(case, where)
    return GridCell(
        name=case["name"], key=case["key"], band=band, text=text, css=band_css(band), href=href, title=title
    )


def _look(case: dict, where: str) -> tuple[str | None, str, str]:
    """(band, text, title) of a case's cell."""
    if case.get("error"):
        first = case["error"].strip().splitlines()[0] if case["error"].strip() else "error"
        return None, BAND_MARKS[None], f"{where}: error: {first}"
    reason = function_reason(case)
    if reason is not None:
        return FUNCTION_ERROR_BAND, BAND_MARKS[FUNCTION_ERROR_BAND], f"{where}: function error: {reason}; not passed"
    if case.get("outcome") == UNDECIDED:
        return (
            UNDECIDED,
            BAND_MARKS[UNDECIDED],
            f"{where}: undecided: its time ran out at {_g(case.get('end_s'))} s before the outcome; not passed",
        )
    impact = case.get("impact") and case.get("impact_speed_kmh") is not None
    text = _g(case["impact_speed_kmh"]) if impact else ""
    words = [f"{where}: {case['band']}", f"impact at {text} km/h" if impact else "no impact"]
    words.append(f"{_g(case['points'])} points, {'passed' if case['passed'] else 'not passed'}")
    if case.get("failed_first"):
        words.append(f"failed first: {case['failed_first']}")
    return case["band"], text, "; ".join(words)


def _params_by_name(cases: list[dict]) -> dict[str, dict]:
    """Each case name's grid parameters, from any of its records that has them (an error record has none)."""
    out: dict[str, dict] = {}
    for c in cases:
        if c.get("params") is not None:
            out.setdefault(c["name"], c["params"])
    return out


def drawn_as_grid(cases: list[dict], params: dict[str, dict]) -> bool:
    """Whether a family's cases are a test speed x overlap grid: every case's parameters known and within
    ``GRID_PARAMS``, one target speed, and one case per (test speed, overlap)."""
    if any(c["name"] not in params for c in cases):
        return False
    names = list(dict.fromkeys(c["name"] for c in cases))
    if any(set(params[n]) - set(GRID_PARAMS) or any(a not in params[n] for a in AXES) for n in names):
        return False
    cells = {tuple(params[n][a] for a in AXES) for n in names}
    return len(cells) == len(names) and len({params[n].get("target_kmh") for n in names}) == 1


def family_grids(cases: list[dict], href: Callable[[dict], str | None]) -> dict[str, list[Grid]]:
    """Per family (in suite order), one ``Grid`` per function, perception condition and seed (in that order:
    each function's grids together)."""
    params = _params_by_name(cases)
    named = len(functions_of(cases)) > 1
    out: dict[str, list[Grid]] = {}
    for family in dict.fromkeys(c["family"] for c in cases):
        mine = [c for c in cases if c["family"] == family]
        as_grid = drawn_as_grid(mine, params)
        speeds = sorted({params[c["name"]]["ego_kmh"] for c in mine}) if as_grid else []
        overlaps = sorted({params[c["name"]]["overlap_pct"] for c in mine}) if as_grid else []
        grids = []
        for function in functions_of(mine):
            ours = [c for c in mine if function_of(c) == function]
            for perception, seed in dict.fromkeys((c["perception"], c["seed"]) for c in ours):
                these = [c for c in ours if (c["perception"], c["seed"]) == (perception, seed)]
                empty = Grid(family=family, perception=perception, seed=seed, function=function if named else None)
                if as_grid:
                    grids.append(_grid(empty, these, params, speeds, overlaps, href, named=named))
                else:
                    cells = tuple(cell_of(c, href(c), named=named) for c in these)
                    grids.append(replace(empty, cells=cells))
        out[family] = grids
    return out


def by_function(grids: list[Grid]) -> list[tuple[str | None, list[Grid]]]:
    """A family's grids as rows, one per function (in order; the function None where only one ran)."""
    rows: dict[str | None, list[Grid]] = {}
    for g in grids:
        rows.setdefault(g.function, []).append(g)
    return list(rows.items())


def _grid(empty: Grid, cases: list[dict], params: dict, speeds: list, overlaps: list, href, *, named: bool) -> Grid:
    """``empty``'s rows by test speed [km/h], columns by overlap [%], over the family's whole grid (a case
    not run under this condition is an empty cell); a row label names its protocol cell (AEB / FCW)
    where the family has both."""
    at = {(params[c["name"]]["ego_kmh"], params[c["name"]]["overlap_pct"]): c for c in cases}
    kinds = {c.get("cell") for c in cases if c.get("cell")}
    rows = []
    for v in speeds:
        kind = next((c["cell"] for (s, _), c in at.items() if s == v and c.get("cell")), None)
        label = _g(v) + (f" ({kind})" if kind and len(kinds) > 1 else "")
        cells = tuple(cell_of(at[v, o], href(at[v, o]), named=named) if (v, o) in at else None for o in overlaps)
        rows.append((label, cells))
    return replace(empty, columns=tuple(f"{_g(o)} %" for o in overlaps), rows=tuple(rows))
