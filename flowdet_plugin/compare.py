"""``flowdet compare SCENARIO``: every policy on the *same* rendered frames (the paper's Fig. 4).

Each action runs once per frame; each policy is then replayed on those outcomes with the ``model``
latency source (``selection/replay.py``: the decisions equal a live run's). Writes DIR/compare.json,
DIR/compare.md (a table per policy) and DIR/fig4.png (queue backlog and time-average recall).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
from pydantic import Field

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.export.policy_table import POLICY_HEADER, policy_notes, policy_rows
from flowdet_plugin.export.report import markdown_table, write_outputs
from flowdet_plugin.forecast.consumer import CONSUMER_FLOW, ForecastSettings, score_with_consumer
from flowdet_plugin.perception.recording import record_outcomes
from flowdet_plugin.run import RunConfig, announce_compute, summarise
from flowdet_plugin.scoring.coco_format import CocoBuilder
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.scoring.records import frame_record
from flowdet_plugin.scoring.streaming import object_subsets
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.selection.config import SelectionConfig, default_V
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.offline_optimum import offline_optimum
from flowdet_plugin.selection.operating_point import OperatingPoint, announce, describe, in_force, operating_point
from flowdet_plugin.selection.registry import POLICIES
from flowdet_plugin.selection.replay import FrameOutcomes, replay
from flowdet_plugin.selection.schedulers import SchedulerName
from flowdet_plugin.selection.selectors import Selector
from flowdet_plugin.selection.timely_ceiling import TimelyCeiling, timely_ceiling
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.types import Detections
from scenarios.spec import ScenarioSpec


class CompareConfig(RunConfig):
    """A run's settings plus the policies to compare (the latency source is always ``model``)."""

    policies: list[str] | None = Field(
        default=None,
        min_length=1,
        description="default: each action alone, lyapunov, lyapunov_timely, lyapunov_function, literal, and reinforce "
        "for the paper's pair (the shipped policy knows two actions)",
    )

    def policy_names(self) -> list[str]:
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


def replay_records(
    recorded: list[FrameOutcomes],
    selection: SelectionConfig,
    policy: str | Selector,
    profile: LatencyProfile,
    capacity: float | None,
    fps: float,
    measured_scale: float | None = None,
    scheduler: SchedulerName = "fifo",
    *,
    slowdown: Callable[[float], float] | None = None,
) -> tuple[SelectionLoop, list[dict], list[Detections]]:
    """``policy`` replayed on a recording: its loop, one ``frames.jsonl`` record per frame (timely scores
    too) and each frame's detections (none on a frame the scheduler skipped). ``slowdown``: the platform's
    compute over time (``SelectionLoop``)."""
    loop, steps = replay(
        recorded, selection, policy, profile, capacity, measured_scale, scheduler, fps, slowdown=slowdown
    )
    records = [
        frame_record(f.t, f.index, f.regime, f.ego_speed, d.to_record(), dets, f.required, f.ignore)
        for f, (d, dets) in zip(recorded, steps)
    ]
    add_timely_scores(records, [(f.required, f.ignore, dets) for f, (_, dets) in zip(recorded, steps)])
    return loop, records, [dets for _, dets in steps]


def score_replay(
    recorded: list[FrameOutcomes],
    records: list[dict],
    dets: list[Detections],
    gt: dict,
    fps: float,
    settings: ForecastSettings,
    names: list[str],
    objects: dict | None = None,
) -> tuple[list[dict], dict]:
    """A replay's timely scores (into ``records``), its stream and its sAP, each result used as the consumer gives
    it (``forecast/consumer.py``), moved by its own action's recorded box motion (``names``: the recording's
    actions; a recording without motion leaves every box where it was)."""
    motions = [
        f.motions[names.index(r["decision"]["action"])]
        if f.motions and r["decision"]["available_t"] is not None
        else None
        for f, r in zip(recorded, records)
    ]
    boxes = [(f.required, f.ignore, d) for f, d in zip(recorded, dets)]
    return score_with_consumer(records, boxes, motions, gt, fps, settings, objects)


