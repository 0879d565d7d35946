"""The driving-function contract: what a function under test is given each tick, and what it returns.

A driving function is a class with

- ``reset(self, spec: FunctionSpec) -> None``: called once before the first tick of a run;
- ``step(self, t: float, ego: EgoMotion, objects: list[DetectedObject]) -> float | Command | None``: called
  once per camera tick at sim time ``t`` [s]; returns the longitudinal acceleration request [m/s^2]
  (negative: braking), a ``Command`` (the request and the warning / braking flags the protocols score), or
  None (no request: the driver holds the set speed);
- optionally a class attribute ``level``: ``"tracks"`` (default: the reference tracker's confirmed tracks,
  ``closedloop/tracking.py``) or ``"detections"`` (each detector box of the results that arrived this tick,
  with its monocular range).

The object fields follow ASAM OSI's ``DetectedMovingObject`` (docs/functions.md gives the mapping). The ego
frame is ISO 8855's (x forward, y left, z up) with its origin at the centre of the ego's front bumper on
the road, so an object ahead in the ego's lane at ``position.x`` [m] is that far from the bumper; an
object's ``position`` is its ``reference_point``: the middle of its rear face (the face a camera sees, where
a box's bottom edge meets the road). Velocities and accelerations are relative to the ego, in its frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

Level = Literal["detections", "tracks"]
LEVELS: tuple[str, ...] = Level.__args__
MAX_REQUEST = 15.0  # [m/s^2] an acceleration request beyond +-1.5 g is not a request but a fault


class FunctionError(RuntimeError):
    """A driving function raised, or returned what the contract does not allow: the case fails with this reason."""


@dataclass(frozen=True)
class Vector3:
    """A vector in the ego frame: x forward, y left, z up [m, m/s or m/s^2]."""

    x: float
    y: float
    z: float = 0.0


@dataclass(frozen=True)
class Dimension3:
    """An object's size [m]; a monocular detection knows its width and height, not its length (None)."""

    length: float | None
    width: float
    height: float


@dataclass(frozen=True, kw_only=True)
class DetectedObject:
    """One object as the function sees it (OSI ``DetectedMovingObject``): a detection or a track.

    ``velocity`` / ``acceleration`` (relative to the ego) and their standard deviations are None for a
    detection: one box measures a position only.
    """

    id: int  # a track's id; a detection's index within its result
    existence_probability: float  # in [0, 1]
    measurement_time: float  # [s] capture time of the frame it rests on (a result arrives later)
    position: Vector3  # [m] its rear face's middle, in the ego frame
    position_std: Vector3  # [m]
    velocity: Vector3 | None = None  # [m/s] relative to the ego
    velocity_std: Vector3 | None = None  # [m/s]
    acceleration: Vector3 | None = None  # [m/s^2] relative to the ego
    acceleration_std: Vector3 | None = None  # [m/s^2]
    dimension: Dimension3 | None = None  # [m]
    classification: str = "vehicle"  # car, truck, motorcycle or vehicle (class unknown)
    reference_point: str = "rear_middle"
    box: tuple[float, float, float, float] | None = None  # [px] x0 y0 x1 y1: the detector's box (detections)


@dataclass(frozen=True, kw_only=True)
class EgoMotion:
    """The ego's own state as its vehicle bus gives it (OSI ``HostVehicleData``)."""

    speed: float  # [m/s]
    acceleration: float  # [m/s^2] longitudinal, as the actuator applies it
    yaw_rate: float  # [rad/s]
    lane: int  # the lane the ego drives in (0: the rightmost)
    set_speed: float  # [m/s] the driver's set speed (the scenario's speed profile)
    length: float  # [m]
    width: float  # [m]


@dataclass(frozen=True, kw_only=True)
class FunctionSpec:
    """What ``reset`` is told: the run, its tick and the function's own parameters (from the suite YAML)."""

    name: str  # the case or scenario
    tick_s: float  # [s] one camera frame: step is called this often
    params: dict = field(default_factory=dict)
    ego_length: float = 5.0  # [m]
    ego_width: float = 2.0  # [m]


@dataclass(frozen=True)
class Command:
    """A step's answer: the acceleration request [m/s^2] (None: the driver's own), a forward-collision
    warning and AEB braking (the protocols time both)."""

    acceleration: float | None = None
    fcw: bool = False
    braking: bool = False


def as_command(value: object, *, t: float) -> Command:
    """``step``'s return value as a ``Command``; a ``FunctionError`` naming what is wrong with it."""
    if value is None:
        return Command()
    if isinstance(value, Command):
        command = value
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        command = Command(float(value))
    else:
        raise FunctionError(f"step at t={t:.3f} s returned {type(value).__name__}: expected a float, Command or None")
    a = command.acceleration
    if a is not None:
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not math.isfinite(a):
            raise FunctionError(f"step at t={t:.3f} s: acceleration request {a!r} is not a finite number")
        if abs(a) > MAX_REQUEST:
            raise FunctionError(
                f"step at t={t:.3f} s: acceleration request {a:g} m/s^2 is beyond +-{MAX_REQUEST:g} m/s^2"
            )
    if not isinstance(command.fcw, bool) or not isinstance(command.braking, bool):
        raise FunctionError(f"step at t={t:.3f} s: fcw and braking must be booleans")
    return Command(None if a is None else float(a), command.fcw, command.braking)
