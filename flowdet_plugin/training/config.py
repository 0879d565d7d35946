"""What ``flowdet train-detector`` does (``TrainConfig``), validated; its field descriptions are the
command line's help texts. Importing it loads no torch, simulator or renderer."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import BaseModel, ConfigDict, Field, field_validator

from scenarios.seeds import TRAIN_SEED_MIN

if TYPE_CHECKING:
    from flowdet_plugin.training.data import DataPlan

DATA_IMAGE_SIZE = (640, 384)  # (w, h) [px] the stored training images: the default camera


class TrainConfig(BaseModel):
    """Training run settings (validated; unknown fields are errors)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    model: str = Field("tiny", description="the detector design to train: tiny or complex")
    scenarios: tuple[str, ...] = Field(
        ("cruise", "dense_traffic", "jam", "lead_brake", "roundabout", "stop_and_go"),
        description="catalogue names of the training clips (default: the whole catalogue)",
    )
    seeds: tuple[int, ...] = Field(tuple(range(10000, 10010)), description="training seeds, all >= 10000")
    approach_seeds: tuple[int, ...] = Field(
        tuple(range(10000, 10040)),
        description="one approach scene (a stopped or slow vehicle closed on from 120-190 m; training/approach.py) "
        "per seed, all >= 10000",
    )
    approach_frame_step: int = Field(3, ge=1, description="keep one approach frame in this many")
    init: str | None = Field(None, description="start from these weights of the same design (a .safetensors path)")
    init_sha256: str | None = Field(None, description="the init file's digest (set by train_detector)")
    clip_frames: int = Field(240, gt=0, description="simulation ticks per clip")
    frame_step: int = Field(4, ge=1, description="keep one rendered frame in this many")
    epochs: int = Field(12, gt=0, description="passes over the training images")
    batch_size: int = Field(16, gt=0, description="images per step")
    lr: float = Field(2e-3, gt=0, description="peak learning rate of the cosine schedule")
    weight_decay: float = Field(5e-4, ge=0, description="AdamW weight decay")
    warmup_steps: int = Field(200, ge=0, description="steps of linear warm-up before the cosine schedule")
    ema_decay: float = Field(0.998, gt=0, lt=1, description="decay of the weights' exponential moving average")
    seed: int = Field(0, description="seed of initialisation, order and augmentation")
    max_images: int | None = Field(None, gt=0, description="train on the first N images only (smoke runs)")

    @field_validator("seeds", "approach_seeds")
    @classmethod
    def _training_seeds(cls, seeds: tuple[int, ...]) -> tuple[int, ...]:
        if seeds and min(seeds) < TRAIN_SEED_MIN:
            raise ValueError(f"detector training uses seeds >= {TRAIN_SEED_MIN} (docs/design.md §3)")
        return seeds

    def data_plan(self) -> DataPlan:
        """Which clips and approach scenes to render for this run, stored at ``DATA_IMAGE_SIZE``."""
        from flowdet_plugin.training.data import DataPlan  # the renderer's imports, only when training

        return DataPlan(
            scenarios=tuple(self.scenarios),
            seeds=tuple(self.seeds),
            frames=self.clip_frames,
            frame_step=self.frame_step,
            image_size=DATA_IMAGE_SIZE,
            approach_seeds=tuple(self.approach_seeds),
            approach_frame_step=self.approach_frame_step,
        )
