"""Approach scenes for detector training: the ego closes on a stopped or slow vehicle from far away.

The catalogue's traffic keeps most vehicles within 50 m of the ego, yet an AEB or ACC at 60-80 km/h
must find a stationary car by 60-90 m. Each approach scene is ``lead_brake``'s road and traffic with
its lead replaced by a seeded target: 120-190 m ahead, stopped (60 %) or slow, in the ego's lane
(70 %) or the next one, off its lane centre by up to 0.6 m, a car, truck or bus in that scenario's
class mix; the ego drives at 14-26 m/s. The clip ends when the gap has closed to ``END_GAP_M``.
"""

from __future__ import annotations

import math

import numpy as np

from scenarios.catalogue import load_scenario
from scenarios.spec import ScenarioSpec

BASE_SCENARIO = "lead_brake"
END_GAP_M = 12.0  # [m] the clip ends when the target is this close


def approach_spec(seed: int) -> ScenarioSpec:
    """The approach scene of ``seed`` (a training seed; the draws are seeded by it alone)."""
    rng = np.random.default_rng([seed, 91])
    ego_speed = float(rng.uniform(14.0, 26.0))
    target_speed = 0.0 if rng.random() < 0.6 else float(rng.uniform(2.0, 0.6 * ego_speed))
    lane = 0 if rng.random() < 0.7 else int(rng.choice([-1, 1]))
    spec = load_scenario(BASE_SCENARIO)
    mix = spec.traffic.class_mix
    return spec.with_overrides(
        name=f"approach_{seed}",
        description="detector training: the ego closes on a stopped or slow vehicle from far away",
        ego={"initial_speed": ego_speed, "profile": ({"speed": ego_speed, "duration": 60.0},)},
        lead={
            "gap": float(rng.uniform(120.0, 190.0)),
            "lane": lane,
            "lateral_offset": float(rng.uniform(-0.6, 0.6)),
            "initial_speed": target_speed,
            "profile": ({"speed": target_speed, "duration": 60.0},),
            "category": str(rng.choice(list(mix), p=list(mix.values()))),
        },
    )


def approach_ticks(spec: ScenarioSpec, limit: int) -> int:
    """Simulation ticks until the gap to the target has closed to ``END_GAP_M`` (at most ``limit``)."""
    closing = spec.ego.initial_speed - spec.lead.initial_speed
    seconds = (spec.lead.gap - END_GAP_M) / closing
    return max(1, min(limit, math.ceil(seconds * spec.camera.fps)))
