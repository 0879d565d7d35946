"""Latency sources: ``measured`` (wall clock) or ``model`` (a per-action profile, reproducible).

The model profile is base + per-candidate cost per action [ms] (decoding and NMS grow with the
candidates that pass the thresholds), times ``platform_scale`` to emulate slower hardware. With
it, the same seed and config give the same decision trace on any machine.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

LatencySource = Literal["measured", "model"]  # wall clock of this machine, or the calibrated profile


class LatencyProfile(BaseModel):
    """Per-action cost model: cycle [ms] = platform_scale * (base_ms + per_candidate_ms * candidates)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    base_ms: dict[str, float] = Field(description="per action name, cost of a frame with no candidates [ms]")
    per_candidate_ms: dict[str, float] = Field(default_factory=dict, description="per action name [ms per candidate]")
    platform_scale: float = Field(default=1.0, gt=0.0, description="> 1 emulates slower hardware")

    @model_validator(mode="after")
    def _consistent(self) -> LatencyProfile:
        bad = {k: v for k, v in self.base_ms.items() if v <= 0} | {
            k: v for k, v in self.per_candidate_ms.items() if v < 0
        }
        if bad:
            raise ValueError(f"latency profile: costs must be positive, got {bad}")
        extra = set(self.per_candidate_ms) - set(self.base_ms)
        if extra:
            raise ValueError(f"latency profile: per_candidate_ms names {sorted(extra)} have no base_ms")
        return self

    def cycle_s(self, action: str, candidates: int = 0) -> float:
        """Modelled cycle time [s] of ``action`` on a frame with ``candidates`` decoded candidates."""
        if action not in self.base_ms:
            raise ValueError(f"latency profile: no cost for action {action!r}; it has {sorted(self.base_ms)}")
        ms = self.base_ms[action] + self.per_candidate_ms.get(action, 0.0) * candidates
        return self.platform_scale * ms / 1000.0


# `python benchmarks/bench_latency_profile.py` on this 2-core CPU (0% steal, 197 frames): tiny ODN
# 6.0 ms, tiny + DIS fast (`paper`) 11.0 ms; candidates barely matter (R^2 ~ 0 at 20-300 of them).
# The pair keeps that calibration, so its operating point stays. Every other action costs its median
# relative to odn in one later run (benchmarks/results/latency_profile.md, the shipped weights: 0.64x
# at 320x192, 1.31x at 640x384, 1.95x at 800x480, complex at 800x480 5.83x) times odn's 6.0 ms.
# (That run's odn took 9.3 ms: the host is slower than at the first calibration, not the code; the
# ratios are what the selection compares.)
ODN_MS = 6.0
SIZE_RATIOS = {"odn_320": 0.636, "odn_640": 1.312, "odn_800": 1.951, "complex": 5.834}
DEFAULT_PROFILE = LatencyProfile(
    base_ms={"odn": ODN_MS, "hybrid": 11.013, **{name: round(ODN_MS * r, 3) for name, r in SIZE_RATIOS.items()}},
    per_candidate_ms={"odn": 0.00245, "hybrid": 0.00129},
)


def with_cost_ratios(profile: LatencyProfile, ratios: dict[str, float]) -> LatencyProfile:
    """``profile`` with each named action's base cost times its ratio (a user's detector's cycle over ours, timed
    on the same frames); the per-candidate costs stay (decoding and NMS are ours either way)."""
    unknown = sorted(set(ratios) - set(profile.base_ms))
    if unknown:
        raise ValueError(f"latency profile: cost ratios for {unknown}, which it has no cost for")
    base = {name: round(ms * ratios.get(name, 1.0), 4) for name, ms in profile.base_ms.items()}
    return LatencyProfile(**{**profile.model_dump(), "base_ms": base})


def scaled_profile(platform_scale: float, base: LatencyProfile = DEFAULT_PROFILE) -> LatencyProfile:
    """``base`` (default: the calibrated profile of this machine), ``platform_scale`` times slower (validated)."""
    return LatencyProfile(**{**base.model_dump(), "platform_scale": platform_scale})
