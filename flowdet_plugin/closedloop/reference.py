"""The reference driving function: an ACC, an AEB, or both, on the reference tracker's tracks.

It is written against the function contract (``closedloop/contract.py``) like a user's, at the ``tracks``
level. The object it acts on is the nearest track whose rear face, moved on by its lateral rate over
``lateral_horizon_s`` (or the time to collision, if sooner), lies within the ego's path (half its width
plus ``path_margin_m``): an object that leaves the path is not braked for.

- **AEB.** From the track's gap, speeds and both accelerations: the time to collision with both vehicles
  keeping their accelerations (each stopping at standstill) and the required deceleration: the least
  constant deceleration that, begun after ``reaction_s`` (the actuator's dead time and build-up), stops
  ``stop_gap_m`` short of the object (``closedloop/kinematics.py``). A forward-collision warning when the TTC
  falls to ``fcw_ttc_s`` or the required deceleration reaches ``fcw_deceleration``; partial braking
  (``partial_deceleration``) when the required deceleration reaches ``brake_deceleration``, full braking
  (``max_deceleration``) when it reaches ``full_deceleration`` or the TTC
  falls to ``full_ttc_s``, each after ``confirm_ticks`` consecutive ticks; the request is at least the
  required deceleration times ``demand_margin``, and never lowered while braking. Once braking it brakes the
  ego to a standstill and holds it there, as AEB systems do in these tests.
- **ACC.** The Intelligent Driver Model towards the set speed behind that object:
  accel = a_max [1 - (v / v_set)^4 - (s* / s)^2], s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b))).
- Without an ACC the driver holds the set speed (no request), and the AEB's braking overrides.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator

from flowdet_plugin.closedloop.contract import Command, DetectedObject, EgoMotion, FunctionSpec
from flowdet_plugin.closedloop.kinematics import required_deceleration, time_to_collision
from flowdet_plugin.closedloop.tracking import TrackerConfig

STANDSTILL = 0.1  # [m/s] below this the ego stands


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class AccConfig(_Config):
    """The ACC's Intelligent Driver Model parameters."""

    time_headway_s: float = Field(1.5, gt=0.0, description="T [s]")
    standstill_gap_m: float = Field(4.0, ge=0.0, description="s0 [m]")
    max_acceleration: float = Field(1.5, gt=0.0, description="a_max [m/s^2]")
    comfortable_deceleration: float = Field(3.0, gt=0.0, description="b [m/s^2]")
    max_deceleration: float = Field(8.0, gt=0.0, description="the ACC's braking limit [m/s^2]")


class AebConfig(_Config):
    """The AEB's thresholds: TTCs [s], decelerations [m/s^2], reaction time [s], stop gap [m], confirmation ticks."""

    fcw_ttc_s: float = Field(2.6, gt=0.0, description="warn when the TTC falls to this [s]")
    fcw_deceleration: float = Field(3.0, gt=0.0, description="or once this deceleration is required [m/s^2]")
    brake_deceleration: float = Field(3.5, gt=0.0, description="brake (partially) once this is required [m/s^2]")
    partial_deceleration: float = Field(4.0, gt=0.0, description="the first stage's request [m/s^2]")
    full_deceleration: float = Field(6.0, gt=0.0, description="brake fully once this is required [m/s^2]")
    full_ttc_s: float = Field(1.0, gt=0.0, description="or once the TTC falls to this [s]")
    max_deceleration: float = Field(9.5, gt=0.0, description="the full stage's request [m/s^2]")
    demand_margin: float = Field(1.2, ge=1.0, description="request at least the required deceleration x this")
    reaction_s: float = Field(0.35, ge=0.0, description="until braking acts: dead time and half the build-up [s]")
    stop_gap_m: float = Field(1.0, ge=0.0, description="where braking aims to stop, behind the object [m]")
    confirm_ticks: int = Field(2, ge=1, description="consecutive ticks a threat must hold")

    @model_validator(mode="after")
    def _ordered(self) -> AebConfig:
        if not self.brake_deceleration <= self.full_deceleration:
            raise ValueError("aeb: brake_deceleration must not exceed full_deceleration")
        if not self.partial_deceleration <= self.max_deceleration:
            raise ValueError("aeb: partial_deceleration must not exceed max_deceleration")
        return self


class ReferenceConfig(_Config):
    """The reference function: which controllers run (an ACC, an AEB, or both), its path and its tracker."""

    acc: AccConfig | None = Field(default_factory=AccConfig, description="null: the driver holds the set speed")
    aeb: AebConfig | None = Field(None, description="null: no AEB")
    path_margin_m: float = Field(0.8, ge=0.0, description="the path: half the ego's width plus this [m]")
    lateral_horizon_s: float = Field(1.0, ge=0.0, description="how far ahead an object's lateral rate counts [s]")
    tracker: TrackerConfig = Field(default_factory=TrackerConfig)

    @model_validator(mode="after")
    def _one_at_least(self) -> ReferenceConfig:
        if self.acc is None and self.aeb is None:
            raise ValueError("function: set acc, aeb or both (with neither nothing reacts to the lead)")
        return self


