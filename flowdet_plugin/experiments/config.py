"""Validated settings of the Hybrid experiments (held-out seeds only, docs/design.md §3)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from flowdet_plugin.flow.estimators import ESTIMATORS
from flowdet_plugin.hybrid.flow_map import VARIANTS
from scenarios.seeds import EVAL_SEED_MAX


class ClipRef(BaseModel):
    """One held-out clip: a catalogue scenario (or YAML path) run with ``seed``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    scenario: str
    seed: int = Field(ge=0, description="held-out seed (< 10000; training uses >= 10000)")

    @field_validator("seed")
    @classmethod
    def _held_out(cls, seed: int) -> int:
        if seed > EVAL_SEED_MAX:
            raise ValueError(
                f"experiments use held-out seeds < {EVAL_SEED_MAX + 1} (detector training uses >= "
                f"{EVAL_SEED_MAX + 1}), got {seed}"
            )
        return seed


class HybridExperimentConfig(BaseModel):
    """What the shadow run renders and which systems it scores."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clips: list[ClipRef] = Field(
        default_factory=lambda: [ClipRef(scenario="stop_and_go", seed=1), ClipRef(scenario="stop_and_go", seed=2)],
        min_length=1,
    )
    frames: int | None = Field(default=None, gt=1, description="frames per clip (default: the whole scenario)")
    models: list[str] = Field(default_factory=lambda: ["tiny", "complex"], min_length=1)
    estimators: list[str] = Field(
        default_factory=lambda: ["dis_ultrafast", "dis_ultrafast_x0.5", "dis_medium", "farneback", "ground_truth"]
    )
    variants: list[str] = Field(default_factory=lambda: list(VARIANTS))
    c_th: float = Field(default=0.5, gt=0.0, le=1.0, description="ODN confidence threshold")

    @field_validator("estimators", "variants")
    @classmethod
    def _known_names(cls, names: list[str], info: ValidationInfo) -> list[str]:
        known, what = (
            (ESTIMATORS, "flow estimator") if info.field_name == "estimators" else (VARIANTS, "flow-map variant")
        )
        unknown = [n for n in names if n not in known]
        if unknown:
            raise ValueError(f"unknown {what}(s) {unknown}; choose from {', '.join(known)}")
        return names
