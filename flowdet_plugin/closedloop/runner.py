"""One closed-loop run: the ego's speed comes from the driving function, which sees only delayed detections.

Per frame k (capture time t_k): the perception step runs on the frame (ODN or Hybrid, chosen by the
policy) unless the scheduler skips it; its result joins the ``DelayedResults`` and becomes available
when the scheduler says (``fifo``: t_k + Q / fps + latency). The results available by t_k update the
driving function (``closedloop/host.py``: the reference, a user's class or an FMU, given the reference
tracker's tracks or the detections themselves) as objects in the ego frame, its acceleration request (or
the driver's, holding the set speed) goes through the brake / drive actuator (``closedloop/actuator.py``) and
the env steps with the acceleration that applies. The set speed is the scenario's ego profile. Ground
truth (the true leader, the scripted vehicles, collisions) is recorded beside, never fed back.

What the tracker is fed is the run's *perception condition*:

- ``detections``: the policy's detections, when they arrive (the default);
- ``ground_truth``: the true visible boxes (ignore-labelled ones included), at their capture time;
- ``ground_truth_delayed``: the true boxes, when the policy's result of that frame arrives (the policy
  runs as under ``detections``: the same queue and latencies, only what is seen differs);
- ``none``: nothing (the function drives blind: a test of the test).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.closedloop.actuator import Actuator, ActuatorConfig
from flowdet_plugin.closedloop.contract import EgoMotion, FunctionError, FunctionSpec
from flowdet_plugin.closedloop.criteria import last_event_s
from flowdet_plugin.closedloop.delayed import DelayedResults
from flowdet_plugin.closedloop.functions import FunctionConfig, function_params, make_function
from flowdet_plugin.closedloop.host import ACTING_TOLERANCE, LANE_HALF_WIDTH, FunctionHost, driver_request
from flowdet_plugin.closedloop.measurements import MeasurementNoise, box_objects
from flowdet_plugin.closedloop.reference import ReferenceConfig
from flowdet_plugin.closedloop.tracking import nearest_in_path
from flowdet_plugin.envs.scenario_env import ScenarioEnv
from flowdet_plugin.runs.user_detector import DetectorCost
from flowdet_plugin.scoring.records import scored_frame
from flowdet_plugin.scoring.run_summary import summarise
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, ActionSetName, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY, Action, default_V
from flowdet_plugin.selection.controls import UNIFORM_C_TH, odn_action
from flowdet_plugin.selection.function_value import FunctionContext
from flowdet_plugin.selection.operating_point import Platform, in_force
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeName
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.simulation import EgoControl
from scenarios.spec import ScenarioSpec

MOVING_FOR_HEADWAY = 1.0  # [m/s] headway is measured only above this ego speed
EGO_LENGTH, EGO_WIDTH = 5.0, 2.0  # [m] highway-env's vehicle: the ego's centre is 2.5 m behind its front bumper
PerceptionCondition = Literal["detections", "ground_truth", "ground_truth_delayed", "none"]
PERCEPTION_CONDITIONS: tuple[str, ...] = PerceptionCondition.__args__
Decided = Callable[[dict, float], bool]  # (a tick's ground truth, ego speed [m/s]) -> the outcome is known


class ClosedLoopConfig(BaseModel):
    """One closed-loop run; every field has a default."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = "lead_brake"
    seed: int | None = Field(default=None, ge=0, le=EVAL_SEED_MAX)
    policy: str = DEFAULT_POLICY
    actions: ActionSetName = Field(
        default=DEFAULT_ACTION_SET, description="action set by name: paper, sizes or full (selection/action_sets.py)"
    )
    platform_scale: float | None = Field(
        default=None, gt=0.0, description="default: follows the camera fps (selection/operating_point.py)"
    )
    V: float | None = Field(default=None, ge=0.0, description="default: the policy's (selection.config.default_V)")
    frames: int | None = Field(default=None, gt=0)
    fps: float | None = Field(
        default=None, gt=0.0, le=120.0, description="camera frames per second instead of the scenario's"
    )
    scheduler: SchedulerName = DEFAULT_SCHEDULER
    platform: Platform = "measured-here"
    compute: ComputeName | None = Field(
        default=None, description="the platform's compute over time (scenarios/compute.py); default: the scenario's"
    )
    function: FunctionConfig = Field(
        default_factory=ReferenceConfig,
        description="the reference's settings, a class or an FMU (closedloop/functions.py)",
    )
    actuator: ActuatorConfig = Field(default_factory=ActuatorConfig, description="the ego's brake / drive actuator")
    detector: str | None = Field(
        default=None,
        description="a user's detector in place of ODN's network (a .onnx model or FILE.py:Class, detectors/user.py)",
    )
    detector_cost: DetectorCost = Field(
        default="measured",
        description="a user's detector's latencies: measured against ours at first use, or ours (to compare boxes)",
    )
    noise: MeasurementNoise = Field(
        default_factory=MeasurementNoise, description="the pixel errors a box's position is assumed to carry"
    )
    perception: PerceptionCondition = Field(
        default="detections", description="what the function sees (module docstring)"
    )
    render_process: bool = Field(
        default=True,
        description="simulate and render the next frame in a second process while this one perceives the current "
        "(the same trace, byte for byte); false: one process",
    )