def outcome_tables(
    recorded: list[FrameOutcomes],
    profile: LatencyProfile,
    selection: SelectionConfig,
    slowdown: Callable[[float], float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame and action: the modelled cycle time [s] and the vehicles found (ground-truth matches).

    With a ``slowdown`` (the platform's compute over time) each frame's cycles take its value at the
    frame's capture (a run scales them where the processor starts the frame: at or after it)."""
    names = [a.name for a in selection.actions]
    scale = [1.0 if slowdown is None else slowdown(f.t) for f in recorded]
    costs = [
        [k * profile.cycle_s(n, cand) for n, (_, cand, _) in zip(names, f.outcomes)] for f, k in zip(recorded, scale)
    ]
    found = [
        [match_frame(d.boxes, d.scores, f.required, f.ignore).counts()["found"] for d, _, _ in f.outcomes]
        for f in recorded
    ]
    return np.array(costs), np.array(found, float)


def ceiling_of(
    recorded: list[FrameOutcomes],
    selection: SelectionConfig,
    costs: np.ndarray,
    scheduler: SchedulerName,
    fps: float,
    capacity: float | None,
) -> TimelyCeiling:
    """The timely ceiling of a recording (``selection/timely_ceiling.py``); ``costs`` [s]: ``outcome_tables``."""
    memo: dict[tuple[int, int, int], int] = {}

    def found(i: int, a: int, j: int) -> int:
        if (i, a, j) not in memo:
            dets = recorded[i].outcomes[a][0]
            memo[i, a, j] = match_frame(dets.boxes, dets.scores, recorded[j].required, recorded[j].ignore).counts()[
                "found"
            ]
        return memo[i, a, j]

    services = [a.service for a in selection.actions]
    times = [f.t for f in recorded]
    return timely_ceiling(times, costs, services, found, scheduler, selection.weights.w_fps, fps, capacity)


def _adding_to(coco: CocoBuilder, frames):
    """The frames, each added to ``coco`` (its ground truth, with its time) as it passes."""
    for frame in frames:
        coco.add(frame, f"{frame.index:06d}")
        yield frame


def record_clip(
    spec: ScenarioSpec,
    seed: int | None,
    frames: int | None,
    selection: SelectionConfig,
    c_th: float,
    motion_flow: str | None = None,
    pipelined: bool = False,
) -> tuple[list[FrameOutcomes], dict]:
    """Every action of ``selection`` on every frame of the clip (with each box's image motion when
    ``motion_flow`` names a flow estimator), and the clip's COCO ground truth (with times).
    ``pipelined``: the clip's world in a second process (``SimulatedClip``)."""
    clip = SimulatedClip(spec, seed=seed, frames=frames, pipelined=pipelined)
    return record_frames(clip, f"flowdet {spec.name} seed {clip.seed}", selection, c_th, motion_flow)


def record_frames(
    frames, description: str, selection: SelectionConfig, c_th: float, motion_flow: str | None = None
) -> tuple[list[FrameOutcomes], dict]:
    """``record_clip`` on any source of labelled frames (``rendered_count`` of them): a render or a recorded clip."""
    coco = CocoBuilder(description)
    recorded = record_outcomes(
        _adding_to(coco, frames), selection, c_th, total=frames.rendered_count, motion_flow=motion_flow
    )
    return recorded, coco.to_dict()


def score_policies(
    recorded: list[FrameOutcomes],
    gt: dict,
    selection: SelectionConfig,
    profile: LatencyProfile,
    policies: list[str],
    scheduler: SchedulerName,
    capacity: float | None,
    fps: float,
    ceiling: TimelyCeiling | None = None,
    V_of: Callable[[str], float] | None = None,
    forecast: ForecastSettings | None = None,
    slowdown: Callable[[float], float] | None = None,
) -> tuple[dict, dict, TimelyCeiling]:
    """Each policy replayed on a recording under ``scheduler``: its summary (capture, timely, sAP, both bounds),
    its per-frame records, and the timely ceiling they are measured against (computed unless given: it
    depends on the recording, the actions' costs and services and the scheduler, not on the policy or V).

    ``V_of(policy)``: each policy's V (default: the selection's); ``forecast``: the consumer's forecaster
    for the timely and streaming scores (the recording needs the boxes' motion for ``flow``); ``slowdown``: the
    platform's compute over time (``SelectionLoop``; the ceiling takes each frame's at its capture)."""
    costs, found = outcome_tables(recorded, profile, selection, slowdown)
    if ceiling is None:
        ceiling = ceiling_of(recorded, selection, costs, scheduler, fps, capacity)
    results, traces = {}, {}
    names = [a.name for a in selection.actions]
    for policy in policies:
        mine = selection if V_of is None else selection.with_V(V_of(policy))
        loop, records, chosen = replay_records(
            recorded, mine, policy, profile, capacity, fps, scheduler=scheduler, slowdown=slowdown
        )
        # the ceiling bounds results as computed; the consumer's forecast (below) rescores them
        as_computed = sum(r["timely_scores"]["found"] for r in records if "timely_scores" in r)
        _, streaming = score_replay(
            recorded, records, chosen, gt, fps, forecast or ForecastSettings(), names, object_subsets(gt)
        )
        summary = summarise(records, loop)
        summary["streaming"] = streaming
        summary["offline_optimum"] = _capture_optimum(records, summary, costs, found, scheduler)
        summary["timely_ceiling"] = {
            **ceiling.to_record(),
            "found": as_computed,
            "fraction": round(as_computed / ceiling.upper, 4) if ceiling.upper else None,
        }
        results[policy], traces[policy] = summary, records
    return results, traces, ceiling


def compare_policies(cfg: CompareConfig) -> tuple[dict, str, dict]:
    """Replay every policy on one recording of the clip: JSON data, the Markdown table and Fig. 4."""
    frames, info = cfg.frame_source()
    if not info.scored:
        raise ValueError(
            f"compare: {info.name} has no ground truth, and a comparison scores the policies against it; "
            "`flowdet run --policy NAME` runs one policy on it"
        )
    fps = info.fps
    compute = cfg.compute_for(info)
    selection, profile, point = operating_point(fps, cfg.V_used, cfg.platform_scale, cfg.platform, cfg.actions)
    announce(point)
    announce_compute(compute)
    policies = cfg.policy_names()
    for policy in policies:  # bad names fail before the expensive pass
        replay([], selection, policy, profile, cfg.queue_capacity, scheduler=cfg.scheduler, fps=fps)
    recorded, gt = record_frames(
        frames,
        f"flowdet {info.name} seed {info.identity['seed']}",
        selection,
        cfg.c_th,
        CONSUMER_FLOW if cfg.forecast == "flow" else None,
    )
    results, traces, ceiling = score_policies(
        recorded,
        gt,
        selection,
        profile,
        policies,
        cfg.scheduler,
        cfg.queue_capacity,
        fps,
        V_of=None if cfg.V is not None else default_V,
        forecast=ForecastSettings(kind=cfg.forecast),
        slowdown=None if compute.steady else compute.slowdown,
    )
    data = {
        "config": cfg.model_dump(),
        "scenario": info.identity,
        "scenario_fps": fps,
        "operating_point": point.model_dump(),
        "profile": profile.model_dump(),
        "compute": compute.model_dump(),
        "in_force": in_force(
            point,
            V=cfg.V if cfg.V is not None else ", ".join(f"{p} {default_V(p):g}" for p in policies if p in POLICIES),
            width=info.width,
            height=info.height,
            frames=len(recorded),
            compute=compute.profile,
        ),
        "scheduler": cfg.scheduler,
        "timely_ceiling": ceiling.to_record(),
        "policies": results,
    }
    return data, _table(results, point, cfg.scheduler), {"fig4": _fig4(traces, cfg, point, info.identity)}


def _capture_optimum(records: list[dict], summary: dict, costs: np.ndarray, found: np.ndarray, scheduler: str):
    """The capture-time optimum at the policy's own compute (fifo: every frame is processed); None under
    ``latest``, whose skipped frames have no capture-time result to choose."""
    if scheduler != "fifo":
        return None
    best = offline_optimum(costs, found, sum(r["decision"]["latency_ms"] for r in records) / 1e3)
    got = summary["overall"]["capture"]["found"]
    return {**best, "found": got, "fraction": round(got / best["score"], 4) if best["score"] else None}


def _table(results: dict, point: OperatingPoint, scheduler: str) -> str:
    stated = (
        describe(point) + f"; scheduler {scheduler}" + (f"\n\n**Warning**: {point.warning}" if point.warning else "")
    )
    return (
        "# Policies on the same frames\n\n"
        + stated
        + "\n\n"
        + markdown_table(POLICY_HEADER, policy_rows(results))
        + "\n\n"
        + policy_notes(results, scheduler)
        + "\n"
    )


def _fig4(traces: dict, cfg: CompareConfig, point: OperatingPoint, scenario: dict):
    fig, (ax_q, ax_a) = plt.subplots(1, 2, figsize=(12, 4))
    styles = ["-", "--", ":", "-."]  # policies that decide alike overlap: keep each one visible
    for i, (policy, records) in enumerate(traces.items()):
        t = np.array([r["t"] for r in records])
        style = {"ls": styles[i % len(styles)], "lw": max(0.8, 3.0 - 0.5 * i), "label": policy}
        ax_q.plot(t, [r["decision"]["backlog_after"] for r in records], **style)
        found = np.cumsum([r["scores"]["found"] for r in records])
        objects = np.maximum(np.cumsum([r["scores"]["objects"] for r in records]), 1)
        ax_a.plot(t, found / objects, **style)
    ax_q.set_xlabel("sim time [s]")
    ax_q.set_yscale("symlog", linthresh=1.0)
    ax_q.set_ylabel("queue backlog Q [frames] (log above 1)")
    ax_a.set_xlabel("sim time [s]")
    ax_a.set_ylabel("time-average recall")
    for ax in (ax_q, ax_a):
        ax.grid(alpha=0.3)
        ax.legend()
    v = "each policy's default" if cfg.V is None else f"{cfg.V:g}"
    fig.suptitle(
        f"Fig. 4: {scenario['name']} seed {scenario['seed']}, V = {v}, platform scale {point.platform_scale:g} "
        "(model latency)"
    )
    return fig


def write_comparison(cfg: CompareConfig, out: Path) -> list[Path]:
    """Run the comparison and write DIR/compare.json, compare.md and compare_fig4.png."""
    return write_outputs(out, "compare", *compare_policies(cfg))
