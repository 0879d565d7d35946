"""``FlowDetPerception(env)``: flowdet's perception on every step of any highway-env environment.

On ``reset`` and each ``step`` it renders the ego camera (pybullet, offscreen), runs the
perception step (selector -> ODN or Hybrid -> queue update) and puts into ``info["flowdet"]`` the
frame's ground truth, the detections, the decision record and the frame's scores against ground
truth. With ``image_observation=True`` the observation becomes a Dict of the env's own
observation and the camera image. ``reset``'s info also holds ``flowdet_operating_point``: the
platform scale and each action's queue load a/b at the env's frame rate (a warning is raised when no
action keeps up, or every action does).

``detector``: a user's detector in place of ODN's network (``.onnx`` or ``FILE.py:Class``,
``detectors/user.py``), in the given ``selection``'s actions or the default ones; without a given ``profile``
its latency is timed against ours at first use and cached (``runs/user_detector.py``).

One frame per env step: set the env's ``policy_frequency`` equal to its ``simulation_frequency``
(and to the camera rate you want), or the flow between frames spans several ticks.
"""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np

from flowdet_plugin.detectors.user import detector_digest, parse_detector_ref
from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.runs.user_detector import detector_setup
from flowdet_plugin.scoring.matching import frame_boxes, match_frame
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, with_detector
from flowdet_plugin.selection.config import DEFAULT_POLICY, SelectionConfig, default_V
from flowdet_plugin.selection.latency import LatencyProfile, LatencySource
from flowdet_plugin.selection.operating_point import point_of
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from flowdet_plugin.sources.env_camera import DEFAULT_RIG, CausalRegimes, EnvCamera
from flowdet_plugin.types import Decision, Detections, Frame
from renderers import CameraRig


def perception_info(frame: Frame, dets: Detections, decision: Decision) -> dict:
    """``info["flowdet"]``: the frame's ground truth, the detections, the decision and the frame's scores."""
    required, ignore = frame_boxes(frame)
    return {
        "frame": frame.to_record(),
        "detections": dets.to_records(),
        "decision": decision.to_record(),
        "scores": match_frame(dets.boxes, dets.scores, required, ignore=ignore).counts(),
    }


class FlowDetPerception(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Wraps a highway-env env; see the module docstring."""

    def __init__(
        self,
        env: gym.Env,
        policy: str = DEFAULT_POLICY,
        latency: LatencySource = "model",
        *,
        selection: SelectionConfig | None = None,
        profile: LatencyProfile | None = None,
        rig: CameraRig = DEFAULT_RIG,
        image_observation: bool = False,
        renderer: str = "tiny",
        device: str | None = None,
        scheduler: SchedulerName = DEFAULT_SCHEDULER,
        detector: str | None = None,
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            detector=detector,
            policy=policy,
            latency=latency,
            selection=selection,
            profile=profile,
            rig=rig,
            image_observation=image_observation,
            renderer=renderer,
            device=device,
            scheduler=scheduler,
        )
        gym.Wrapper.__init__(self, env)
        core = env.unwrapped
        if not hasattr(core, "road") or not hasattr(core, "config"):
            raise ValueError(f"env: expected a highway-env environment, got {type(core).__name__}")
        self.fps = float(core.config.get("policy_frequency", 1))
        if core.config.get("simulation_frequency") != core.config.get("policy_frequency"):
            warnings.warn(
                f"env: policy_frequency {core.config.get('policy_frequency')} != simulation_frequency "
                f"{core.config.get('simulation_frequency')}: "
                "one camera frame per step spans several simulation ticks (set both equal, docs/design.md §3)",
                stacklevel=2,
            )
        # default: `flowdet run`'s operating point at the env's frame rate (the platform scale follows the fps)
        calibrate = detector is not None and profile is None  # a given profile's costs stand as given
        setup, self.detector = detector_setup(
            self.fps,
            detector=detector if calibrate else None,
            V=default_V(policy),
            actions=list(selection.actions) if calibrate and selection is not None else DEFAULT_ACTION_SET,
        )
        default_selection, default_profile = setup.selection, setup.profile
        selection, profile = selection or default_selection, profile or default_profile
        if detector is not None:
            ref = parse_detector_ref(detector)
            selection = selection.model_copy(update={"actions": with_detector(selection.actions, ref.spelled)})
            self.detector = self.detector or {
                "detector": ref.spelled,
                "digest": detector_digest(ref),
                "cost_ratios": None,
            }
        self.operating_point = point_of(selection, profile, "camera" if profile is default_profile else "given")
        if self.operating_point.warning:
            warnings.warn(f"flowdet: {self.operating_point.warning}", stacklevel=2)
        self.perception = PerceptionStep(
            selection, policy, latency, profile=profile, device=device, scheduler=scheduler, fps=self.fps
        )
        self.rig, self.renderer_name, self.image_observation = rig, renderer, image_observation
        if image_observation:
            self.observation_space = gym.spaces.Dict(
                {
                    "observation": env.observation_space,
                    "image": gym.spaces.Box(0, 255, (rig.height, rig.width, 3), np.uint8),
                }
            )
        self._camera: EnvCamera | None = None
        self._episode_seed = 0

    def _perceive(self, obs, info: dict):
        t = self._index / self.fps
        frame = self._camera.frame(
            self._index, t, self._regimes(float(self.env.unwrapped.vehicle.speed)), seed=self._episode_seed
        )
        dets, decision = self.perception(frame)
        info = {**info, "flowdet": perception_info(frame, dets, decision)}
        self._index += 1
        return ({"observation": obs, "image": frame.rgb} if self.image_observation else obs), info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Resets the env and the perception, builds the episode's camera and perceives the first frame
        (``info`` also holds ``flowdet_operating_point``)."""
        obs, info = self.env.reset(seed=seed, options=options)
        if self._camera is not None:
            self._camera.close()
        self._episode_seed = 0 if seed is None else int(seed)
        self._camera = EnvCamera(
            self.env.unwrapped, self.rig, self._episode_seed, renderer=self.renderer_name
        )  # a reset builds a new road
        self._regimes = CausalRegimes(self.fps)
        self._index = 0
        self.perception.reset()
        obs, info = self._perceive(obs, info)
        return obs, {**info, "flowdet_operating_point": self.operating_point.model_dump()}

    def step(self, action):
        """Steps the env and perceives the new frame (``info["flowdet"]``)."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        obs, info = self._perceive(obs, info)
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        """Closes the camera, then the wrapped env."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None
        super().close()
