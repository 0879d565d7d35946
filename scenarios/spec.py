"""Typed scenario specification (pydantic). Unknown or misspelt fields are errors that name them."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from scenarios.compute import ComputeSpec, compute_of

VehicleCategory = Literal["car", "truck", "bus"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class RoadSpec(_Strict):
    """highway-env road and traffic-count settings, passed into the env's config."""

    lanes_count: int = Field(4, ge=1, le=8, description="Lanes (highway-v0 only)")
    vehicles_count: int = Field(
        30, ge=0, le=400, description="Other vehicles at reset (with recycling: inside the window)"
    )
    vehicles_density: float = Field(1.0, gt=0.0, le=10.0, description="highway-v0 spacing factor")


class SpeedSegment(_Strict):
    """Hold the target ``speed`` [m/s] for ``duration`` [s]."""

    speed: float = Field(..., ge=0.0, le=40.0)
    duration: float = Field(..., gt=0.0)


class ScaleSegment(_Strict):
    """Scale every traffic vehicle's nominal target speed by ``scale`` for ``duration`` [s]."""

    scale: float = Field(..., ge=0.0, le=2.0)
    duration: float = Field(..., gt=0.0)


class TrafficSpec(_Strict):
    """Other vehicles: nominal speeds, class mix, optional speed profile and recycling."""

    speed_range: tuple[float, float] = Field((20.0, 26.0), description="Nominal speeds [m/s]")
    class_mix: dict[VehicleCategory, float] = Field(
        default_factory=lambda: {"car": 0.8, "truck": 0.15, "bus": 0.05},
        description="Relative frequency of each vehicle class",
    )
    speed_profile: tuple[ScaleSegment, ...] = Field(
        (), description="Piecewise scale of nominal speeds; empty = constant"
    )
    recycle: bool = Field(
        True, description="Keep traffic around the ego: vehicles leaving the window respawn at its far edge"
    )
    ego_lane_clear_ahead: float = Field(
        0.0, ge=0.0, description="Keep the ego's lane free of spawned traffic this far ahead [m]"
    )
    window_behind: float = Field(100.0, gt=0.0, description="Recycling window behind the ego [m]")
    window_ahead: float = Field(300.0, gt=0.0, description="Recycling window ahead of the ego [m]")

    @model_validator(mode="after")
    def _check(self) -> TrafficSpec:
        lo, hi = self.speed_range
        if not 0.0 <= lo <= hi <= 40.0:
            raise ValueError(f"traffic.speed_range must satisfy 0 <= min <= max <= 40 m/s, got {self.speed_range}")
        if not self.class_mix or any(w < 0 for w in self.class_mix.values()) or sum(self.class_mix.values()) <= 0:
            raise ValueError("traffic.class_mix needs non-negative weights with a positive sum")
        return self


class EgoSpec(_Strict):
    """Ego speed profile: piecewise target speeds, ramped at comfortable acceleration limits."""

    profile: tuple[SpeedSegment, ...] = Field(..., min_length=1)
    initial_speed: float = Field(20.0, ge=0.0, le=40.0, description="[m/s]")
    max_acceleration: float = Field(3.0, gt=0.0, le=10.0, description="Ramp limit speeding up [m/s^2]")
    max_deceleration: float = Field(4.0, gt=0.0, le=10.0, description="Ramp limit slowing down [m/s^2]")
    lane_id: int | None = Field(None, ge=0, description="Initial lane (highway-v0); None = random")
    loop: bool = Field(True, description="Repeat the profile when it ends")


class CameraSpec(_Strict):
    """Ego-mounted camera. Mount (x forward, y left, z up) [m] from the ego centre on the ground."""

    fps: float = Field(15.0, gt=0.0, le=120.0, description="Frames per second = simulation ticks per second")
    width: int = Field(640, gt=0, le=4096, description="[px]")
    height: int = Field(384, gt=0, le=4096, description="[px]")
    hfov_deg: float = Field(70.0, gt=1.0, lt=170.0, description="Horizontal field of view [deg]")
    mount: tuple[float, float, float] = Field((1.0, 0.0, 1.4), description="[m] in the ego frame")
    pitch_deg: float = Field(2.0, ge=-30.0, le=45.0, description="Downward pitch [deg]")
    near: float = Field(0.3, gt=0.0, description="Near clip [m]")
    far: float = Field(250.0, gt=0.0, description="Far clip / render range [m]")

    @model_validator(mode="after")
    def _check(self) -> CameraSpec:
        if self.far <= self.near:
            raise ValueError(f"camera.far ({self.far}) must exceed camera.near ({self.near})")
        return self


class ExposureSpec(_Strict):
    """Exposure gain varying smoothly over time: gain = base * (1 + amplitude * sin(2 pi t / period))."""

    base: float = Field(1.0, gt=0.0, le=4.0)
    amplitude: float = Field(0.0, ge=0.0, lt=1.0)
    period: float = Field(10.0, gt=0.0, description="[s]")