def true_lead_metrics(leader: tuple[float, float] | None, ego_speed: float) -> dict:
    """Gap [m], lead speed [m/s], time-to-collision and headway [s] (None when not defined: no
    leader, not closing in, or the ego too slow for a headway)."""
    if leader is None:
        return {"gap_m": None, "lead_speed": None, "ttc_s": None, "headway_s": None}
    gap, lead_speed = leader
    closing = ego_speed - lead_speed
    return {
        "gap_m": round(gap, 3),
        "lead_speed": round(lead_speed, 3),
        "ttc_s": round(gap / closing, 4) if closing > 0.1 else None,
        "headway_s": round(gap / ego_speed, 4) if ego_speed > MOVING_FOR_HEADWAY else None,
    }


def run_closed_loop(
    cfg: ClosedLoopConfig,
    *,
    spec: ScenarioSpec | None = None,
    decided: Decided | None = None,
    function_location: str | None = None,
    timing: dict | None = None,
) -> tuple[list[dict], dict]:
    """The per-frame trace (``frames.jsonl`` records plus a ``closed_loop`` entry) and its summary.

    ``spec``: the scenario itself (default: ``cfg.scenario`` from the catalogue or a file);
    ``decided``: a rule that ends the run once its outcome is known (checked on every frame);
    ``function_location``: the file of a user's function (``functions.resolve_function``);
    ``timing``: filled with the function's compute time per step [ms] (median, max; never in the trace).
    A function that fails (``FunctionError``) ends the run at that tick: the summary's ``function_error``.

    The controls (``selection/controls.py``) drive plain ODN alone at their threshold: ``odn_uniform``
    at c_th / (1 + e); ``odn_same_mean`` at the mean cell threshold of a ``lyapunov`` run of the same
    scenario, seed and settings, which it runs first.
    """
    spec = load_scenario(cfg.scenario) if spec is None else spec
    if cfg.fps is not None:
        spec = spec.with_overrides(camera={"fps": cfg.fps})  # the duration stays: frames = duration x fps
    if cfg.compute is not None:
        spec = spec.with_overrides(compute={"profile": cfg.compute})
    actions = action_set(cfg.actions)
    drive = dict(cfg=cfg, spec=spec, decided=decided, location=function_location, timing=timing)
    if cfg.policy == "odn_uniform":
        return _drive(policy="odn", actions=[odn_action(actions, UNIFORM_C_TH)], **drive)
    if cfg.policy == "odn_same_mean":
        _, reference = _drive(policy="lyapunov", actions=actions, **drive)
        return _drive(policy="odn", actions=[odn_action(actions, reference["mean_threshold"])], **drive)
    return _drive(policy=cfg.policy, actions=actions, **drive)


def _seen_boxes(frame) -> np.ndarray:
    """Every visible true box of ``frame`` (ignore-labelled ones too), N x 4 [px]: what perfect perception sees."""
    return np.array([o.visible_box for o in frame.objects if o.visible_box is not None], np.float64).reshape(-1, 4)


