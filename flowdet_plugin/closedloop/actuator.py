"""The ego's brake / drive actuator: what a function's acceleration request becomes at the wheels.

A request reaches the wheels after a dead time (``dead_time_s``, rounded up to whole ticks: the request of
that many ticks earlier applies), then the applied acceleration moves towards it at a bounded rate (a full
brake, 0 to ``max_deceleration``, takes ``build_up_s``; the same rate releases it and changes the drive), within
[-``max_deceleration``, ``max_acceleration``] [m/s^2]. Defaults: docs/functions.md gives their sources.
"""

from __future__ import annotations

import math
from collections import deque

from pydantic import BaseModel, ConfigDict, Field


class ActuatorConfig(BaseModel):
    """The brake / drive actuator: dead time [s], build-up time to full braking [s], limits [m/s^2]."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    dead_time_s: float = Field(0.15, ge=0.0, le=1.0, description="from request to the first change at the wheels")
    build_up_s: float = Field(0.4, gt=0.0, le=2.0, description="0 to full braking (the rate limit) [s]")
    max_deceleration: float = Field(9.5, gt=0.0, le=12.0, description="a dry road's limit [m/s^2]")
    max_acceleration: float = Field(3.0, gt=0.0, le=6.0, description="the drive's limit [m/s^2]")


class Actuator:
    """``apply(request)`` once per tick: the acceleration [m/s^2] applied over the next tick."""

    def __init__(self, config: ActuatorConfig, *, tick_s: float) -> None:
        self.config = config
        delay = math.ceil(config.dead_time_s / tick_s - 1e-9)
        self._pending: deque[float] = deque([0.0] * delay)  # the ego starts at a steady speed: no request
        self._step = config.max_deceleration / config.build_up_s * tick_s  # [m/s^2] per tick
        self.applied = 0.0

    def apply(self, request: float) -> float:
        """Takes this tick's ``request`` [m/s^2]; returns the acceleration applied from now to the next tick."""
        self._pending.append(request)
        due = self._pending.popleft()
        c = self.config
        change = min(max(due - self.applied, -self._step), self._step)
        self.applied = min(max(self.applied + change, -c.max_deceleration), c.max_acceleration)
        return self.applied