class LightingSpec(_Strict):
    """Sun direction and shading coefficients handed to the renderer."""

    sun_azimuth_deg: float = Field(40.0)
    sun_elevation_deg: float = Field(50.0, ge=0.0, le=90.0)
    ambient: float = Field(0.6, ge=0.0, le=1.0)
    diffuse: float = Field(0.5, ge=0.0, le=1.0)
    specular: float = Field(0.05, ge=0.0, le=1.0)


class SensorSpec(_Strict):
    """Image-space sensor effects, applied after rendering (ground truth is unaffected)."""

    noise_sigma: float = Field(0.0, ge=0.0, le=64.0, description="Gaussian noise std [8-bit levels]")
    motion_blur_shutter: float = Field(
        0.0,
        ge=0.0,
        le=1.0,
        description="Exposure time as a fraction of the frame interval; blur length = this x image motion",
    )
    motion_blur_samples: int = Field(5, ge=2, le=32)
    exposure: ExposureSpec = Field(default_factory=ExposureSpec)
    lighting: LightingSpec = Field(default_factory=LightingSpec)


class GroundTruthSpec(_Strict):
    """Floors below which an object is labelled ``ignore`` (COCO iscrowd)."""

    min_box_height_px: float = Field(6.0, ge=0.0, description="Visible box height floor [px]")
    min_visible_fraction: float = Field(0.1, ge=0.0, le=1.0)


class LaneChangeSpec(_Strict):
    """A scripted lane change: when a trigger that is set is met (whichever comes first), the vehicle
    steers into ``to_lane`` with highway-env's lane-keeping controller (a few seconds)."""

    to_lane: int = Field(..., ge=-7, le=7, description="the lane it moves to, relative to the ego's (0: the ego's)")
    at_s: float | None = Field(None, ge=0.0, description="start at this time [s]")
    ego_ttc_s: float | None = Field(
        None,
        ge=0.0,
        description="start when the ego's time-to-collision with it (longitudinal gap over closing speed) falls to "
        "this [s] (a cut-in)",
    )
    ahead_ttc_s: float | None = Field(
        None, gt=0.0, description="start when its own time-to-collision with the vehicle ahead of it falls to this [s]"
    )

    @model_validator(mode="after")
    def _has_trigger(self) -> LaneChangeSpec:
        if self.at_s is None and self.ego_ttc_s is None and self.ahead_ttc_s is None:
            raise ValueError("lane_change needs a trigger: at_s, ego_ttc_s or ahead_ttc_s")
        return self


class LeadSpec(_Strict):
    """A scripted vehicle ahead of the ego: ``gap`` [m] bumper to bumper at t = 0 (along the road),
    in the lane ``lane`` relative to the ego's, ``lateral_offset`` [m] from that lane's centre, then
    the piecewise target speeds of ``profile``, reached within the acceleration limits (no IDM, no
    lane change of its own: it brakes as hard as scripted whatever follows it, and changes lane only
    when its ``lane_change`` says)."""

    gap: float = Field(40.0, gt=2.0, le=200.0, description="[m] from the ego's front to its rear")
    lane: int = Field(0, ge=-7, le=7, description="its lane at t = 0, relative to the ego's (0: the ego's lane)")
    lateral_offset: float = Field(
        0.0, ge=-2.0, le=2.0, description="[m] from its lane's centre, to the ego's left (positive) or right"
    )
    lane_change: LaneChangeSpec | None = None
    initial_speed: float = Field(20.0, ge=0.0, le=40.0, description="[m/s]")
    profile: tuple[SpeedSegment, ...] = Field(..., min_length=1)
    max_acceleration: float = Field(2.0, gt=0.0, le=10.0, description="[m/s^2]")
    max_deceleration: float = Field(6.0, gt=0.0, le=10.0, description="[m/s^2]")
    category: VehicleCategory = "car"
    loop: bool = Field(False, description="Repeat the profile when it ends")


class CriteriaSpec(_Strict):
    """Pass/fail criteria of a closed-loop run (``flowdet test-scenarios``); None = not checked.

    Time-to-collision and headway are taken against the true leader in the ego's lane, headway only
    while the ego moves faster than 1 m/s; recall is per regime, at the time results are available.
    """

    no_collision: bool = True
    min_ttc_s: float | None = Field(1.5, gt=0.0, description="lowest time-to-collision allowed [s]")
    min_headway_s: float | None = Field(None, gt=0.0, description="lowest time gap to the leader allowed [s]")
    min_gap_m: float | None = Field(None, gt=0.0, description="lowest bumper gap to the leader allowed [m]")
    max_queue_mean: float | None = Field(None, gt=0.0, description="highest time-average backlog allowed [frames]")
    max_queue_max: float | None = Field(None, gt=0.0, description="highest backlog allowed [frames]")
    min_recall: dict[Literal["overall", "stopped", "moving", "transition"], float] = Field(
        default_factory=dict, description="lowest timely recall allowed per regime"
    )

    @model_validator(mode="after")
    def _checks_something(self) -> CriteriaSpec:
        limits = (self.min_ttc_s, self.min_headway_s, self.min_gap_m, self.max_queue_mean, self.max_queue_max)
        if not self.no_collision and all(v is None for v in limits) and not self.min_recall:
            raise ValueError(
                "criteria check nothing (no_collision is false, every limit null); set one, or remove the section"
            )
        return self