def _objects(cfg: ClosedLoopConfig, frame, boxes: np.ndarray, scores: np.ndarray | None = None) -> list:
    """The function's view of ``boxes`` seen in ``frame``: objects in the ego frame at its capture time."""
    return box_objects(
        frame.camera, frame.ego, boxes, t_capture=frame.t, ego_length=EGO_LENGTH, noise=cfg.noise, scores=scores
    )


def _host(cfg: ClosedLoopConfig, spec: ScenarioSpec, location: str | None) -> FunctionHost:
    function, level = make_function(cfg.function, location)
    tracker = cfg.function.tracker if isinstance(cfg.function, ReferenceConfig) else None
    run = FunctionSpec(
        name=spec.name,
        tick_s=1.0 / spec.camera.fps,
        params=function_params(cfg.function),
        ego_length=EGO_LENGTH,
        ego_width=EGO_WIDTH,
    )
    return FunctionHost(function, level=level, spec=run, tracker=tracker)


def _drive(
    *,
    cfg: ClosedLoopConfig,
    spec: ScenarioSpec,
    policy: str,
    actions: list[Action],
    decided: Decided | None,
    location: str | None,
    timing: dict | None,
) -> tuple[list[dict], dict]:
    """One closed-loop run: tick after tick, perceive, deliver what has arrived, command, actuate, record."""
    V = default_V(policy) if cfg.V is None else cfg.V
    env = ScenarioEnv(
        spec,
        policy,
        "model",
        platform_scale=cfg.platform_scale,
        V=V,
        frames=cfg.frames,
        scheduler=cfg.scheduler,
        platform=cfg.platform,
        actions=actions,
        detector=cfg.detector,
        detector_cost=cfg.detector_cost,
    )
    detector = cfg.perception in ("detections", "ground_truth_delayed")
    pending = DelayedResults()
    actuator = Actuator(cfg.actuator, tick_s=1.0 / spec.camera.fps)
    records, boxes, error = [], [], None
    world = env.open_world(cfg.seed, render_process=cfg.render_process)
    host = None
    try:
        host = _host(cfg, spec, location)
        tick, yaw = world.receive(), None
        while True:
            t, ego_speed, set_speed = tick.snap.t, tick.snap.ego.speed, tick.extras["ego_target_speed"]
            frame = env.frame_of(tick)
            if cfg.perception == "ground_truth":  # seen at once: this frame's command already knows it
                pending.push(frame.t, (frame.t, _objects(cfg, frame, _seen_boxes(frame))))
            # What the function knows at t_k: results that arrived by then, all of earlier frames (a result
            # comes after its capture), so the command is ready before frame k is even finished.
            arrived = pending.ready(t)
            ego = EgoMotion(
                speed=ego_speed,
                acceleration=actuator.applied,
                yaw_rate=0.0 if yaw is None else (tick.snap.ego.yaw - yaw) * spec.camera.fps,
                lane=tick.truth["ego_lane"],
                set_speed=set_speed,
                length=EGO_LENGTH,
                width=EGO_WIDTH,
            )
            yaw = tick.snap.ego.yaw
            try:
                command = host.step(t, ego, arrived)
            except FunctionError as err:
                error = str(err)
            driver = driver_request(ego_speed, set_speed)
            request = driver if error is not None or command.acceleration is None else command.acceleration
            applied = actuator.apply(request)
            last = error is not None or (
                tick.index > 0
                and (
                    tick.truth["crashed"]
                    or tick.index + 1 >= env.frames
                    or (decided is not None and decided(tick.truth, ego_speed))
                )
            )
            if not last:
                world.request(EgoControl(acceleration=applied))  # the world simulates and renders frame k+1 meanwhile
            if detector:
                rec, scored = _perceive(env, frame, cfg=cfg, lead=host.lead, ego_speed=ego_speed, pending=pending)
                boxes.append(scored)
            else:
                rec = {"t": frame.t, "frame": frame.index, "regime": frame.regime.value, "ego_speed": frame.ego.speed}
            rec["closed_loop"] = _loop_record(
                tick,
                ego_speed=frame.ego.speed,
                arrived=arrived,
                lead=host.lead,
                command=None if error is not None else command,
                driver=driver,
                applied=applied,
            )
            records.append(rec)
            if last:
                break
            tick = world.receive()
        summary = _summary(cfg, spec, records, env=env if detector else None, V=V, boxes=boxes)
        if error is not None:
            summary["function_error"] = error
    finally:
        env.close()
        if host is not None:
            host.close()
    if timing is not None and host.step_ms:
        ms = np.asarray(host.step_ms)
        timing["function_step_ms"] = {"median": round(float(np.median(ms)), 4), "max": round(float(ms.max()), 4)}
    return records, summary


