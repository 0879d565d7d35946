"""The cases of one family: each test speed x overlap (x headway x deceleration) as a ScenarioSpec.

Every case is an empty road (no other traffic, as on a test track) with the ego in the suite's lane
at the test speed and its set speed held; the target starts where its family says
(``protocols/suite.py``'s module docstring). Speeds in km/h as the protocols give them, converted
to m/s for the scenario.
"""

from __future__ import annotations

from pydantic import ValidationError

from flowdet_plugin.protocols.suite import EGO_WIDTH, KMH, FamilySpec, ProtocolCase, SuiteError, SuiteSpec
from scenarios.spec import ScenarioSpec

STOP_DECELERATION = 4.0  # [m/s^2] a case lasts long enough to stop from its test speed at this
RUN_OUT_S = 3.0  # [s] more after that
CUT_OUT_RUN_IN_S = 3.0  # [s] the ego follows the lead this long before the lead's trigger can come
LEAD_LENGTH = 5.0  # [m] a car's length, between the ego's gap to the lead and the lead's to the parked car


def expand(suite: SuiteSpec) -> list[ProtocolCase]:
    """Every case of ``suite``, in the order of its families and grids; a ``SuiteError`` naming the suite,
    family and case whose scenario is invalid (e.g. a start gap beyond 200 m)."""
    try:
        cases = [case for fam in suite.families for case in family_cases(suite, fam)]
    except SuiteError as err:
        raise SuiteError(f"suite {suite.name}: {err}") from None
    names = [c.name for c in cases]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise SuiteError(f"suite {suite.name}: case names repeat ({', '.join(repeated)}); list each grid value once")
    return cases


def family_cases(suite: SuiteSpec, fam: FamilySpec) -> list[ProtocolCase]:
    """Every case of ``fam``, test speed by test speed, overlap by overlap."""
    build = {"stationary": _closing, "moving": _closing, "braking": _braking, "cut_in": _cut_in, "cut_out": _cut_out}
    return [
        case
        for i, ego in enumerate(fam.ego_kmh)
        for overlap in fam.overlaps_pct
        for case in build[fam.kind](suite, fam, i, ego, overlap)
    ]


def _fmt(value: float) -> str:
    return f"{value:g}"


def _overlap_tag(fam: FamilySpec, overlap: float) -> str:
    """``_o75``; left out of the names of a family with one overlap whose grid is not by overlap."""
    single = len(fam.overlaps_pct) == 1 and fam.kind in ("braking", "cut_in", "cut_out")
    return "" if single else f"_o{_fmt(overlap)}"


def _offset(overlap: float) -> float:
    """The target's offset to the ego's left [m] for an overlap [%] of the ego's width."""
    return round((1 - overlap / 100) * EGO_WIDTH, 4)


def _duration(suite: SuiteSpec, fam: FamilySpec, before_s: float, speed_kmh: float) -> float:
    """[s] ``before_s`` of approach, time to stop from ``speed_kmh`` at STOP_DECELERATION, and the run-out;
    for an ACC family the suite's ``max_duration_s`` (an ACC slows down gently: its case ends when decided)."""
    if fam.scoring == "acc":
        return suite.max_duration_s
    return min(suite.max_duration_s, before_s + speed_kmh * KMH / STOP_DECELERATION + RUN_OUT_S)


def _base(suite: SuiteSpec, name: str, ego_kmh: float, duration: float, set_kmh: float | None = None) -> dict:
    """The fields every case shares: the road, the ego at ``ego_kmh`` holding ``set_kmh`` (default: the same)."""
    return {
        "name": name,
        "description": f"{suite.name}: {name}",
        "env_id": "highway-v0",
        "road": {"lanes_count": suite.lanes_count, "vehicles_count": 0},
        "traffic": {"recycle": False},
        "ego": {
            "lane_id": suite.ego_lane,
            "initial_speed": ego_kmh * KMH,
            "profile": [{"speed": (set_kmh or ego_kmh) * KMH, "duration": duration}],
            "loop": False,
            "max_acceleration": 3.0,
            "max_deceleration": 10.0,
        },
        "camera": suite.camera.model_dump(),
        "sensor": suite.sensor.model_dump(),
        "duration": duration,
        "seed": suite.seed,
    }


