"""Autonomous emergency braking fed only by the lead estimate: a forward-collision warning, then braking.

From the tracked lead's gap s [m] and closing speed c = -d gap / dt [m/s], c at most the ego's own
speed (every vehicle ahead drives the ego's way): time-to-collision TTC = s / c. The warning (FCW)
is raised when TTC falls to ``fcw_ttc_s``, braking starts when it falls to ``brake_ttc_s``, each
once it has held on ``confirm_ticks`` consecutive ticks (the estimate of a box-based range is
noisy). The demand is the deceleration that stops ``stop_gap_m`` short of the lead,
c^2 / (2 (s - stop_gap_m)), times ``demand_margin``, at least ``min_deceleration`` and at most the
vehicle's ``max_deceleration`` [m/s^2], and never lowered while the threat lasts. Once braking, the
AEB brakes the ego to a standstill (through a lost track, at the last demand) and holds it there,
as AEB systems do in these tests.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from flowdet_plugin.closedloop.lead import LeadEstimate

STANDSTILL = 0.1  # [m/s] below this the ego stands


class AebConfig(BaseModel):
    """The AEB's settings: warning and braking TTCs [s], deceleration bounds [m/s^2], demand margin, stop gap [m]
    and confirmation ticks."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    fcw_ttc_s: float = Field(2.6, gt=0.0, description="warn when the TTC falls to this [s]")
    brake_ttc_s: float = Field(1.6, gt=0.0, description="brake when the TTC falls to this [s]")
    min_deceleration: float = Field(5.0, gt=0.0, description="the braking demand is at least this [m/s^2]")
    max_deceleration: float = Field(9.0, gt=0.0, description="the vehicle's braking limit [m/s^2]")
    demand_margin: float = Field(1.2, ge=1.0, description="demand = required deceleration x this")
    stop_gap_m: float = Field(1.5, ge=0.0, description="where the demand aims to stop, behind the lead [m]")
    confirm_ticks: int = Field(3, ge=1, description="consecutive ticks a threat must hold before braking")

    @model_validator(mode="after")
    def _ordered(self) -> AebConfig:
        if self.min_deceleration > self.max_deceleration:
            raise ValueError(
                f"aeb: min_deceleration ({self.min_deceleration}) exceeds max_deceleration ({self.max_deceleration})"
            )
        return self


class Aeb:
    """``deceleration(speed, lead)``: the braking demand [m/s^2] (0: none); ``warned`` / ``braking`` its state."""

    def __init__(self, config: AebConfig | None = None) -> None:
        self.config = config or AebConfig()
        self.warned = self.braking = False
        self._warn_ticks = self._threat_ticks = 0
        self._demand = 0.0

    def deceleration(self, speed: float, lead: LeadEstimate | None) -> float:
        """The braking demand [m/s^2] at ego ``speed`` [m/s] given the lead estimate (0: no braking); updates
        ``warned`` and ``braking``."""
        c = self.config
        if speed < STANDSTILL:
            return self._demand if self.braking else 0.0  # at a standstill it holds the brake
        # the vehicles ahead drive the ego's way: none closes in faster than the ego drives (a rate
        # estimate from noisy far ranges can say otherwise, and would brake for a car 100 m away)
        closing = min(-lead.rate_mps, speed) if lead is not None else 0.0
        if lead is None or closing <= 0.0:
            self._warn_ticks = self._threat_ticks = 0
            return self._demand if self.braking else 0.0  # braking holds through a lost track
        ttc = lead.gap_m / closing
        self._warn_ticks = self._warn_ticks + 1 if ttc <= c.fcw_ttc_s else 0
        self._threat_ticks = self._threat_ticks + 1 if ttc <= c.brake_ttc_s else 0
        self.warned = self.warned or self._warn_ticks >= c.confirm_ticks
        self.braking = self.braking or self._threat_ticks >= c.confirm_ticks
        if not self.braking:
            return 0.0
        required = closing**2 / (2.0 * max(lead.gap_m - c.stop_gap_m, 0.1))
        demand = min(max(required * c.demand_margin, c.min_deceleration), c.max_deceleration)
        self._demand = max(self._demand, demand) if self._threat_ticks else demand
        return self._demand
