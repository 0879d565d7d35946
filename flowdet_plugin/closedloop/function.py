"""The driving function under test: an ACC, an AEB, or both, fed only by the lead estimate.

``FunctionConfig(acc=..., aeb=None)`` is the ACC alone (the default); ``acc=None`` with an AEB is a
driver holding the set speed with AEB (the protocols' AEB tests); both is ACC with AEB (their ACC
tests). The command is the target speed [m/s] highway-env's ego tracks: the ACC's, or the set
speed, lowered to what the AEB's braking demand asks for (target = v - a TAU_S gives a deceleration a).
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator

from flowdet_plugin.closedloop.acc import TAU_S, AccConfig, AccController
from flowdet_plugin.closedloop.aeb import Aeb, AebConfig
from flowdet_plugin.closedloop.lead import LeadEstimate


class FunctionConfig(BaseModel):
    """Which controllers the driving function runs: an ACC, an AEB, or both."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    acc: AccConfig | None = Field(default_factory=AccConfig, description="null: hold the set speed (no ACC)")
    aeb: AebConfig | None = Field(None, description="null: no AEB")

    @model_validator(mode="after")
    def _one_at_least(self) -> FunctionConfig:
        if self.acc is None and self.aeb is None:
            raise ValueError("function: set acc, aeb or both (with neither nothing reacts to the lead)")
        return self


class DrivingFunction:
    """``target_speed(speed, set_speed, lead)`` [m/s] per tick; ``state()`` what it did (FCW, braking)."""

    def __init__(self, config: FunctionConfig | None = None) -> None:
        self.config = config or FunctionConfig()
        self.acc = AccController(self.config.acc) if self.config.acc is not None else None
        self.aeb = Aeb(self.config.aeb) if self.config.aeb is not None else None
        self.demand = 0.0  # [m/s^2] the AEB's braking demand at the last tick

    def target_speed(self, speed: float, set_speed: float, lead: LeadEstimate | None) -> float:
        """The target speed [m/s] for this tick: the ACC's (or the set speed), lowered for the AEB's demand."""
        command = set_speed if self.acc is None else self.acc.target_speed(speed, set_speed, lead)
        self.demand = 0.0 if self.aeb is None else self.aeb.deceleration(speed, lead)
        if self.demand > 0.0:
            command = min(command, speed - self.demand * TAU_S)
        return max(0.0, command)

    def state(self) -> dict:
        """``fcw``: a warning was raised (so far); ``aeb_braking``; ``aeb_demand`` [m/s^2]."""
        if self.aeb is None:
            return {}
        return {"fcw": self.aeb.warned, "aeb_braking": self.aeb.braking, "aeb_demand": round(self.demand, 4)}
