"""An ACC in the style of the Intelligent Driver Model, fed only by the lead estimate.

accel = a_max [1 - (v / v_set)^4 - (s* / s)^2],  s* = s0 + max(0, v T + v dv / (2 sqrt(a_max b))),
dv = closing speed = -d gap / dt. Without a lead only the free-road term acts. The command is the
target speed highway-env's ego tracks with its own first-order speed loop (time constant TAU_S), so
target = v + accel * TAU_S gives the wanted acceleration.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.closedloop.lead import LeadEstimate

TAU_S = 0.6  # [s] highway-env ControlledVehicle.TAU_ACC


class AccConfig(BaseModel):
    """The ACC's Intelligent Driver Model parameters."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    time_headway_s: float = Field(1.5, gt=0.0, description="T [s]")
    standstill_gap_m: float = Field(4.0, ge=0.0, description="s0 [m]")
    max_acceleration: float = Field(1.5, gt=0.0, description="a_max [m/s^2]")
    comfortable_deceleration: float = Field(3.0, gt=0.0, description="b [m/s^2]")
    max_deceleration: float = Field(8.0, gt=0.0, description="braking limit [m/s^2]")


class AccController:
    """``target_speed(v, v_set, lead)`` [m/s] for the next tick."""

    def __init__(self, config: AccConfig | None = None) -> None:
        self.config = config or AccConfig()

    def acceleration(self, speed: float, set_speed: float, lead: LeadEstimate | None) -> float:
        """The IDM acceleration [m/s^2] at ``speed`` towards ``set_speed`` [m/s] behind the lead, within the limits."""
        c = self.config
        v, v0 = max(speed, 0.0), max(set_speed, 0.1)
        accel = c.max_acceleration * (1.0 - (v / v0) ** 4)
        if lead is not None:
            closing = -lead.rate_mps
            desired = c.standstill_gap_m + max(
                0.0,
                v * c.time_headway_s + v * closing / (2.0 * math.sqrt(c.max_acceleration * c.comfortable_deceleration)),
            )
            accel -= c.max_acceleration * (desired / max(lead.gap_m, 0.1)) ** 2
        return min(max(accel, -c.max_deceleration), c.max_acceleration)

    def target_speed(self, speed: float, set_speed: float, lead: LeadEstimate | None) -> float:
        """The target speed [m/s] that gives the IDM acceleration through highway-env's speed loop (at least 0)."""
        return max(0.0, speed + self.acceleration(speed, set_speed, lead) * TAU_S)