def _perceive(env: ScenarioEnv, frame, *, cfg: ClosedLoopConfig, lead, ego_speed: float, pending: DelayedResults):
    """Run perception on ``frame`` with the function's own state, and queue what the function will see when the
    result arrives: the detections, or (``ground_truth_delayed``) the true boxes at the result's time. The
    frame's record and its scored boxes."""
    context = FunctionContext(  # the function's own state: its speed, the lead it tracks
        ego_speed_mps=ego_speed,
        lead_gap_m=None if lead is None else lead.position.x,
        closing_mps=0.0 if lead is None else -lead.velocity.x,
    )
    dets, decision = env.perceive(frame, context)
    if not decision.skipped:
        if decision.available_t <= frame.t:
            raise RuntimeError(f"frame {frame.index}: a result available at its own capture time")
        if cfg.perception == "detections":
            seen = _objects(cfg, frame, dets.boxes, dets.scores)
        else:
            seen = _objects(cfg, frame, _seen_boxes(frame))
        pending.push(decision.available_t, (frame.t, seen))
    return scored_frame(frame, decision.to_record(), dets)


def _in_lane_gap(objects: list) -> float | None:
    nearest = nearest_in_path(objects, half_width=LANE_HALF_WIDTH)
    return None if nearest is None else round(nearest.position.x, 3)


def _loop_record(tick, *, ego_speed: float, arrived: list, lead, command, driver: float, applied: float) -> dict:
    """A frame's ``closed_loop`` entry: the true lead (``ego_speed`` [m/s]: the frame's), the results that
    arrived (capture time, the nearest in-lane object's distance [m]), the tracked lead, the function's
    request [m/s^2] (None: the driver's, or the function failed), what the actuator applied and the
    function's flags; ``acting``: its request lies below the driver's."""
    request = None if command is None else command.acceleration
    return {
        "truth": true_lead_metrics(tick.truth["leader"], ego_speed),
        "scripted": tick.truth.get("scripted", []),
        "crashed": tick.truth["crashed"],
        "set_speed": tick.extras["ego_target_speed"],
        "arrived": [[round(tc, 4), _in_lane_gap(objects)] for tc, objects in arrived],
        "estimate": None
        if lead is None
        else {"gap_m": round(lead.position.x, 3), "rate_mps": round(lead.velocity.x, 3)},
        "command": None if request is None else round(request, 4),
        "applied": round(applied, 4),
        "acting": request is not None and request < driver - ACTING_TOLERANCE,
        "fcw": bool(command is not None and command.fcw),
        "aeb_braking": bool(command is not None and command.braking),
    }


def _summary(
    cfg: ClosedLoopConfig, spec: ScenarioSpec, records: list[dict], *, env: ScenarioEnv | None, V: float, boxes: list
) -> dict:
    """The run's summary: its settings and collision, and with a detector in the loop (``env``) the perception's
    operating point, scores and mean threshold (the records gain their timely scores)."""
    summary = {
        "config": cfg.model_dump(),
        "scenario": spec.identity(cfg.seed),
        "frames": len(records),
        "collision": any(r["closed_loop"]["crashed"] for r in records),
        "last_event_s": last_event_s(spec),
    }
    if env is not None:
        add_timely_scores(records, boxes)
        summary.update(
            operating_point=env.operating_point.model_dump(),
            in_force=in_force(
                env.operating_point,
                V=V,
                width=spec.camera.width,
                height=spec.camera.height,
                frames=len(records),
                compute=spec.compute.profile,
            ),
            **summarise(records, env.perception.loop.record()),
            mean_threshold=round(env.perception.mean_threshold, 6),
        )
    return summary
