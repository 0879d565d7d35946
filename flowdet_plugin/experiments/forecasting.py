"""``flowdet experiment forecast``: each fixed action's results forecast to the time they are used, by the
flow inside each box and by a Kalman tracker, against no forecast; sAP and timely scores per regime.

The compute model: the detector's processor runs the action (queue and latency as ever, under
``fifo`` or ``latest``); the consumer that receives a result forecasts it. Its cost is charged
there, never to the detector's cycle: a result becomes usable ``cost`` after it arrives (the flow
forecaster computes half-size DIS on the result's capture frame and the per-box flow medians; the
tracker folds the result in), and every frame is answered by the newest usable result, moved to the
frame's time (sAP), or each result is scored at the frame at which it becomes usable (timely).
Costs are this machine's medians times ``consumer_scale`` (1 by default: the consumer is a processor
of this machine's speed beside the emulated detector; null: as slow as the detector's platform).

Each forecaster's settings (the flow's gain and deadband, the tracker's process noise) are tuned on a training
seed (``tune_seed`` >= 10000), then frozen for the held-out clips.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from flowdet_plugin.experiments.config import ClipRef
from flowdet_plugin.experiments.parallel import run_tasks
from flowdet_plugin.experiments.streaming import REGIMES, default_clips, mean_over, with_control
from flowdet_plugin.export.report import fmt, markdown_table
from flowdet_plugin.forecast.consumer import CONSUMER_FLOW, COST_MS, ForecastSettings
from flowdet_plugin.replays.recording import record_clip
from flowdet_plugin.replays.scoring import replay_records, score_replay
from flowdet_plugin.scoring.records import score_summary
from flowdet_plugin.selection.operating_point import Platform, operating_setup
from flowdet_plugin.selection.replay import FrameOutcomes, with_actions
from flowdet_plugin.selection.schedulers import SchedulerName
from flowdet_plugin.types import Detections
from scenarios.catalogue import load_scenario
from scenarios.seeds import TRAIN_SEED_MIN

ACTIONS = ("odn", "hybrid", "odn_uniform")
TASK = "flowdet_plugin.experiments.forecasting:clip_task"


class ForecastConfig(BaseModel):
    """What ``flowdet experiment forecast`` records and scores (held-out clips; tuning on a training seed)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clips: list[ClipRef] = Field(default_factory=default_clips, min_length=1)
    fps: float = Field(default=15.0, gt=0.0, le=120.0)
    schedulers: list[SchedulerName] = Field(default_factory=lambda: ["fifo", "latest"], min_length=1)
    gains: list[float] = Field(default_factory=lambda: [0.5, 0.7, 1.0], min_length=1)
    deadbands_px: list[float] = Field(default_factory=lambda: [0.0, 0.5, 1.0, 1.5], min_length=1)
    accels_px_s2: list[float] = Field(default_factory=lambda: [30.0, 100.0, 300.0], min_length=1)
    tune_scenario: str = "stop_and_go"
    tune_seed: int = Field(default=10003, description="a training seed (>= 10000): the forecasters are tuned there")
    frames: int | None = Field(default=None, gt=1)
    platform: Platform = "measured-here"
    consumer_scale: float | None = Field(
        default=1.0,
        gt=0.0,
        description="the consumer's costs x this (1: it runs at this machine's speed, beside the emulated detector; "
        "null: as slow as the detector's platform)",
    )
    queue_capacity: float | None = Field(default=300.0, gt=0.0)
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)
    workers: int = Field(default=2, ge=1)

    @field_validator("tune_seed")
    @classmethod
    def _training_seed(cls, seed: int) -> int:
        if seed < TRAIN_SEED_MIN:
            raise ValueError(
                f"the forecasters are tuned on a training seed >= {TRAIN_SEED_MIN} (docs/design.md §3), got {seed}"
            )
        return seed


def _variants(params: dict) -> dict[str, tuple[str, dict]]:
    """Name -> (forecaster, settings) of every variant: none, flow per (gain, deadband), kalman per accel."""
    out = {"none": ("none", {})}
    for g in params["gains"]:
        for d in params["deadbands_px"]:
            out[f"flow@{g:g},{d:g}"] = ("flow", {"gain": g, "deadband_px": d})
    for a in params["accels_px_s2"]:
        out[f"kalman@{a:g}"] = ("kalman", {"accel_px_s2": a})
    return out


