"""One closed-loop run: the ego's speed comes from the ACC, which sees only delayed detections.

Per frame k (capture time t_k): the perception step runs on the frame (ODN or Hybrid, chosen by the
policy) unless the scheduler skips it; its result joins the ``DelayedResults`` and becomes available
when the scheduler says (``fifo``: t_k + Q / fps + latency). The results available by t_k update the
lead tracker (at their capture times), the ACC turns the lead estimate into a target speed, and the
env steps. The set speed is the scenario's ego profile. Ground truth (the true leader, collisions)
is recorded beside, never fed back.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.closedloop.acc import AccConfig, AccController
from flowdet_plugin.closedloop.criteria import last_event_s
from flowdet_plugin.closedloop.delayed import DelayedResults
from flowdet_plugin.closedloop.lead import LeadTracker, pick_lead
from flowdet_plugin.run import summarise
from flowdet_plugin.scenario_env import ScenarioEnv
from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.scoring.records import frame_record
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, ActionSetName, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY, Action, default_V
from flowdet_plugin.selection.controls import UNIFORM_C_TH, odn_action
from flowdet_plugin.selection.operating_point import Platform
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from scenarios.catalogue import load_scenario
from scenarios.seeds import EVAL_SEED_MAX

MOVING_FOR_HEADWAY = 1.0  # [m/s] headway is measured only above this ego speed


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
    acc: AccConfig = Field(default_factory=AccConfig)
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


def run_closed_loop(cfg: ClosedLoopConfig) -> tuple[list[dict], dict]:
    """The per-frame trace (``frames.jsonl`` records plus a ``closed_loop`` entry) and its summary.

    The controls (``selection/controls.py``) drive plain ODN alone at their threshold: ``odn_uniform``
    at c_th / (1 + e); ``odn_same_mean`` at the mean cell threshold of a ``lyapunov`` run of the same
    scenario, seed and settings, which it runs first.
    """
    actions = action_set(cfg.actions)
    if cfg.policy == "odn_uniform":
        return _drive(cfg, "odn", [odn_action(actions, UNIFORM_C_TH)])
    if cfg.policy == "odn_same_mean":
        _, reference = _drive(cfg, "lyapunov", actions)
        return _drive(cfg, "odn", [odn_action(actions, reference["mean_threshold"])])
    return _drive(cfg, cfg.policy, actions)


def _drive(cfg: ClosedLoopConfig, policy: str, actions: list[Action]) -> tuple[list[dict], dict]:
    spec = load_scenario(cfg.scenario)
    if cfg.fps is not None:
        spec = spec.with_overrides(camera={"fps": cfg.fps})  # the duration stays: frames = duration x fps
    env = ScenarioEnv(
        spec,
        policy,
        "model",
        cfg.platform_scale,
        default_V(policy) if cfg.V is None else cfg.V,
        cfg.frames,
        scheduler=cfg.scheduler,
        platform=cfg.platform,
        actions=actions,
    )
    tracker, acc, pending = LeadTracker(), AccController(cfg.acc), DelayedResults()
    records, boxes = [], []
    world = env.open_world(cfg.seed, remote=cfg.render_process)
    try:
        tick = world.receive()
        while True:
            t, ego_speed, set_speed = tick.snap.t, tick.snap.ego.speed, tick.extras["ego_target_speed"]
            # What the ACC knows at t_k: results that arrived by then, all of earlier frames (a result comes
            # after its capture), so the command is ready before frame k is even finished (sensor effects).
            for t_capture, gap in pending.ready(t):
                tracker.update(t_capture, gap)
            lead = tracker.estimate(t)
            command = acc.target_speed(ego_speed, set_speed, lead)
            last = tick.index > 0 and (tick.truth["crashed"] or tick.index + 1 >= env.frames)
            if not last:
                world.request(command)  # the world simulates and renders frame k+1 meanwhile
            frame = env.frame_of(tick)
            dets, decision = env.perceive(frame)
            if not decision.skipped:
                if decision.available_t <= frame.t:
                    raise RuntimeError(f"frame {frame.index}: a result available at its own capture time")
                pending.push(decision.available_t, (frame.t, pick_lead(frame.camera, frame.ego, dets.boxes)))
            required, ignore = frame_boxes(frame)
            rec = frame_record(
                frame.t, frame.index, frame.regime.value, frame.ego.speed, decision.to_record(), dets, required, ignore
            )
            rec["closed_loop"] = {
                "truth": true_lead_metrics(tick.truth["leader"], frame.ego.speed),
                "crashed": tick.truth["crashed"],
                "set_speed": set_speed,
                "estimate": None
                if lead is None
                else {"gap_m": round(lead.gap_m, 3), "rate_mps": round(lead.rate_mps, 3)},
                "command": round(command, 4),
            }
            records.append(rec)
            boxes.append((required, ignore, dets))
            if last:
                break
            tick = world.receive()
        add_timely_scores(records, boxes)
        summary = {
            "config": cfg.model_dump(),
            "scenario": spec.identity(cfg.seed),
            "operating_point": env.operating_point.model_dump(),
            **summarise(records, env.perception.loop),
            "mean_threshold": round(env.perception.mean_threshold, 6),
            "collision": any(r["closed_loop"]["crashed"] for r in records),
            "last_event_s": last_event_s(spec),
        }
    finally:
        env.close()
    return records, summary
