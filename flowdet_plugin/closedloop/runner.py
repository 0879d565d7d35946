"""One closed-loop run: the ego's speed comes from the driving function, which sees only delayed detections.

Per frame k (capture time t_k): the perception step runs on the frame (ODN or Hybrid, chosen by the
policy) unless the scheduler skips it; its result joins the ``DelayedResults`` and becomes available
when the scheduler says (``fifo``: t_k + Q / fps + latency). The results available by t_k update the
lead tracker (at their capture times), the driving function (an ACC, an AEB or both:
``closedloop/function.py``) turns the lead estimate into a target speed, and the env steps. The set
speed is the scenario's ego profile. Ground truth (the true leader, the scripted vehicles,
collisions) is recorded beside, never fed back.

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

from flowdet_plugin.closedloop.criteria import last_event_s
from flowdet_plugin.closedloop.delayed import DelayedResults
from flowdet_plugin.closedloop.function import DrivingFunction, FunctionConfig
from flowdet_plugin.closedloop.lead import LeadTracker, pick_lead
from flowdet_plugin.envs.scenario_env import ScenarioEnv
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
from scenarios.spec import ScenarioSpec

MOVING_FOR_HEADWAY = 1.0  # [m/s] headway is measured only above this ego speed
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
    function: FunctionConfig = Field(default_factory=FunctionConfig, description="ACC, AEB or both")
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
    cfg: ClosedLoopConfig, *, spec: ScenarioSpec | None = None, decided: Decided | None = None
) -> tuple[list[dict], dict]:
    """The per-frame trace (``frames.jsonl`` records plus a ``closed_loop`` entry) and its summary.

    ``spec``: the scenario itself (default: ``cfg.scenario`` from the catalogue or a file);
    ``decided``: a rule that ends the run once its outcome is known (checked on every frame).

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
    if cfg.policy == "odn_uniform":
        return _drive(cfg, spec, "odn", [odn_action(actions, UNIFORM_C_TH)], decided)
    if cfg.policy == "odn_same_mean":
        _, reference = _drive(cfg, spec, "lyapunov", actions, decided)
        return _drive(cfg, spec, "odn", [odn_action(actions, reference["mean_threshold"])], decided)
    return _drive(cfg, spec, cfg.policy, actions, decided)


def _seen_boxes(frame) -> np.ndarray:
    """Every visible true box of ``frame`` (ignore-labelled ones too), N x 4 [px]: what perfect perception sees."""
    return np.array([o.visible_box for o in frame.objects if o.visible_box is not None], np.float64).reshape(-1, 4)


def _drive(
    cfg: ClosedLoopConfig, spec: ScenarioSpec, policy: str, actions: list[Action], decided: Decided | None
) -> tuple[list[dict], dict]:
    """One closed-loop run: tick after tick, perceive, deliver what has arrived, track, command, record."""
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
    )
    detector = cfg.perception in ("detections", "ground_truth_delayed")
    tracker, function, pending = LeadTracker(), DrivingFunction(cfg.function), DelayedResults()
    records, boxes = [], []
    world = env.open_world(cfg.seed, render_process=cfg.render_process)
    try:
        tick = world.receive()
        while True:
            t, ego_speed, set_speed = tick.snap.t, tick.snap.ego.speed, tick.extras["ego_target_speed"]
            frame = env.frame_of(tick)
            if cfg.perception == "ground_truth":  # seen at once: this frame's command already knows it
                pending.push(frame.t, (frame.t, pick_lead(frame.camera, frame.ego, _seen_boxes(frame))))
            # What the function knows at t_k: results that arrived by then, all of earlier frames (a result
            # comes after its capture), so the command is ready before frame k is even finished.
            arrived = pending.ready(t)
            for t_capture, gap in arrived:
                tracker.update(t_capture, gap)
            lead = tracker.estimate(t)
            command = function.target_speed(ego_speed, set_speed, lead)
            last = tick.index > 0 and (
                tick.truth["crashed"]
                or tick.index + 1 >= env.frames
                or (decided is not None and decided(tick.truth, ego_speed))
            )
            if not last:
                world.request(command)  # the world simulates and renders frame k+1 meanwhile
            if detector:
                rec, scored = _perceive(
                    env, frame, lead=lead, ego_speed=ego_speed, shown=cfg.perception, pending=pending
                )
                boxes.append(scored)
            else:
                rec = {"t": frame.t, "frame": frame.index, "regime": frame.regime.value, "ego_speed": frame.ego.speed}
            rec["closed_loop"] = _loop_record(
                tick, ego_speed=frame.ego.speed, arrived=arrived, lead=lead, command=command, function=function
            )
            records.append(rec)
            if last:
                break
            tick = world.receive()
        summary = _summary(cfg, spec, records, env=env if detector else None, V=V, boxes=boxes)
    finally:
        env.close()
    return records, summary


def _perceive(env: ScenarioEnv, frame, *, lead, ego_speed: float, shown: str, pending: DelayedResults):
    """Run perception on ``frame`` with the function's own state, and queue what the function will see when the
    result arrives: the detections, or (``shown`` ``ground_truth_delayed``) the true boxes at the result's time.
    The frame's record and its scored boxes."""
    context = FunctionContext(  # the function's own state: its speed, the lead it tracks
        ego_speed_mps=ego_speed,
        lead_gap_m=None if lead is None else lead.gap_m,
        closing_mps=0.0 if lead is None else -lead.rate_mps,
    )
    dets, decision = env.perceive(frame, context)
    if not decision.skipped:
        if decision.available_t <= frame.t:
            raise RuntimeError(f"frame {frame.index}: a result available at its own capture time")
        boxes = dets.boxes if shown == "detections" else _seen_boxes(frame)
        pending.push(decision.available_t, (frame.t, pick_lead(frame.camera, frame.ego, boxes)))
    return scored_frame(frame, decision.to_record(), dets)


def _loop_record(tick, *, ego_speed: float, arrived: list, lead, command: float, function: DrivingFunction) -> dict:
    """A frame's ``closed_loop`` entry: the true lead (``ego_speed`` [m/s]: the frame's), the results that
    arrived, the estimate, the command and the function's state."""
    return {
        "truth": true_lead_metrics(tick.truth["leader"], ego_speed),
        "scripted": tick.truth.get("scripted", []),
        "crashed": tick.truth["crashed"],
        "set_speed": tick.extras["ego_target_speed"],
        "arrived": [[round(tc, 4), None if g is None else round(g, 3)] for tc, g in arrived],
        "estimate": None if lead is None else {"gap_m": round(lead.gap_m, 3), "rate_mps": round(lead.rate_mps, 3)},
        "command": round(command, 4),
        **function.state(),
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
