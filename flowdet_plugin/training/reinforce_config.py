"""What ``flowdet train-policy`` does (``PolicyTrainingConfig``), validated; its field descriptions are the
command line's help texts. Importing it loads no torch, simulator or renderer."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, field_validator

from flowdet_plugin.selection.config import DEFAULT_RUN_V
from scenarios.seeds import TRAIN_SEED_MIN


class PolicyTrainingConfig(BaseModel):
    """REINFORCE training of the baseline policy (Comp3, Table 6) on recorded clips of training seeds."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = Field(default="stop_and_go", description="catalogue name or YAML path of the recorded clips")
    seeds: list[int] = Field(min_length=1, description="training seeds >= 10000, one recorded clip each")
    frames: int | None = Field(
        default=None, gt=0, description="frames per recorded clip (default: the scenario's duration)"
    )
    episodes: int = Field(default=150, gt=0, description="REINFORCE episodes over the recordings")
    V: float = Field(default=DEFAULT_RUN_V, ge=0.0, description="V of the reward V P + Q b (Table 6)")
    platform_scale: float | None = Field(
        default=None,
        gt=0.0,
        description="model latency multiplier (> 1 emulates slower hardware); default: 24 x 15 / camera fps, as in run",
    )
    seed: int = Field(default=0, description="seed of initialisation and sampling")

    @field_validator("seeds")
    @classmethod
    def _training_seeds(cls, seeds: list[int]) -> list[int]:
        bad = [s for s in seeds if s < TRAIN_SEED_MIN]
        if bad:
            raise ValueError(f"policies train on training seeds >= {TRAIN_SEED_MIN} (docs/design.md §3), got {bad}")
        return seeds