class ScenarioSpec(_Strict):
    """One scenario: env, traffic, ego profile, camera, sensor effects, duration and seed."""

    name: str = Field(..., min_length=1)
    description: str = ""
    env_id: Literal["highway-v0", "merge-v0", "merge-v1", "roundabout-v0", "roundabout-v1"] = "highway-v0"
    road: RoadSpec = Field(default_factory=RoadSpec)
    traffic: TrafficSpec = Field(default_factory=TrafficSpec)
    ego: EgoSpec
    camera: CameraSpec = Field(default_factory=CameraSpec)
    sensor: SensorSpec = Field(default_factory=SensorSpec)
    ground_truth: GroundTruthSpec = Field(default_factory=GroundTruthSpec)
    duration: float = Field(30.0, gt=0.0, description="Clip length [s]")
    seed: int = Field(0, ge=0, description="Default seed; evaluation seeds are < 10000")
    lead: LeadSpec | None = Field(None, description="A scripted vehicle ahead of the ego (highway-v0)")
    scripted: tuple[LeadSpec, ...] = Field(
        (), description="More scripted vehicles (highway-v0): a car parked behind the lead, a cut-in from the next lane"
    )
    criteria: CriteriaSpec | None = Field(None, description="Closed-loop pass/fail criteria")
    compute: ComputeSpec = Field(
        default_factory=ComputeSpec,
        description="The platform's compute over time: steady, bursty or throttled, by name or with parameters "
        "(scenarios/compute.py)",
    )

    @field_validator("compute", mode="before")
    @classmethod
    def _compute_by_name(cls, value):
        return compute_of(value) if isinstance(value, str) or value is None else value

    @model_validator(mode="after")
    def _check_recycling(self) -> ScenarioSpec:
        if self.traffic.recycle and self.env_id != "highway-v0":
            raise ValueError(
                f"traffic.recycle is only supported on highway-v0 (env_id is {self.env_id}); set it to false"
            )
        for where, vehicle in self.scripted_vehicles():
            if self.env_id != "highway-v0":
                raise ValueError(f"{where} is only supported on highway-v0 (env_id is {self.env_id})")
            if vehicle.lane == 0 and self.road.vehicles_count and self.traffic.ego_lane_clear_ahead < vehicle.gap + 20:
                raise ValueError(
                    f"{where}: traffic.ego_lane_clear_ahead ({self.traffic.ego_lane_clear_ahead} m) must exceed "
                    f"{where}.gap + 20 m, or spawned traffic sits between"
                )
        return self

    def scripted_vehicles(self) -> list[tuple[str, LeadSpec]]:
        """(field name, spec) of every scripted vehicle: ``lead``, then ``scripted[i]``."""
        lead = [("lead", self.lead)] if self.lead is not None else []
        return lead + [(f"scripted[{i}]", v) for i, v in enumerate(self.scripted)]

    @model_validator(mode="after")
    def _check_lane(self) -> ScenarioSpec:
        lane, lanes = self.ego.lane_id, self.road.lanes_count
        if lane is not None and self.env_id == "highway-v0" and lane >= lanes:
            raise ValueError(f"ego.lane_id ({lane}) must be below road.lanes_count ({lanes}): lanes are 0..{lanes - 1}")
        for where, vehicle in self.scripted_vehicles():
            changes = [vehicle.lane] + ([vehicle.lane_change.to_lane] if vehicle.lane_change else [])
            if any(offset != 0 for offset in changes) and lane is None:
                raise ValueError(f"{where}: a vehicle outside the ego's lane needs ego.lane_id")
            bad = [offset for offset in changes if lane is not None and not 0 <= lane + offset < lanes]
            if bad:
                raise ValueError(
                    f"{where}: lane offset {bad[0]} from ego.lane_id {lane} is off the road (lanes 0..{lanes - 1})"
                )
        return self

    @property
    def frame_count(self) -> int:
        """Frames in a full clip: duration x fps."""
        return max(1, round(self.duration * self.camera.fps))

    def identity(self, seed: int | None) -> dict:
        """What a result was made from, for its summary: name, the seed used, camera 'WxH' [px], fps [frames/s]."""
        return {
            "name": self.name,
            "seed": self.seed if seed is None else int(seed),
            "camera": f"{self.camera.width}x{self.camera.height}",
            "fps": self.camera.fps,
        }

    def with_overrides(self, **sections: dict) -> ScenarioSpec:
        """A validated copy with some fields replaced, e.g. ``camera={"width": 320}``."""
        data = self.model_dump()
        for key, value in sections.items():
            if isinstance(value, dict) and isinstance(data.get(key), dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return ScenarioSpec.model_validate(data)
