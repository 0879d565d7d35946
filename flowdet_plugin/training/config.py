"""What ``flowdet train-detector``, ``eval-detector`` and ``dataset`` do (``TrainConfig``, ``EvalConfig``,
``DatasetConfig``), validated; their field descriptions are the command line's help texts. Importing it
loads no torch, simulator or renderer."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from flowdet_plugin.common.camera_size import CameraSize
from scenarios.seeds import EVAL_SEED_MAX, TRAIN_SEED_MIN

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


def _held_out(seeds: list[int] | None) -> list[int] | None:
    if seeds and max(seeds) > EVAL_SEED_MAX:
        raise ValueError(f"evaluation uses held-out seeds < {EVAL_SEED_MAX + 1} (docs/design.md §3), got {max(seeds)}")
    return seeds


class EvalConfig(BaseModel):
    """A detector scored on held-out clips (and, with ``range_seeds``, the range probe)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    model: str = Field(
        "tiny", description="tiny, complex, a .safetensors file, a .onnx model (with .layout.json) or FILE.py:Class"
    )
    scenarios: list[str] = Field(["stop_and_go", "cruise"], min_length=1, description="scenario names or YAML paths")
    seeds: list[int] | None = Field(
        None, min_length=1, description="held-out seeds < 10000 (default: each scenario's own)"
    )
    frames: int | None = Field(None, gt=0, description="frames per clip (default: the scenario's duration)")
    c_th: float = Field(0.5, gt=0.0, le=1.0, description="confidence threshold for precision / recall")
    input_sizes: list[CameraSize] | None = Field(
        None,
        min_length=1,
        description="network input WxH instead of the trained one, e.g. 800x480; several: one pass over the frames, "
        "one folder per size",
    )
    range_seeds: list[int] | None = Field(
        None,
        min_length=1,
        description="also run the range probe (a stationary car closed on from 200 m at 80 km/h on an empty road) "
        "on these held-out seeds; writes range.json",
    )
    device: str | None = Field(None, description="cpu or cuda (default: cuda when present)")
    numerics: Literal["exact", "native"] = Field(
        "exact",
        description="exact: the integer network, the same on every CPU (what runs and suites use); native: the "
        "float32 network as deployed",
    )

    _seeds_held_out = field_validator("seeds", "range_seeds")(_held_out)


class DatasetConfig(BaseModel):
    """COCO + YOLO data of rendered clips: every scenario at every seed."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenarios: list[str] | None = Field(None, description="scenario names or YAML paths (default: the whole catalogue)")
    seeds: list[int] = Field(list(range(10000, 10002)), min_length=1, description="one clip of each scenario per seed")
    split: Literal["train", "eval"] = Field("train", description="train: seeds >= 10000; eval: held-out seeds < 10000")
    frames: int = Field(150, gt=0, description="frames per clip")
    renderer: str = Field("tiny", description="tiny (CPU) or egl (GPU)")

    @model_validator(mode="after")
    def _seeds_of_the_split(self) -> DatasetConfig:
        if self.split == "train" and min(self.seeds) < TRAIN_SEED_MIN:
            raise ValueError(
                f"seeds: training data uses seeds >= {TRAIN_SEED_MIN} (docs/design.md §3), got {min(self.seeds)}"
            )
        if self.split == "eval" and max(self.seeds) > EVAL_SEED_MAX:
            raise ValueError(f"seeds: evaluation data uses seeds < {EVAL_SEED_MAX + 1}, got {max(self.seeds)}")
        return self