def forecast_scores(
    recorded: list[FrameOutcomes],
    records: list[dict],
    dets: list[Detections],
    *,
    gt: dict,
    fps: float,
    settings: ForecastSettings,
    names: list[str],
) -> dict:
    """sAP50 and timely recall / precision, overall and per regime, of a replay's results as the consumer gives
    them (``forecast/consumer.py``); ``names``: the recording's actions (each result moves by its own action's
    box motion)."""
    records = [dict(r) for r in records]  # the timely scores of this forecaster only
    _, sap = score_replay(recorded, records, dets, gt=gt, fps=fps, settings=settings, names=names)
    out = {}
    for key in ("overall", *REGIMES):
        if key not in sap:
            continue
        timely = score_summary(records, None if key == "overall" else key)["timely"]
        out[key] = {
            "sAP50": sap[key]["sAP50"],
            "timely_recall": timely["recall"],
            "timely_precision": timely["precision"],
        }
    return out


def _actions(fps: float, platform: Platform):
    """The paper's pair plus ODN at c_th / (1 + e), each as a one-action selection, and the recording's list."""
    setup = operating_setup(fps, platform=platform)
    selection, profile, point = setup.selection, setup.profile, setup.point
    control, both = with_control(selection)
    single = {a.name: selection.model_copy(update={"actions": [a]}) for a in selection.actions}
    single["odn_uniform"] = control
    return single, both.actions, selection, profile, point  # recorded in this order: odn, hybrid, odn_uniform


def _clip_results(cfg: ForecastConfig, clip: ClipRef, params: dict) -> dict:
    """Every action (``params["actions"]``) x scheduler x forecaster variant on one clip."""
    spec = load_scenario(clip.scenario).with_overrides(camera={"fps": cfg.fps})
    single, every, selection, profile, point = _actions(cfg.fps, cfg.platform)
    indices = [ACTIONS.index(a) for a in params["actions"]]
    recorded, gt = record_clip(
        spec,
        clip.seed,
        cfg.frames,
        selection=selection.model_copy(update={"actions": [every[i] for i in indices]}),
        c_th=cfg.c_th,
        motion_flow=CONSUMER_FLOW,
    )
    scale = profile.platform_scale if cfg.consumer_scale is None else cfg.consumer_scale
    variants = {
        label: ForecastSettings(kind=kind, consumer_scale=scale, **settings)
        for label, (kind, settings) in _variants(params).items()
    }
    out = {"operating_point": point.model_dump(), "by": {}}
    for scheduler in params["schedulers"]:
        out["by"][scheduler] = {}
        for position, name in enumerate(params["actions"]):
            view = with_actions(recorded, [position])
            policy = single[name].actions[0].name
            _, records, dets = replay_records(
                view,
                single[name],
                policy,
                profile=profile,
                capacity=cfg.queue_capacity,
                fps=cfg.fps,
                scheduler=scheduler,
            )
            out["by"][scheduler][name] = {
                label: forecast_scores(view, records, dets, gt=gt, fps=cfg.fps, settings=settings, names=[policy])
                for label, settings in variants.items()
            }
    out["consumer_ms"] = (
        round(1e3 * float(np.median([f.motion_s for f in recorded[1:]])), 2) if len(recorded) > 1 else None
    )
    return out


def clip_task(params: dict, out: str) -> dict:
    """One clip (a pool worker's task): the tuning clip with every variant, or a held-out clip with the tuned ones."""
    cfg = ForecastConfig(**params["config"])
    clip = params["clip"]
    ref = ClipRef.model_construct(scenario=clip["scenario"], seed=clip["seed"])  # the tuning seed is a training one
    return {"clip": clip, **_clip_results(cfg, ref, params)}