def _vehicle(gap: float, speed_kmh: float, *, offset: float = 0.0, lane: int = 0, **extra) -> dict:
    """A scripted vehicle ``gap`` [m] ahead at ``speed_kmh``, holding it unless ``profile`` says otherwise."""
    profile = extra.pop("profile", [{"speed": speed_kmh * KMH, "duration": 1000.0}])
    return {
        "gap": gap,
        "lane": lane,
        "lateral_offset": offset,
        "initial_speed": speed_kmh * KMH,
        "profile": profile,
        "max_deceleration": extra.pop("max_deceleration", 10.0),
        "max_acceleration": 3.0,
        **extra,
    }


def _cell(fam: FamilySpec, ego_kmh: float) -> str:
    if fam.scoring == "acc":
        return "ACC"
    if fam.scoring == "r152":
        return "R152"
    return "FCW" if fam.fcw_from_kmh is not None and ego_kmh >= fam.fcw_from_kmh else "AEB"


def _case(
    fam: FamilySpec, ego: float, name: str, params: dict, target: str, spec: dict, *, event_s: float, **more
) -> ProtocolCase:
    """The case, refused when its scenario is invalid or its ``duration`` ends before ``event_s`` [s], the
    first moment its outcome can be reached (the impact with the ego holding its speed): such a case
    could only ever be cut by its time limit."""
    relative = more.pop("relative_kmh", ego - params["target_kmh"])
    if spec["duration"] < event_s:
        raise SuiteError(
            f"family {fam.name}, case {name}: it lasts {spec['duration']:g} s (max_duration_s) but its outcome can "
            f"come first at {event_s:.3g} s (an impact with the ego holding its speed); raise max_duration_s"
        )
    try:
        scenario = ScenarioSpec.model_validate(spec)
    except ValidationError as err:
        where = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in err.errors())
        raise SuiteError(f"family {fam.name}, case {name}: its scenario is invalid ({where})") from None
    return ProtocolCase(
        name=name,
        family=fam.name,
        kind=fam.kind,
        scoring=fam.scoring,
        cell=_cell(fam, ego),
        params={**params, "relative_kmh": round(relative, 4), **more},
        target=target,
        scenario=scenario,
    )


def _closing(suite: SuiteSpec, fam: FamilySpec, i: int, ego: float, overlap: float) -> list[ProtocolCase]:
    """CCRs / CCRm: the target straight ahead at its speed, ``start_ttc_s`` of closing away."""
    gap = round((ego - fam.target_kmh) * KMH * fam.start_ttc_s, 3)
    name = f"{fam.name}_{_fmt(ego)}kmh{_overlap_tag(fam, overlap)}"
    spec = {
        **_base(suite, name, ego, _duration(suite, fam, fam.start_ttc_s, ego)),
        "lead": _vehicle(gap, fam.target_kmh, offset=_offset(overlap)),
    }
    params = {"ego_kmh": ego, "overlap_pct": overlap, "target_kmh": fam.target_kmh, "start_gap_m": gap}
    return [_case(fam, ego, name, params, "lead", spec, event_s=fam.start_ttc_s)]


def _braking_impact_s(steady_s: float, speed: float, gap: float, decel: float) -> float:
    """[s] when an ego holding ``speed`` [m/s] hits a target ``gap`` [m] ahead at the same speed that brakes at
    ``decel`` [m/s^2] to a stop after ``steady_s``."""
    stopping = speed**2 / (2 * decel)  # [m] the target's braking distance
    if gap <= stopping:
        return steady_s + (2 * gap / decel) ** 0.5
    return steady_s + speed / decel + (gap - stopping) / speed


