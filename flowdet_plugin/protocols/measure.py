"""A protocol case's trace reduced to what the protocols measure, and the rule that ends a case.

All from ground truth recorded beside the closed loop (``closedloop/runner.py``): speeds are the
ego's and the target's along the road, the gap is bumper to bumper [m], times are the trace's [s].
A case ends as the protocols end a test: at impact, or once the ego drives no faster than the
target (within ``SPEED_TOLERANCE``) and the target has reached its final speed (``decided``); a case
whose time runs out before either ends at ``time limit``, its outcome open.
"""

from __future__ import annotations

from flowdet_plugin.protocols.suite import KMH, ProtocolCase

SPEED_TOLERANCE = 1.0 * KMH  # [m/s] the ego "no faster than the target" within 1 km/h
TOLERANCES = {"ego_kmh": (0.0, 1.0), "target_kmh": (-1.0, 1.0), "headway_m": (-0.5, 0.5)}  # (low, high)
DETECTION_MATCH = (2.0, 0.1)  # a result sees the target when its gap is within 2 m or 10 % of the true one


def _state(scripted: list[dict], name: str) -> dict | None:
    return next((v for v in scripted if v["name"] == name), None)


def final_speed(case: ProtocolCase) -> float:
    """The target's last scripted speed [m/s]."""
    spec = case.scenario.lead if case.target == "lead" else case.scenario.scripted[0]
    return spec.profile[-1].speed


def decided_rule(case: ProtocolCase):
    """``decided(truth, ego_speed)`` for the closed-loop runner: the case's outcome is known."""
    final = final_speed(case)

    def decided(truth: dict, ego_speed: float) -> bool:
        target = _state(truth.get("scripted", []), case.target)
        if target is None:
            return True  # it left the road (not on a test track)
        return abs(target["speed"] - final) <= 0.05 and ego_speed <= target["speed"] + SPEED_TOLERANCE

    return decided


def _ttc(target: dict, ego_speed: float) -> float | None:
    closing = ego_speed - target["speed"]
    if target["lane"] != 0 or closing <= 0.1:
        return None
    return max(target["gap_m"], 0.0) / closing


def _first(trace: list[dict], key: str) -> dict | None:
    return next((r for r in trace if r["closed_loop"].get(key)), None)


def measure(case: ProtocolCase, trace: list[dict]) -> dict:
    """how it ended (``end``: impact, decided or time limit), impact, impact / start / end speeds [km/h],
    speed reduction [km/h], min TTC [s], FCW and AEB onset
    (time [s], TTC [s]), the target's first timely detection (time [s], true distance [m]) and the
    protocol tolerances (each: measured range, limits, held)."""
    start, targets = trace[0], [_state(r["closed_loop"]["scripted"], case.target) for r in trace]
    crash = next((i for i, r in enumerate(trace) if r["closed_loop"]["crashed"]), None)
    ego_start = start["ego_speed"]
    if crash is not None:
        partner = next((v for v in trace[crash]["closed_loop"]["scripted"] if v["crashed"]), targets[crash])
        ego_end = trace[crash]["ego_speed"]
        impact_speed = max(0.0, ego_end - (partner["speed"] if partner else 0.0)) / KMH
    else:
        ego_end, impact_speed = trace[-1]["ego_speed"], None
    last = trace[-1]
    decided = decided_rule(case)({"scripted": last["closed_loop"]["scripted"]}, last["ego_speed"])
    end = "impact" if crash is not None else "decided" if decided else "time limit"
    ttcs = [_ttc(t, r["ego_speed"]) for t, r in zip(targets, trace) if t is not None]
    ttcs = [x for x in ttcs if x is not None]
    fcw, aeb = _first(trace, "fcw"), _first(trace, "aeb_braking")
    detection = _first_detection(trace, targets)
    return {
        "end": end,
        "impact": crash is not None,
        "impact_speed_kmh": None if impact_speed is None else round(impact_speed, 2),
        "start_speed_kmh": round(ego_start / KMH, 2),
        "end_speed_kmh": round(ego_end / KMH, 2),
        "speed_reduction_kmh": round((ego_start - ego_end) / KMH, 2) + 0.0,  # + 0.0: no -0.0
        "min_ttc_s": round(min(ttcs), 3) + 0.0 if ttcs else None,  # + 0.0: no -0.0
        "fcw_s": None if fcw is None else fcw["t"],
        "fcw_ttc_s": _ttc_at(fcw, trace, targets),
        "aeb_s": None if aeb is None else aeb["t"],
        "aeb_ttc_s": _ttc_at(aeb, trace, targets),
        "first_detection_s": None if detection is None else detection[0],
        "first_detection_m": None if detection is None else detection[1],
        "end_s": trace[-1]["t"],
        "tolerances": tolerances(case, trace, targets),
    }


