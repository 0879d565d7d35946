"""The gap to an object ahead when both vehicles keep their accelerations, each stopping at standstill.

Ego and object move along the road at constant accelerations until their speed reaches 0 (neither
reverses): the gap is then quadratic in time between the moments either stops. ``time_to_collision`` is
its first zero; ``required_deceleration`` the least constant ego deceleration (after a reaction time at the
ego's present acceleration) that keeps the gap at ``stop_gap`` [m] or more, by bisection on that gap's
minimum (which grows with the deceleration).
"""

from __future__ import annotations

import math

HORIZON_S = 20.0  # [s] nothing further ahead is a collision
MAX_SEARCH = 20.0  # [m/s^2] a deceleration beyond this is "unavoidable"


def _stop_time(speed: float, accel: float) -> float:
    return speed / -accel if accel < 0.0 and speed > 0.0 else (0.0 if speed <= 0.0 and accel <= 0.0 else math.inf)


def _state(speed: float, accel: float, t: float) -> tuple[float, float, float]:
    """(travel [m], speed [m/s], acceleration [m/s^2]) after ``t`` [s] from ``speed`` at ``accel``, stopping at 0."""
    t = min(t, _stop_time(speed, accel))
    return speed * t + accel * t * t / 2.0, speed + accel * t, accel if t < _stop_time(speed, accel) else 0.0


def _pieces(gap: float, ego: tuple[float, float], obj: tuple[float, float], horizon: float):
    """(start, end, c0, c1, c2): the gap c0 + c1 s + c2 s^2 at s = t - start [s] on each piece up to ``horizon``."""
    cuts = sorted({0.0, horizon, *(t for t in (_stop_time(*ego), _stop_time(*obj)) if 0.0 < t < horizon)})
    for start, end in zip(cuts, cuts[1:]):
        pe, ve, ae = _state(*ego, start)
        po, vo, ao = _state(*obj, start)
        if start >= _stop_time(*ego):
            ae = 0.0
        if start >= _stop_time(*obj):
            ao = 0.0
        yield start, end, gap + po - pe, vo - ve, (ao - ae) / 2.0


def time_to_collision(gap: float, ego: tuple[float, float], obj: tuple[float, float]) -> float | None:
    """The first time [s] the gap [m] closes with ego and object at (speed [m/s], acceleration [m/s^2]), or None."""
    if gap <= 0.0:
        return 0.0
    for start, end, c0, c1, c2 in _pieces(gap, ego, obj, HORIZON_S):
        roots = [-c0 / c1] if abs(c2) < 1e-12 and c1 != 0.0 else []
        if abs(c2) >= 1e-12:
            disc = c1 * c1 - 4.0 * c2 * c0
            if disc >= 0.0:
                q = math.sqrt(disc)
                roots = [(-c1 - q) / (2.0 * c2), (-c1 + q) / (2.0 * c2)]
        hits = [start + s for s in roots if 0.0 <= s <= end - start]
        if hits:
            return min(hits)
    return None


def min_gap(gap: float, ego: tuple[float, float], obj: tuple[float, float]) -> float:
    """The least gap [m] ahead (over ``HORIZON_S``) with ego and object at (speed [m/s], acceleration [m/s^2])."""
    best = gap
    for start, end, c0, c1, c2 in _pieces(gap, ego, obj, HORIZON_S):
        span = end - start
        candidates = [c0 + c1 * span + c2 * span * span]
        if c2 > 0.0 and 0.0 < -c1 / (2.0 * c2) < span:
            s = -c1 / (2.0 * c2)
            candidates.append(c0 + c1 * s + c2 * s * s)
        best = min(best, *candidates)
    return best


def required_deceleration(
    gap: float,
    *,
    ego_speed: float,
    ego_acceleration: float,
    object_speed: float,
    object_acceleration: float,
    reaction_s: float,
    stop_gap: float,
) -> float:
    """The least constant deceleration [m/s^2] (>= 0) that, begun after ``reaction_s`` [s] at the ego's present
    acceleration, keeps the gap [m] at ``stop_gap`` or more; ``MAX_SEARCH`` when even that does not."""
    obj = (object_speed, object_acceleration)
    travel, speed, _ = _state(ego_speed, ego_acceleration, reaction_s)
    moved, o_speed, o_accel = _state(*obj, reaction_s)
    gap_then = gap + moved - travel
    after = (o_speed, o_accel if o_speed > 0.0 else 0.0)
    if gap_then < stop_gap:
        return MAX_SEARCH
    if speed <= 0.0 or min_gap(gap_then, (speed, 0.0), after) >= stop_gap:
        return 0.0
    low, high = 0.0, MAX_SEARCH
    if min_gap(gap_then, (speed, -high), after) < stop_gap:
        return MAX_SEARCH
    for _ in range(40):
        mid = (low + high) / 2.0
        if min_gap(gap_then, (speed, -mid), after) >= stop_gap:
            high = mid
        else:
            low = mid
    return high