def _braking(suite: SuiteSpec, fam: FamilySpec, i: int, ego: float, overlap: float) -> list[ProtocolCase]:
    """CCRb: both at the test speed, a headway apart; after ``steady_s`` the target brakes to a stop (the
    relative speed that counts is then the test speed)."""
    out = []
    for gap in fam.headway_m or (round(fam.time_headway_s * ego * KMH, 3),):
        for decel in fam.deceleration:
            duration = (
                suite.max_duration_s
                if fam.scoring == "acc"
                else min(suite.max_duration_s, fam.steady_s + ego * KMH / decel + 4.0)
            )
            name = f"{fam.name}_{_fmt(ego)}kmh_d{_fmt(decel)}_h{_fmt(round(gap, 1))}{_overlap_tag(fam, overlap)}"
            lead = _vehicle(
                gap,
                ego,
                offset=_offset(overlap),
                profile=[{"speed": ego * KMH, "duration": fam.steady_s}, {"speed": 0.0, "duration": 1000.0}],
                max_deceleration=decel,
            )
            spec = {**_base(suite, name, ego, duration), "lead": lead}
            params = {
                "ego_kmh": ego,
                "overlap_pct": overlap,
                "target_kmh": ego,
                "headway_m": gap,
                "deceleration": decel,
            }
            event = _braking_impact_s(fam.steady_s, ego * KMH, gap, decel)
            out.append(
                _case(fam, ego, name, params, "lead", spec, event_s=event, brake_at_s=fam.steady_s, relative_kmh=ego)
            )
    return out


def _cut_in(suite: SuiteSpec, fam: FamilySpec, i: int, ego: float, overlap: float) -> list[ProtocolCase]:
    """The slower target, a lane to the right, changes into the ego's at an ego TTC of ``lane_change_ttc_s``."""
    ttc, target = fam.lane_change_ttc_s[i], fam.other_kmh[i]
    start_ttc = max(fam.start_ttc_s, ttc + 2.0)
    gap = round((ego - target) * KMH * start_ttc, 3)
    duration = _duration(suite, fam, start_ttc + 1.0, ego)
    name = f"{fam.name}_{_fmt(ego)}v{_fmt(target)}kmh_ttc{_fmt(ttc)}"
    lead = _vehicle(gap, target, lane=1, lane_change={"to_lane": 0, "ego_ttc_s": ttc})
    spec = {**_base(suite, name, ego, duration), "lead": lead}
    params = {
        "ego_kmh": ego,
        "overlap_pct": overlap,
        "target_kmh": target,
        "lane_change_ttc_s": ttc,
        "start_gap_m": gap,
    }
    return [_case(fam, ego, name, params, "lead", spec, event_s=start_ttc)]


def _cut_out(suite: SuiteSpec, fam: FamilySpec, i: int, ego: float, overlap: float) -> list[ProtocolCase]:
    """The ego follows a lead (at the family's ``follow_headway_s``), which changes lane (to the right) when its own TTC
    with a parked car ahead falls to ``lane_change_ttc_s``: the parked car is the target."""
    ttc, lead_kmh = fam.lane_change_ttc_s[i], fam.other_kmh[i]
    follow_gap = round(fam.follow_headway_s * lead_kmh * KMH + 4.0, 3)
    ahead = round(lead_kmh * KMH * (ttc + CUT_OUT_RUN_IN_S), 3)  # the lead's gap to the parked car
    parked_gap = round(follow_gap + LEAD_LENGTH + ahead, 3)
    duration = _duration(suite, fam, CUT_OUT_RUN_IN_S + ttc + 1.0, lead_kmh)
    name = f"{fam.name}_{_fmt(ego)}v{_fmt(lead_kmh)}kmh_ttc{_fmt(ttc)}"
    lead = _vehicle(follow_gap, lead_kmh, lane_change={"to_lane": 1, "ahead_ttc_s": ttc})
    spec = {
        **_base(suite, name, lead_kmh, duration, set_kmh=ego),
        "lead": lead,
        "scripted": [_vehicle(parked_gap, 0.0, offset=_offset(overlap))],
    }
    params = {"ego_kmh": ego, "overlap_pct": overlap, "lead_kmh": lead_kmh, "target_kmh": 0.0, "lane_change_ttc_s": ttc}
    event = parked_gap / (lead_kmh * KMH)  # the ego still at the lead's speed when it reaches the parked car
    return [_case(fam, ego, name, params, "scripted[0]", spec, event_s=event, relative_kmh=lead_kmh)]