def forecast(cfg: ForecastConfig) -> tuple[dict, str, dict]:
    """Tune each forecaster on the training seed, then score every action x forecaster on the held-out clips."""
    for clip in cfg.clips:
        load_scenario(clip.scenario)
    base = cfg.model_dump()
    tune = {"scenario": cfg.tune_scenario, "seed": cfg.tune_seed}
    grid = {"gains": cfg.gains, "deadbands_px": cfg.deadbands_px, "accels_px_s2": cfg.accels_px_s2}
    tuning_task = {"task": TASK, "config": base, "clip": tune, **grid, "actions": ["odn"], "schedulers": ["fifo"]}
    tuned = run_tasks("forecast", [("tune", tuning_task, "")], 1)["tune"]["by"]["fifo"]["odn"]
    scores = {label: v["overall"]["sAP50"] for label, v in tuned.items()}
    best = {
        kind: max((label for label in scores if label.startswith(kind)), key=lambda label: (scores[label], label))
        for kind in ("flow", "kalman")
    }
    chosen = {"none": ("none", {}), "flow": _variants(grid)[best["flow"]], "kalman": _variants(grid)[best["kalman"]]}
    held_out = {
        "gains": [chosen["flow"][1]["gain"]],
        "deadbands_px": [chosen["flow"][1]["deadband_px"]],
        "accels_px_s2": [chosen["kalman"][1]["accel_px_s2"]],
    }
    tasks = [
        (
            f"{c.scenario}_s{c.seed}",
            {
                "task": TASK,
                "config": base,
                "clip": c.model_dump(),
                **held_out,
                "actions": list(ACTIONS),
                "schedulers": cfg.schedulers,
            },
            "",
        )
        for c in cfg.clips
    ]
    done = run_tasks("forecast", tasks, cfg.workers)
    runs = [done[key] for key, _, _ in tasks]
    labels = {"none": "none", "flow": best["flow"], "kalman": best["kalman"]}
    data = {"config": base, "tuning": {"clip": tune, "sAP50": scores, "chosen": labels}, "runs": runs}
    data["pooled"] = _pooled(cfg, runs, labels)
    return data, _markdown(cfg, data), {}


def _pooled(cfg: ForecastConfig, runs: list[dict], labels: dict[str, str]) -> dict:
    """Per scheduler, action and forecaster (its tuned variant): each metric's mean over the clips."""
    pooled: dict = {}
    for scheduler in cfg.schedulers:
        for action in ACTIONS:
            for kind, label in labels.items():
                per = [r["by"][scheduler][action][label] for r in runs]
                pooled.setdefault(scheduler, {}).setdefault(action, {})[label] = {
                    region: {
                        m: mean_over([p[region][m] for p in per if region in p])
                        for m in ("sAP50", "timely_recall", "timely_precision")
                    }
                    for region in ("overall", *REGIMES)
                }
    return pooled


def _markdown(cfg: ForecastConfig, data: dict) -> str:
    tuning = data["tuning"]
    tried = ", ".join(f"{k} {v}" for k, v in tuning["sAP50"].items())
    consumer = [r["consumer_ms"] for r in data["runs"] if r["consumer_ms"] is not None]
    lines = [
        "# Forecasting each result to the time it is used",
        "",
        f"Held-out clips: {', '.join(f'{c.scenario} seed {c.seed}' for c in cfg.clips)} at {cfg.fps:g} fps, "
        f"platform {cfg.platform}. The consumer's costs per result, times "
        f"{'the platform scale' if cfg.consumer_scale is None else cfg.consumer_scale}: flow "
        f"{COST_MS['flow']} ms ({COST_MS['flow_reused']} ms with Hybrid's own flow), tracker {COST_MS['kalman']} ms "
        "(measured in these recordings: "
        f"{mean_over(consumer)} ms per frame for the flow and the medians of all three actions' boxes). Each "
        f"forecaster was tuned on {tuning['clip']['scenario']} seed {tuning['clip']['seed']} (a training seed; "
        f"`odn`, fifo, sAP50: {tried}) -> {tuning['chosen']['flow']} (gain, deadband [px / frame]) and "
        f"{tuning['chosen']['kalman']} (process noise [px / s^2]). Each cell: mean over the clips.",
    ]
    header = [
        "action",
        "forecast",
        *(f"{m} {r}" for r in ("overall", *REGIMES) for m in ("sAP50", "timely R", "timely P")),
    ]
    for scheduler, by_action in data["pooled"].items():
        rows = []
        for action, by_kind in by_action.items():
            for kind, regions in by_kind.items():
                rows.append(
                    [
                        action,
                        kind,
                        *(
                            fmt(regions[r][m])
                            for r in ("overall", *REGIMES)
                            for m in ("sAP50", "timely_recall", "timely_precision")
                        ),
                    ]
                )
        lines += ["", f"## Scheduler `{scheduler}`", "", markdown_table(header, rows)]
    return "\n".join(lines) + "\n"
