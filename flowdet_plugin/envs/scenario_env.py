"""Catalogue scenarios as gymnasium environments with flowdet's perception on every step.

``gym.make("flowdet/stop_and_go-v0")`` (after ``import flowdet_plugin.envs``) gives a ``ScenarioEnv``:

- **observation**: the ego camera image (HxWx3 uint8, the scenario's camera, sensor effects on);
- **action**: the ego's target speed [m/s], ``Box(0, 40, (1,))``. It replaces the scenario's speed
  profile *and* its ground-truth leader guard, so a controller that misses the leader crashes.
  ``info["profile_speed"]`` is what the scripted scenario would command now; passing it back
  drives the scripted profile (without the guard);
- **reward**: progress, ego speed / 40 m/s per step; -1 and ``terminated`` on a collision;
- **truncated** after the scenario's duration (``frames`` overrides it);
- ``reset``'s ``info["flowdet_operating_point"]`` (the key ``FlowDetPerception`` uses too; the older
  ``info["operating_point"]`` holds the same for one more release): the platform scale (by default
  following the camera fps) and each action's queue load a/b; the scenario's ``compute`` profile
  slows the platform over time;
- ``info["flowdet"]``: the frame's ground truth, detections, decision record and scores, as in
  ``FlowDetPerception``. Regimes are labelled causally (``CausalRegimes``): a running env cannot
  look one second ahead as recorded clips do;
- ``detector``: a user's detector in place of ODN's network (a ``.onnx`` model or ``FILE.py:Class``,
  ``detectors/user.py``), its latency timed against ours at first use and cached (``runs/user_detector.py``);
  ``env.detector`` then records its reference, digest and cost ratios; ``detector_cost="ours"`` keeps our
  latencies instead (a comparison that isolates the boxes).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from flowdet_plugin.envs.wrapper import perception_info
from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.runs.user_detector import DetectorCost, detector_setup
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET
from flowdet_plugin.selection.config import DEFAULT_POLICY, Action, default_V
from flowdet_plugin.selection.function_value import FunctionContext
from flowdet_plugin.selection.latency import LatencySource
from flowdet_plugin.selection.operating_point import Platform
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from flowdet_plugin.sources.clip import FrameMaker
from flowdet_plugin.sources.env_camera import CausalRegimes
from flowdet_plugin.sources.render_process import InProcessWorld, RenderProcessWorld
from flowdet_plugin.types import Decision, Detections, Frame
from scenarios.catalogue import load_scenario
from scenarios.simulation import EgoControl
from scenarios.spec import ScenarioSpec

MAX_SPEED = 40.0  # [m/s] top of the action space (highway-env's Vehicle.MAX_SPEED)


class ScenarioEnv(gym.Env):
    """A catalogue scenario (name, YAML path or spec) stepped one camera frame at a time; see the module docstring."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scenario: str | ScenarioSpec = "stop_and_go",
        policy: str = DEFAULT_POLICY,
        latency: LatencySource = "model",
        *,
        platform_scale: float | None = None,
        V: float | None = None,
        frames: int | None = None,
        render_mode: str | None = None,
        renderer: str = "tiny",
        device: str | None = None,
        scheduler: SchedulerName = DEFAULT_SCHEDULER,
        platform: Platform = "measured-here",
        actions: str | Sequence[Action] = DEFAULT_ACTION_SET,
        detector: str | None = None,
        detector_cost: DetectorCost = "measured",
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        if frames is not None and frames <= 0:
            raise ValueError(f"frames: expected a positive count, got {frames}")
        self.spec_ = scenario if isinstance(scenario, ScenarioSpec) else load_scenario(scenario)
        self.fps = float(self.spec_.camera.fps)
        self.frames = self.spec_.frame_count if frames is None else int(frames)
        self.render_mode, self.renderer_name = render_mode, renderer
        setup, self.detector = detector_setup(
            self.fps,
            detector=detector,
            V=default_V(policy) if V is None else V,
            platform_scale=platform_scale,
            platform=platform,
            actions=actions if isinstance(actions, str) else list(actions),
            device=device,
            detector_cost=detector_cost,
        )  # default scale: follows the camera fps
        selection, profile, self.operating_point = setup.selection, setup.profile, setup.point
        if self.operating_point.warning:
            warnings.warn(f"flowdet: {self.operating_point.warning}", stacklevel=2)
        compute = self.spec_.compute
        self.perception = PerceptionStep(
            selection,
            policy,
            latency,
            profile=profile,
            device=device,
            scheduler=scheduler,
            fps=self.fps,
            slowdown=None if compute.steady else compute.slowdown,
        )
        self.maker = FrameMaker(self.spec_)
        cam = self.spec_.camera
        self.observation_space = gym.spaces.Box(0, 255, (cam.height, cam.width, 3), np.uint8)
        self.action_space = gym.spaces.Box(0.0, MAX_SPEED, (1,), np.float32)
        self._world = None  # a InProcessWorld or RenderProcessWorld (sources/render_process.py)
        self.last_frame: Frame | None = None  # the latest step's Frame, Detections and Decision objects
        self.last_detections: Detections | None = None
        self.last_decision: Decision | None = None

    def _close_world(self) -> None:
        if self._world is not None:
            self._world.close()
        self._world = None

    def open_world(self, seed: int | None = None, render_process: bool = False):
        """Start a new episode's world (tick 0 waits in it) and return its handle: ``receive()`` a tick,
        ``request(EgoControl)`` the next. ``render_process``: in a second process, simulating and rendering
        the next tick while this one perceives the current (the closed-loop runner's schedule)."""
        self._close_world()
        self._seed = self.spec_.seed if seed is None else int(seed)
        world = RenderProcessWorld if render_process else InProcessWorld
        self._world = world(self.spec_, self._seed, self.maker, renderer=self.renderer_name)
        self._rng = np.random.default_rng([self._seed, 31])
        self._regimes = CausalRegimes(self.fps)
        self._previous, self._index = None, 0
        self.perception.reset()
        return self._world

    def frame_of(self, tick) -> Frame:
        """The Frame of the world's next tick: sensor effects (the noise drawn in frame order) and the causal regime."""
        frame = self.maker.finish(
            tick.out,
            tick.snap,
            self._previous,
            index=tick.index,
            seed=self._seed,
            rng=self._rng,
            extras=tick.extras,
            objects=tick.objects,
        )
        frame.regime = self._regimes(tick.snap.ego.speed)
        self._previous = tick.snap
        self._index += 1
        return frame

    def perceive(self, frame: Frame, context: FunctionContext | None = None) -> tuple[Detections, Decision]:
        """The perception step on ``frame`` (kept as ``last_*``); ``context``: what the driving function knows
        (``PerceptionStep``)."""
        dets, decision = self.perception(frame, context)
        self.last_frame, self.last_detections, self.last_decision = frame, dets, decision
        return dets, decision

    def _observe(self) -> tuple[np.ndarray, dict, object]:
        tick = self._world.receive()
        frame = self.frame_of(tick)
        dets, decision = self.perceive(frame)
        info = {
            "flowdet": perception_info(frame, dets, decision),
            "profile_speed": frame.extras["ego_target_speed"],
            "crashed": tick.truth["crashed"],
        }
        return frame.rgb, info, tick

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Opens a new episode's world and perceives tick 0 (``info`` also holds the operating point)."""
        super().reset(seed=seed)
        self.open_world(seed)
        obs, info, _ = self._observe()
        point = self.operating_point.model_dump()
        return obs, {**info, "flowdet_operating_point": point, "operating_point": point}  # the second: deprecated

    def step(self, action):
        """Drives the ego at the target speed [m/s] (clipped to [0, ``MAX_SPEED``]) for one frame and perceives it."""
        if self._world is None:
            raise RuntimeError("step() before reset()")
        target = float(np.clip(np.asarray(action, np.float64).reshape(-1)[0], 0.0, MAX_SPEED))
        self._world.request(EgoControl(target_speed=target))
        obs, info, tick = self._observe()
        crashed = info["crashed"]
        reward = -1.0 if crashed else tick.snap.ego.speed / MAX_SPEED
        return obs, reward, crashed, self._index >= self.frames, info

    def render(self):
        """The latest frame's camera image with ``render_mode='rgb_array'``, else None."""
        return None if self.render_mode is None or self.last_frame is None else self.last_frame.rgb

    def close(self) -> None:
        """Closes the world and the perception step."""
        self._close_world()
        self.perception.close()
        super().close()
