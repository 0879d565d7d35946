"""Simulated camera clips: scenario simulation + renderer + ground truth -> Frames."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator

import numpy as np

from flowdet_plugin.common.camera_size import check_frame_size
from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.sources.frames import assemble_frame
from flowdet_plugin.sources.regimes import CHANGE_MARGIN, regime_at
from flowdet_plugin.sources.world import ScenarioWorld, Tick
from flowdet_plugin.types import Frame, GroundTruthObject, SimSnapshot
from renderers import CameraRig, RenderOutput
from renderers.flow import rigid_flow, vehicle_poses
from renderers.ground_truth import IgnoreFloors, extract_ground_truth
from renderers.sensor_effects import SensorEffects
from scenarios.simulation import ScenarioSimulation
from scenarios.spec import ScenarioSpec

# Motion blur follows the ground-truth flow of every 2nd pixel each way (a quarter of the points), each held over
# its 2x2 block: blur smears a pixel over its motion, and a half-pixel shift of where a vehicle's motion starts
# moves nothing a detector sees. The forward flow a Frame carries is every pixel's.
BLUR_FLOW_STEP = 2


def camera_rig(spec: ScenarioSpec) -> CameraRig:
    """The renderer's camera rig from the scenario's camera section."""
    c = spec.camera
    return CameraRig(
        width=c.width,
        height=c.height,
        hfov_deg=c.hfov_deg,
        mount=tuple(c.mount),
        pitch_deg=c.pitch_deg,
        near=c.near,
        far=c.far,
    )


def sensor_effects(spec: ScenarioSpec) -> SensorEffects:
    """The sensor effects from the scenario's sensor section."""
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
    """One rendered Frame of a simulation state: image with sensor effects, depth, ids, ground truth.

    The work falls in two halves that can run in different processes: ``render`` (and the ground
    truth of the render, ``ground_truth``) needs the simulation and the renderer; ``finish`` (motion
    blur from the ground-truth flow, exposure, noise) needs only the render and the two states.
    """

    def __init__(self, spec: ScenarioSpec) -> None:
        self.spec, self.rig, self.effects = spec, camera_rig(spec), sensor_effects(spec)
        self.floors = IgnoreFloors(spec.ground_truth.min_box_height_px, spec.ground_truth.min_visible_fraction)

    def flow_between(self, out, snap: SimSnapshot, other: SimSnapshot, *, step: int = 1) -> np.ndarray:
        """Ground-truth flow [px] of the rendered ``out`` (state ``snap``) towards state ``other``; ``step`` > 1: of
        every ``step``-th pixel each way, each value held over its ``step`` x ``step`` block (the flow that drives
        motion blur)."""
        flow = rigid_flow(
            out.depth,
            out.instance_ids,
            out.camera,
            camera_b=self.rig.camera_model(other.ego),
            poses_a=vehicle_poses(snap.vehicles),
            poses_b=vehicle_poses(other.vehicles),
            step=step,
        )
        if step == 1:
            return flow
        h, w = out.depth.shape
        return np.repeat(np.repeat(flow, step, axis=0), step, axis=1)[:h, :w]

    @staticmethod
    def render(renderer, sim: ScenarioSimulation, snap: SimSnapshot) -> tuple[RenderOutput, dict]:
        """The clean render of ``snap`` and the scenario's extras for its Frame."""
        extras = {
            "ego_target_speed": round(sim.ego_command.profile_target(snap.t), 4),
            "ego_limited_by_leader": bool(sim.limited_by_leader),
        }
        return renderer.render(snap), extras

    def ground_truth(self, out: RenderOutput, snap: SimSnapshot) -> list[GroundTruthObject]:
        """The objects of the render ``out`` of ``snap``: boxes, visibility, distance, motion."""
        return extract_ground_truth(
            out.camera, snap.ego, out.vehicles, instance_ids=out.instance_ids, floors=self.floors
        )

    def finish(
        self,
        out: RenderOutput,
        snap: SimSnapshot,
        previous: SimSnapshot | None,
        *,
        index: int,
        seed: int,
        rng: np.random.Generator,
        extras: dict,
        objects: list[GroundTruthObject] | None,
        clock: StageClock | None = None,
    ) -> Frame:
        """The Frame of the render ``out`` of ``snap`` with its ``objects`` (extracted here if None; no regime
        label, no forward flow): sensor effects (``rng`` draws the noise, in frame order); ``clock`` times it."""
        clock = clock or StageClock()
        if objects is None:
            with clock("ground_truth"):
                objects = self.ground_truth(out, snap)
        with clock("ground_truth_flow"):
            motion = self.effects.needs_motion and previous
            backward = self.flow_between(out, snap, previous, step=BLUR_FLOW_STEP) if motion else None
        with clock("sensor_effects"):
            rgb = self.effects.apply(out.rgb, snap.t, rng, backward_flow=backward)
        return assemble_frame(
            out, snap, index, scenario=self.spec.name, seed=seed, rgb=rgb, extras=extras, objects=objects
        )


