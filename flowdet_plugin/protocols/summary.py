"""A suite run in text: the totals per perception condition and each family's grid (suite.json's data)."""

from __future__ import annotations

from flowdet_plugin.export.report import markdown_table

BAND_MARK = {"green": "G", "yellow": "Y", "orange": "O", "brown": "B", "red": "R", None: "!"}


def totals_table(data: dict) -> str:
    """Per perception condition: each family's points / cases and the suite's, with passes."""
    families = list(dict.fromkeys(f for t in data["totals"] for f in t["families"]))
    rows = []
    for t in data["totals"]:
        cells = [
            f"{t['families'][f]['points']:g} / {t['families'][f]['cases']}" if f in t["families"] else "-"
            for f in families
        ]
        s = t["suite"]
        rows.append(
            [t["perception"], *cells, f"{s['points']:g} / {s['cases']} ({100 * s['share']:.0f} %)", s["passed"]]
        )
    return markdown_table(["perception", *families, "suite points", "passed"], rows)


def grid_table(data: dict, family: str, perception: str, seed=None) -> str:
    """One family under one condition as the protocols draw it: test speed (rows) x overlap (columns),
    each cell its band's letter (G Y O B R; ! an error) and the impact speed [km/h] where there was one."""
    mine = [c for c in data["cases"] if c["family"] == family and c["perception"] == perception and c["seed"] == seed]
    overlaps = sorted({c["params"]["overlap_pct"] for c in mine if "params" in c})
    speeds = sorted({c["params"]["ego_kmh"] for c in mine if "params" in c})
    rows = []
    for v in speeds:
        row = [f"{v:g}"]
        for o in overlaps:
            hit = [c for c in mine if c["params"]["ego_kmh"] == v and c["params"]["overlap_pct"] == o]
            row.append(", ".join(_mark(c) for c in hit) or "")
        rows.append(row)
    return markdown_table(["ego km/h", *(f"{o:g} %" for o in overlaps)], rows)


def _mark(case: dict) -> str:
    mark = BAND_MARK[case["band"]]
    return f"{mark} {case['impact_speed_kmh']:g}" if case.get("impact") and case["impact_speed_kmh"] else mark
