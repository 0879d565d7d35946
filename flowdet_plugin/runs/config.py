"""What ``flowdet run`` and ``flowdet compare`` do, validated: ``PerceptionConfig`` (what both read: the
frames, the action set, the queue, the forecaster), ``RunConfig`` (one policy, on any frame source) and
``CompareConfig`` (many policies on frames with ground truth). Their field descriptions are the command
line's help texts. Importing it loads no simulator, renderer or detector."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from flowdet_plugin.common.camera_size import CameraSize, parse_camera_size
from flowdet_plugin.forecast.consumer import DEFAULT_FORECAST, ForecasterName
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, ActionSetName, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY, default_V
from flowdet_plugin.selection.latency import LatencySource
from flowdet_plugin.selection.operating_point import Platform
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeName, ComputeSpec, compute_of
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.spec import ScenarioSpec


class PerceptionConfig(BaseModel):
    """What ``run`` and ``compare`` both read: the frames, the action set, the queue and the forecaster; every
    field has an embedded default."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    sources: ClassVar[tuple[str, ...]] = ("clip",)  # the fields naming frames other than a render
    scenario: str = Field(default="stop_and_go", description="catalogue name or YAML path")
    seed: int | None = Field(
        default=None, ge=0, le=EVAL_SEED_MAX, description="held-out seed (default: the scenario's)"
    )
    frames: int | None = Field(default=None, gt=0, description="frames to run (default: the scenario's duration)")
    actions: ActionSetName = Field(
        default=DEFAULT_ACTION_SET,
        description="action set: paper (odn, hybrid: the paper's pair), sizes (odn at 320x192, 480x288, 640x384 and "
        "800x480) or full (the sizes, hybrid and complex); selection/action_sets.py",
    )
    scheduler: SchedulerName = Field(
        default=DEFAULT_SCHEDULER,
        description="fifo (the paper's queue: every frame in order on a pipelined processor, b frames in flight) or "
        "latest (a real-time stack: the newest frame when the processor frees, the overtaken ones skipped)",
    )
    compute: ComputeName | None = Field(
        default=None,
        description="the platform's compute over time: steady, bursty (every 6 s, 2 s at 1.8x slower) or throttled "
        "(a ramp to 1.5x); scenarios/compute.py (default: the scenario's compute section, steady for a video or "
        "images)",
    )
    platform_scale: float | None = Field(
        default=None,
        gt=0.0,
        description="model latency multiplier (> 1 emulates slower hardware); default: 24 x 15 / camera fps, which "
        "keeps ODN's queue load at 0.90 at any frame rate (selection/operating_point.py)",
    )
    V: float | None = Field(
        default=None,
        ge=0.0,
        description="Lyapunov trade-off; default the policy's (lyapunov_timely 3, the others 0.1; the paper's 90 "
        "never switches within a clip here)",
    )
    queue_capacity: float | None = Field(
        default=300.0, gt=0.0, description="frames buffered before the oldest are dropped"
    )
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)
    size: CameraSize | None = Field(default=None, description="camera WxH [px] instead of the scenario's, e.g. 320x192")
    fps: float | None = Field(
        default=None,
        gt=0.0,
        le=120.0,
        description="camera frames per second instead of the scenario's (the duration stays)",
    )
    platform: Platform = Field(
        default="measured-here",
        description="latency profile: measured-here (this machine, scaled to the camera), paper-cpu (ODN 67 ms, "
        "Hybrid 133 ms) or paper-gpu (55 / 83 ms)",
    )
    render_process: bool = Field(
        default=True,
        description="simulate and render in a second process, a few frames ahead of perception (the same outputs, "
        "byte for byte); false: everything in this process",
    )
    forecast: ForecasterName = Field(
        default=DEFAULT_FORECAST,
        description="forecast each result to the time it is used, on the consumer (not the detector's queue): flow "
        "(the flow inside each box: Hybrid's own, else half-size DIS), kalman (a tracker over results) or none",
    )
    clip: str | None = Field(
        default=None,
        description="a folder `flowdet render` wrote: run on its frames and ground truth instead of rendering",
    )
    detector: str | None = Field(
        default=None,
        description="your own detector in place of ODN's network (what the odn, hybrid and odn_* actions run): a "
        ".onnx model with its .layout.json beside it, FILE.py:Class or package.module:Class; its latency is timed "
        'against ours at first use and cached (docs/detectors.md, "Your own detector")',
    )

    @field_validator("detector")
    @classmethod
    def _detector_ref(cls, value: str | None) -> str | None:
        """A user's detector as its reference spells it (files as absolute paths: a sweep's worker finds them)."""
        if value is None:
            return None
        from flowdet_plugin.detectors.user import parse_detector_ref  # loads torch: only when a detector is given

        return parse_detector_ref(value, argument=None).spelled

    @model_validator(mode="after")
    def _one_source(self) -> PerceptionConfig:
        given = [k for k in self.sources if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give one frame source, not {' and '.join(given)}")
        fixed = {"clip": ("seed", "size", "fps"), "video_file": ("seed", "size"), "images": ("seed", "size")}
        for name in fixed.get(given[0], ()) if given else ():
            if getattr(self, name) is not None:
                raise ValueError(f"{name}: the frames of {given[0]} are already made; it cannot change them")
        if given and "scenario" in self.model_fields_set:
            raise ValueError(f"scenario: give a scenario or {given[0]}, not both")
        return self

    def inputs(self) -> list[Path]:
        """The files or folders the frames are read from (none for a render)."""
        return [Path(getattr(self, k)) for k in self.sources if getattr(self, k) is not None]

    def frame_source(self):
        """The frames to run on, and what the run records of them (``FrameSourceInfo``)."""
        from flowdet_plugin.sources.choice import open_frames  # the simulator's imports, only when run

        return open_frames(
            **{k: getattr(self, k) for k in self.sources},
            scenario=self.scenario_spec,
            seed=self.seed,
            frames=self.frames,
            fps=self.fps,
            render_process=self.render_process,
        )

    def compute_for(self, info) -> ComputeSpec:
        """The compute profile in force: ``compute`` as given, else the frames' scenario's (steady without one;
        ``info``: the frames' ``FrameSourceInfo``)."""
        return info.compute if self.compute is None else compute_of(self.compute)

    def V_for(self, policy: str) -> float:
        """V as given, else ``policy``'s default (``selection.config.default_V``)."""
        return default_V(policy) if self.V is None else self.V

    def scenario_spec(self) -> ScenarioSpec:
        """The scenario, with the camera size and frame rate replaced where ``size`` / ``fps`` are given."""
        spec = load_scenario(self.scenario)
        camera = {}
        if self.size is not None:
            camera["width"], camera["height"] = parse_camera_size(self.size)
        if self.fps is not None:
            camera["fps"] = self.fps  # the duration stays: frames = duration x fps
        return spec.with_overrides(camera=camera) if camera else spec


class RunConfig(PerceptionConfig):
    """What ``flowdet run`` does: one policy, on a render, a clip, a video or images."""

    sources: ClassVar[tuple[str, ...]] = ("clip", "video_file", "images")

    policy: str = Field(default=DEFAULT_POLICY, description="the policy choosing each frame's action")
    latency: LatencySource = Field(
        default="model",
        description="latency charged to the queue: model (the calibrated profile: reproducible) or measured (this "
        "machine's wall clock)",
    )
    video: bool = Field(default=True, description="write annotated.mp4")
    video_file: str | None = Field(default=None, description="a video file: frames without ground truth")
    images: str | None = Field(default=None, description="a folder of images: frames without ground truth")

    @property
    def V_used(self) -> float:
        """V as given, else the policy's default."""
        return self.V_for(self.policy)


class CompareConfig(PerceptionConfig):
    """The policies to compare on one recording of frames with ground truth (a render or a clip), charged
    the model latency."""

    policies: list[str] | None = Field(
        default=None,
        min_length=1,
        description="the policies to compare (default: each action alone, lyapunov, lyapunov_timely, "
        "lyapunov_function, literal, and reinforce for the paper's pair: the shipped policy knows two actions)",
    )

    def policy_names(self) -> list[str]:
        """``policies`` as given, else every action of the set alone and then the rules."""
        if self.policies is not None:
            return self.policies
        rules = [
            "lyapunov",
            "lyapunov_timely",
            "lyapunov_function",
            "literal",
            *(["reinforce"] if self.actions == "paper" else []),
        ]
        return [*(a.name for a in action_set(self.actions)), *rules]