def _ttc_at(rec: dict | None, trace: list[dict], targets: list[dict | None]) -> float | None:
    if rec is None:
        return None
    target = targets[trace.index(rec)]
    ttc = None if target is None else _ttc(target, rec["ego_speed"])
    return None if ttc is None else round(ttc, 3)


def _first_detection(trace: list[dict], targets: list[dict | None]) -> tuple[float, float] | None:
    """(time [s], the target's true gap then [m]) when a result that saw the target first arrived."""
    truth_at = {round(r["t"], 4): t for r, t in zip(trace, targets)}
    floor, share = DETECTION_MATCH
    for rec, now in zip(trace, targets):
        for t_capture, gap in rec["closed_loop"]["arrived"]:
            then = truth_at.get(round(t_capture, 4))
            if gap is None or then is None or then["lane"] != 0:
                continue
            if abs(gap - then["gap_m"]) <= max(floor, share * then["gap_m"]):
                return rec["t"], None if now is None else round(now["gap_m"], 2)
    return None


def tolerances(case: ProtocolCase, trace: list[dict], targets: list[dict | None]) -> dict:
    """The protocol's test tolerances over the frames before the function first acts (a warning,
    braking, or any request below the driver's: an ACC acts as soon as it sees a lead) and, for a
    braking target, before it brakes (the first frame always counts):
    each ``{value: [min, max], limits: [low, high], held}`` (speeds [km/h], gap [m])."""
    until = next(
        (
            i
            for i, r in enumerate(trace)
            if r["closed_loop"].get("fcw") or r["closed_loop"].get("aeb_braking") or r["closed_loop"]["acting"]
        ),
        len(trace),
    )
    brake_at = case.params.get("brake_at_s")
    window = [i for i in range(max(until, 1)) if brake_at is None or trace[i]["t"] < brake_at - 1e-9] or [0]
    ego_nominal = case.params["lead_kmh"] if case.kind == "cut_out" else case.params["ego_kmh"]
    nominal = {"ego_kmh": ego_nominal, "target_kmh": case.params["target_kmh"]}
    values = {
        "ego_kmh": [trace[i]["ego_speed"] / KMH for i in window],
        "target_kmh": [targets[i]["speed"] / KMH for i in window if targets[i] is not None],
    }
    out = {}
    if brake_at is not None:
        at = min(range(len(trace)), key=lambda i: abs(trace[i]["t"] - brake_at))
        if targets[at] is not None:
            values["headway_m"] = [targets[at]["gap_m"]]
            nominal["headway_m"] = case.params["headway_m"]
    for key, seen in values.items():
        if not seen:
            continue
        low, high = (nominal[key] + d for d in TOLERANCES[key])
        lo, hi = min(seen), max(seen)
        out[key] = {
            "value": [round(lo, 3), round(hi, 3)],
            "limits": [round(low, 3), round(high, 3)],
            "held": low - 1e-3 <= lo and hi <= high + 1e-3,
        }
    return out
