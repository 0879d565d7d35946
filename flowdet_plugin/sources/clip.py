"""Simulated camera clips: scenario simulation + renderer + ground truth -> Frames."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator

import numpy as np

from flowdet_plugin.sources.frames import assemble_frame
from flowdet_plugin.sources.regimes import CHANGE_MARGIN, regime_at
from flowdet_plugin.types import Frame, SimSnapshot
from renderers import CameraRig, Lighting, make_renderer
from renderers.flow import rigid_flow, vehicle_poses
from renderers.ground_truth import IgnoreFloors
from renderers.sensor_effects import SensorEffects
from scenarios.simulation import ScenarioSimulation
from scenarios.spec import ScenarioSpec


def camera_rig(spec: ScenarioSpec) -> CameraRig:
    c = spec.camera
    return CameraRig(c.width, c.height, c.hfov_deg, tuple(c.mount), c.pitch_deg, c.near, c.far)


def lighting(spec: ScenarioSpec) -> Lighting:
    return Lighting(**spec.sensor.lighting.model_dump())


def sensor_effects(spec: ScenarioSpec) -> SensorEffects:
    s = spec.sensor
    return SensorEffects(
        noise_sigma=s.noise_sigma,
        blur_shutter=s.motion_blur_shutter,
        blur_samples=s.motion_blur_samples,
        exposure_base=s.exposure.base,
        exposure_amplitude=s.exposure.amplitude,
        exposure_period=s.exposure.period,
    )


class FrameMaker:
    """One rendered Frame of a simulation state: image with sensor effects, depth, ids, ground truth."""

    def __init__(self, spec: ScenarioSpec) -> None:
        self.spec, self.rig, self.effects = spec, camera_rig(spec), sensor_effects(spec)
        self.floors = IgnoreFloors(spec.ground_truth.min_box_height_px, spec.ground_truth.min_visible_fraction)

    def flow_between(self, out, snap: SimSnapshot, other: SimSnapshot) -> np.ndarray:
        """Ground-truth flow [px] of the rendered ``out`` (state ``snap``) towards state ``other``."""
        return rigid_flow(
            out.depth,
            out.instance_ids,
            out.camera,
            self.rig.camera_model(other.ego),
            vehicle_poses(snap.vehicles),
            vehicle_poses(other.vehicles),
        )

    def frame(
        self,
        renderer,
        sim: ScenarioSimulation,
        snap: SimSnapshot,
        previous: SimSnapshot | None,
        index: int,
        seed: int,
        rng: np.random.Generator,
    ):
        """The Frame of ``snap`` (no regime label, no forward flow) and the renderer's output."""
        out = renderer.render(snap)
        backward = self.flow_between(out, snap, previous) if self.effects.needs_motion and previous else None
        extras = {
            "ego_target_speed": round(sim.ego_command.profile_target(snap.t), 4),
            "ego_limited_by_leader": bool(sim.limited_by_leader),
        }
        rgb = self.effects.apply(out.rgb, snap.t, rng, backward)
        frame = assemble_frame(out, snap, index, self.spec.name, seed, rgb, self.floors, extras=extras)
        return frame, out


class SimulatedClip:
    """Frames of ``spec`` run with ``seed``: ``frames`` of them (default: the scenario's duration).

    Frames come out in order, each with its regime label (which looks 1 s ahead) and, with
    ``with_flow``, the ground-truth forward flow to the next frame. ``frame_step`` > 1 renders only
    every ``frame_step``-th simulation tick (training data: consecutive frames are near-duplicates);
    the simulation still runs every tick, so frame indices and times stay those of the full clip.
    """

    def __init__(
        self,
        spec: ScenarioSpec,
        seed: int | None = None,
        frames: int | None = None,
        renderer: str = "tiny",
        with_flow: bool = False,
        frame_step: int = 1,
    ) -> None:
        if frames is not None and frames <= 0:
            raise ValueError(f"frames must be positive, got {frames}")
        if frame_step < 1:
            raise ValueError(f"frame_step must be >= 1, got {frame_step}")
        self.frame_step = int(frame_step)
        self.spec = spec
        self.seed = spec.seed if seed is None else int(seed)
        self.frames = spec.frame_count if frames is None else int(frames)
        self.renderer_name = renderer
        self.with_flow = with_flow
        self.maker = FrameMaker(spec)
        self.body_count = 0  # pybullet bodies after the latest rendered frame

    @property
    def rendered_count(self) -> int:
        """Frames this clip yields."""
        return -(-self.frames // self.frame_step)

    def __iter__(self) -> Iterator[Frame]:
        sim = ScenarioSimulation(self.spec, self.seed)
        renderer = make_renderer(self.renderer_name, sim.road_geometry, self.maker.rig, lighting(self.spec))
        try:
            yield from self._frames(sim, renderer)
        finally:
            renderer.close()
            sim.close()

    def _frames(self, sim: ScenarioSimulation, renderer) -> Iterator[Frame]:
        fps = self.spec.camera.fps
        horizon = int(round(CHANGE_MARGIN * fps))
        rng = np.random.default_rng([self.seed, 31])
        speeds: list[float] = []
        pending: deque[Frame] = deque()
        snap, previous = sim.snapshot(), None
        for index in range(self.frames + horizon):
            frame = None
            if index < self.frames and index % self.frame_step == 0:
                frame, out = self.maker.frame(renderer, sim, snap, previous, index, self.seed, rng)
                self.body_count = renderer.body_count
            sim.step()
            previous, following = snap, sim.snapshot()
            if frame is not None:
                if self.with_flow:
                    frame.flow = self.maker.flow_between(out, snap, following)
                pending.append(frame)
            speeds.append(snap.ego.speed)
            snap = following
            while pending and len(speeds) - 1 - pending[0].index >= horizon:
                ready = pending.popleft()
                ready.regime = regime_at(speeds, ready.index, fps)
                yield ready
        while pending:  # clips shorter than the look-ahead
            ready = pending.popleft()
            ready.regime = regime_at(speeds, ready.index, fps)
            yield ready
