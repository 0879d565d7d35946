"""The platform's compute over time: how many times slower than calibrated the processor runs at t [s].

A scenario's ``compute`` section (or ``--compute NAME`` on the command line) names a profile:

- ``steady``: 1 throughout (the calibrated platform);
- ``bursty``: other work shares the processor now and then: every ``period_s`` [s], the last
  ``burst_s`` [s] of the period ``burst_slowdown`` times slower (default: every 6 s, 2 s at 1.8x,
  the first burst at 4-6 s so the run starts on a quiet platform);
- ``throttled``: a thermal limit: 1 until ``ramp_start_s``, then a linear ramp over ``ramp_s`` [s] to
  ``throttle_slowdown`` (default 1.5x), held after.

Under the ``model`` latency a cycle is scaled by the profile at the moment the processor starts it;
under ``measured`` latency a real competing load runs on the same cores while the profile is above
1 (``flowdet_plugin/perception/competing_load.py``). No selector reads the profile.
"""

from __future__ import annotations

from typing import Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

ComputeName = Literal["steady", "bursty", "throttled"]
COMPUTE_PROFILES: tuple[str, ...] = get_args(ComputeName)


class ComputeSpec(BaseModel):
    """A named compute profile and its parameters (module docstring); the others' parameters are ignored."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    profile: ComputeName = Field("steady", description="steady, bursty or throttled")
    period_s: float = Field(6.0, gt=0.0, description="bursty: a burst every period [s]")
    burst_s: float = Field(2.0, gt=0.0, description="bursty: how long each burst lasts [s]")
    burst_slowdown: float = Field(1.8, ge=1.0, le=10.0, description="bursty: times slower during a burst")
    ramp_start_s: float = Field(5.0, ge=0.0, description="throttled: when the ramp starts [s]")
    ramp_s: float = Field(10.0, gt=0.0, description="throttled: how long the ramp lasts [s]")
    throttle_slowdown: float = Field(1.5, ge=1.0, le=10.0, description="throttled: times slower after the ramp")

    @model_validator(mode="after")
    def _burst_fits(self) -> ComputeSpec:
        if self.burst_s >= self.period_s:
            raise ValueError(
                f"compute.burst_s ({self.burst_s} s) must be shorter than compute.period_s ({self.period_s} s)"
            )
        return self

    def slowdown(self, t: float) -> float:
        """How many times slower than calibrated the processor runs at ``t`` [s] (>= 1)."""
        if self.profile == "bursty":
            return self.burst_slowdown if t % self.period_s >= self.period_s - self.burst_s else 1.0
        if self.profile == "throttled":
            ramp = min(max((t - self.ramp_start_s) / self.ramp_s, 0.0), 1.0)
            return 1.0 + ramp * (self.throttle_slowdown - 1.0)
        return 1.0

    def describe(self) -> str:
        """One line: the profile and its parameters."""
        if self.profile == "bursty":
            return f"bursty: every {self.period_s:g} s, {self.burst_s:g} s at {self.burst_slowdown:g}x slower"
        if self.profile == "throttled":
            end = self.ramp_start_s + self.ramp_s
            return (
                f"throttled: 1x to {self.throttle_slowdown:g}x slower from {self.ramp_start_s:g} s to {end:g} s, held"
            )
        return "steady: the calibrated platform throughout"

    @property
    def steady(self) -> bool:
        """Whether the profile is 1 throughout."""
        return self.profile == "steady"


def compute_of(value: str | dict | ComputeSpec | None) -> ComputeSpec:
    """A compute section from its name, a mapping of its fields, or itself (None: ``steady``)."""
    if value is None:
        return ComputeSpec()
    if isinstance(value, ComputeSpec):
        return value
    if isinstance(value, str):
        if value not in COMPUTE_PROFILES:
            raise ValueError(f"compute: expected one of {', '.join(COMPUTE_PROFILES)}, got {value!r}")
        return ComputeSpec(profile=value)
    return ComputeSpec.model_validate(value)