def idm_acceleration(config: AccConfig, *, speed: float, set_speed: float, lead: DetectedObject | None) -> float:
    """The IDM acceleration [m/s^2] at ``speed`` towards ``set_speed`` [m/s] behind ``lead``, within the limits."""
    v, v0 = max(speed, 0.0), max(set_speed, 0.1)
    accel = config.max_acceleration * (1.0 - (v / v0) ** 4)
    if lead is not None:
        closing = -lead.velocity.x
        desired = config.standstill_gap_m + max(
            0.0,
            v * config.time_headway_s
            + v * closing / (2.0 * math.sqrt(config.max_acceleration * config.comfortable_deceleration)),
        )
        accel -= config.max_acceleration * (desired / max(lead.position.x, 0.1)) ** 2
    return min(max(accel, -config.max_deceleration), config.max_acceleration)


class ReferenceFunction:
    """The reference ACC / AEB (module docstring), at the ``tracks`` level."""

    level = "tracks"

    def __init__(self, config: ReferenceConfig | None = None) -> None:
        self.config = config or ReferenceConfig()

    def reset(self, spec: FunctionSpec) -> None:
        self._half_path = spec.ego_width / 2.0 + self.config.path_margin_m
        self.warned = self.braking = self.full = False
        self._warn_ticks = self._brake_ticks = self._full_ticks = 0
        self._demand = 0.0

    def _in_path(self, o: DetectedObject, ttc: float | None) -> bool:
        horizon = self.config.lateral_horizon_s if ttc is None else min(ttc, self.config.lateral_horizon_s)
        return o.position.x > 0.0 and abs(o.position.y + o.velocity.y * horizon) < self._half_path

    def _target(self, ego: EgoMotion, objects: list[DetectedObject]) -> tuple[DetectedObject, float | None] | None:
        """The nearest object in the path and its TTC [s] (None: not closing)."""
        best = None
        for o in sorted(objects, key=lambda o: (o.position.x, o.id)):
            ttc = time_to_collision(
                o.position.x,
                (ego.speed, ego.acceleration),
                (ego.speed + o.velocity.x, ego.acceleration + o.acceleration.x),
            )
            if self._in_path(o, ttc):
                best = (o, ttc)
                break
        return best

    def step(self, t: float, ego: EgoMotion, objects: list[DetectedObject]) -> Command:
        target = self._target(ego, objects)
        lead = None if target is None else target[0]
        request = None
        if self.config.acc is not None:
            request = idm_acceleration(self.config.acc, speed=ego.speed, set_speed=ego.set_speed, lead=lead)
        if self.config.aeb is not None:
            demand = self._aeb(ego, target)
            if demand > 0.0:
                request = -demand if request is None else min(request, -demand)
        return Command(request, fcw=self.warned, braking=self.braking)

    def _aeb(self, ego: EgoMotion, target: tuple[DetectedObject, float | None] | None) -> float:
        """The braking demand [m/s^2] (0: none); updates the warning and braking state."""
        c = self.config.aeb
        if ego.speed < STANDSTILL or target is None:
            self._warn_ticks = self._brake_ticks = self._full_ticks = 0
            return self._demand if self.braking else 0.0  # it holds the brake through a lost track, and at a stop
        o, ttc = target
        required = required_deceleration(
            o.position.x,
            ego_speed=ego.speed,
            ego_acceleration=ego.acceleration,
            object_speed=max(ego.speed + o.velocity.x, 0.0),
            object_acceleration=ego.acceleration + o.acceleration.x,
            reaction_s=c.reaction_s,
            stop_gap=c.stop_gap_m,
        )
        close = ttc is not None
        warn = (close and ttc <= c.fcw_ttc_s) or required >= c.fcw_deceleration
        self._warn_ticks = self._warn_ticks + 1 if warn else 0
        self._brake_ticks = self._brake_ticks + 1 if required >= c.brake_deceleration else 0
        full = required >= c.full_deceleration or (close and ttc <= c.full_ttc_s)
        self._full_ticks = self._full_ticks + 1 if full else 0
        self.warned = self.warned or self._warn_ticks >= c.confirm_ticks
        self.braking = self.braking or self._brake_ticks >= c.confirm_ticks
        self.full = self.full or (self.braking and self._full_ticks >= c.confirm_ticks)
        if not self.braking:
            return 0.0
        stage = c.max_deceleration if self.full else c.partial_deceleration
        self._demand = max(self._demand, min(max(stage, required * c.demand_margin), c.max_deceleration))
        return self._demand