class SimulatedClip:
    """Frames of ``spec`` run with ``seed``: ``frames`` of them (default: the scenario's duration).

    Frames come out in order, each with its regime label (which looks 1 s ahead) and, with
    ``with_flow``, the ground-truth forward flow to the next frame. ``frame_step`` > 1 renders only
    every ``frame_step``-th simulation tick (training data: consecutive frames are near-duplicates);
    the simulation still runs every tick, so frame indices and times stay those of the full clip.

    ``render_process``: the simulation and the renderer run in a second process, ahead of the caller
    (``sources/render_process.py``); the sensor effects stay here, and the ground truth goes to whichever
    side is not the slower (``GroundTruthBalance``). The frames are the same either way, byte for byte.
    """

    def __init__(
        self,
        spec: ScenarioSpec,
        seed: int | None = None,
        frames: int | None = None,
        *,
        renderer: str = "tiny",
        with_flow: bool = False,
        frame_step: int = 1,
        render_process: bool = False,
    ) -> None:
        if frames is not None and frames <= 0:
            raise ValueError(f"frames must be positive, got {frames}")
        if frame_step < 1:
            raise ValueError(f"frame_step must be >= 1, got {frame_step}")
        try:
            check_frame_size(spec.camera.width, spec.camera.height)
        except ValueError as exc:
            raise ValueError(f"scenario {spec.name}: camera.width x camera.height: {exc}") from None
        self.frame_step = int(frame_step)
        self.spec = spec
        self.seed = spec.seed if seed is None else int(seed)
        self.frames = spec.frame_count if frames is None else int(frames)
        self.renderer_name = renderer
        self.with_flow = with_flow
        self.render_process = render_process
        self.maker = FrameMaker(spec)
        self.body_count = 0  # pybullet bodies after the latest rendered frame
        self.clock = StageClock()  # wall time per stage, in whichever process the stage ran

    @property
    def rendered_count(self) -> int:
        """Frames this clip yields."""
        return -(-self.frames // self.frame_step)

    @property
    def horizon(self) -> int:
        """Ticks simulated past the last frame: the regime label's look-ahead."""
        return int(round(CHANGE_MARGIN * self.spec.camera.fps))

    def __iter__(self) -> Iterator[Frame]:
        if self.render_process:
            from flowdet_plugin.sources.render_process import remote_ticks

            yield from self._frames(remote_ticks(self))
        else:
            yield from self._frames(self.ticks())

    def drawn(self, index: int) -> bool:
        """Whether simulation tick ``index`` is rendered as a frame (inside the clip, on the ``frame_step``)."""
        return index < self.frames and index % self.frame_step == 0

    def ticks(self, ground_truth: Callable[[], bool] = lambda: True) -> Iterator[Tick]:
        """The world's half: each tick's state to the end of the look-ahead; drawn ones rendered, with their
        ground truth while ``ground_truth()`` says so (else the camera's half extracts it)."""
        world = ScenarioWorld(self.spec, self.seed, self.maker, renderer=self.renderer_name)
        try:
            for index in range(self.frames + self.horizon + 1):
                yield world.tick(index, self.drawn(index), ground_truth())
                if index < self.frames + self.horizon:
                    world.step()
        finally:
            world.close()

    def _frames(self, ticks: Iterator[Tick]) -> Iterator[Frame]:
        """The camera's half: sensor effects per drawn tick, then forward flow and regime."""
        fps = self.spec.camera.fps
        rng = np.random.default_rng([self.seed, 31])
        speeds: list[float] = []
        pending: deque[Frame] = deque()
        previous: SimSnapshot | None = None
        waiting = None  # the latest drawn (frame, tick), until the next tick's state gives its forward flow
        for tick in ticks:
            self.clock.add(tick.seconds)
            if waiting is not None:
                frame, drawn = waiting
                if self.with_flow:
                    with self.clock("ground_truth_flow"):
                        frame.flow = self.maker.flow_between(drawn.out, drawn.snap, tick.snap)
                pending.append(frame)
                waiting = None
            if tick.index >= self.frames + self.horizon:
                break  # the final state: only the forward flow of the frame before needed it
            if tick.out is not None:
                frame = self.maker.finish(
                    tick.out,
                    tick.snap,
                    previous,
                    index=tick.index,
                    seed=self.seed,
                    rng=rng,
                    extras=tick.extras,
                    objects=tick.objects,
                    clock=self.clock,
                )
                self.body_count = tick.body_count
                waiting = (frame, tick)
            speeds.append(tick.snap.ego.speed)
            previous = tick.snap
            while pending and len(speeds) - 1 - pending[0].index >= self.horizon:
                ready = pending.popleft()
                ready.regime = regime_at(speeds, ready.index, fps)
                yield ready
        while pending:  # clips shorter than the look-ahead
            ready = pending.popleft()
            ready.regime = regime_at(speeds, ready.index, fps)
            yield ready
