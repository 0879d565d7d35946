"""How each protocol scores a case, and the totals per perception condition.

- ``ncap_band`` (Euro NCAP AEB Car-to-Car): the relative impact speed [km/h] gives the colour band,
  green (no impact), yellow (under 10), orange (10 to under 20), brown (20 to under 30) or red (30
  and over), and its points 1, 0.75, 0.5, 0.25 or 0; only green passes.
- ``acc`` (Euro NCAP Vehicle Assistance, ACC): full points (1) when the speed reduction exceeds the
  relative test speed less 2 km/h without an impact, half (0.5) when it exceeds 15 km/h, else 0; the
  band as above; only full points without an impact pass. A cut-out is judged against the lead's speed
  (the relative speed is the lead's, the target stands).
- ``r152`` (UN R152, M1): pass (1) when the impact speed stays within the regulation's maximum for
  the relative test speed (0 up to 40 km/h: no impact; 10 at 42; 15 at 45; 25 at 50; 30 at 55; 35 at
  60, linear in between), else fail (0). Above 40 km/h the regulation itself accepts an impact under
  that maximum: such a case passes ``mitigated`` (``outcome``), never ``avoided``.

A verdict is earned: a case whose outcome was not reached (``end`` ``time limit``: no impact, and the ego
still faster than the target when the case's time ran out) is ``undecided``, no band, 0 points, failed.
Every verdict carries its ``outcome``: ``avoided``, ``mitigated`` (an impact the rule accepts),
``impact`` or ``undecided``.
"""

from __future__ import annotations

import numpy as np

BANDS = (("green", 1.0), ("yellow", 0.75), ("orange", 0.5), ("brown", 0.25), ("red", 0.0))
R152_LIMITS = ((40.0, 0.0), (42.0, 10.0), (45.0, 15.0), (50.0, 25.0), (55.0, 30.0), (60.0, 35.0))  # km/h


def band(impact_speed_kmh: float | None) -> str:
    """Euro NCAP's colour band for a relative impact speed [km/h]; None: no impact, green (an impact at
    0 km/h relative is still an impact: yellow)."""
    if impact_speed_kmh is None:
        return "green"
    return BANDS[1 + min(3, int(impact_speed_kmh // 10))][0]


def band_points(name: str) -> float:
    """The points of a Euro NCAP colour band (green 1 ... red 0)."""
    return dict(BANDS)[name]


def r152_limit(relative_kmh: float) -> float:
    """UN R152's maximum impact speed [km/h] for a relative test speed [km/h] (0 up to 40)."""
    speeds, limits = zip(*R152_LIMITS)
    if relative_kmh > speeds[-1] + 1e-9:
        raise ValueError(f"UN R152 gives no limit above {speeds[-1]:g} km/h relative, got {relative_kmh:g}")
    return float(np.interp(relative_kmh, speeds, limits, left=0.0))


ENDS = ("impact", "decided", "time limit")  # how a case ended (protocols/measure.py)
UNDECIDED = "undecided"
FUNCTION_ERROR = "function error"  # the function under test raised or answered out of contract: failed, 0 points


def score(
    scoring: str,
    relative_kmh: float,
    impact_speed_kmh: float | None,
    *,
    speed_reduction_kmh: float,
    end: str,
) -> dict:
    """``band``, ``points``, ``passed`` and ``outcome`` of one case under its family's ``scoring`` rule;
    ``end``: how the case ended (``ENDS``; an impact speed given means ``impact``)."""
    if scoring not in ("ncap_band", "acc", "r152"):
        raise ValueError(f"scoring: unknown rule {scoring!r}")
    if end not in ENDS or (end == "impact") != (impact_speed_kmh is not None):
        raise ValueError(f"end: {end!r} does not fit an impact speed of {impact_speed_kmh}")
    if end == "time limit":
        return {"band": None, "points": 0.0, "passed": False, "outcome": UNDECIDED}
    impact = impact_speed_kmh is not None
    colour = band(impact_speed_kmh)
    if scoring == "ncap_band":
        points = band_points(colour)
        return {"band": colour, "points": points, "passed": not impact, "outcome": _outcome(impact, False)}
    if scoring == "acc":
        reduced = 1.0 if speed_reduction_kmh > relative_kmh - 2.0 else 0.5 if speed_reduction_kmh > 15.0 else 0.0
        points = min(reduced, 0.5) if impact else reduced
        return {
            "band": colour,
            "points": points,
            "passed": not impact and points == 1.0,
            "outcome": _outcome(impact, False),
        }
    limit = r152_limit(relative_kmh)
    passed = not impact or (limit > 0 and impact_speed_kmh <= limit + 1e-9)
    verdict = {"band": colour, "points": 1.0 if passed else 0.0, "passed": passed, "limit_kmh": limit}
    return {**verdict, "outcome": _outcome(impact, passed)}


def _outcome(impact: bool, accepted: bool) -> str:
    return "mitigated" if impact and accepted else "impact" if impact else "avoided"


def totals(cases: list[dict]) -> list[dict]:
    """Per function x perception condition (in order of appearance; a case without ``function``, from a
    suite.json whose cases name none, is the reference's): each family's and the suite's points, maximum,
    share and passes (cases that raised count 0 points and are listed as errors, cases whose function failed
    as function errors)."""
    out = []
    for function, perception in dict.fromkeys((c.get("function") or "reference", c["perception"]) for c in cases):
        mine = [c for c in cases if (c.get("function") or "reference", c["perception"]) == (function, perception)]
        families = {}
        for family in dict.fromkeys(c["family"] for c in mine):
            families[family] = _sum([c for c in mine if c["family"] == family])
        out.append({"function": function, "perception": perception, "families": families, "suite": _sum(mine)})
    return out


def _sum(cases: list[dict]) -> dict:
    points = sum(c["points"] or 0.0 for c in cases)
    return {
        "cases": len(cases),
        "points": round(points, 3),
        "share": round(points / len(cases), 4) if cases else None,
        "passed": sum(1 for c in cases if c["passed"]),
        "errors": sum(1 for c in cases if c.get("error")),
        "function_errors": sum(1 for c in cases if c.get("outcome") == FUNCTION_ERROR),
        "undecided": sum(1 for c in cases if c.get("outcome") == UNDECIDED),
        "bands": {name: sum(1 for c in cases if c["band"] == name) for name, _ in BANDS},
    }
