"""A policy replayed on a recording and scored: capture, timely, streaming AP, the offline optimum and
the timely ceiling."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from flowdet_plugin.forecast.consumer import ForecastSettings, score_with_consumer
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.scoring.records import frame_record
from flowdet_plugin.scoring.run_summary import summarise
from flowdet_plugin.scoring.streaming import object_subsets
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.offline_optimum import offline_optimum
from flowdet_plugin.selection.replay import FrameOutcomes, replay
from flowdet_plugin.selection.schedulers import SchedulerName
from flowdet_plugin.selection.selectors import Selector
from flowdet_plugin.selection.timely_ceiling import TimelyCeiling, timely_ceiling
from flowdet_plugin.types import Detections


def replay_records(
    recorded: list[FrameOutcomes],
    selection: SelectionConfig,
    policy: str | Selector,
    *,
    profile: LatencyProfile,
    capacity: float | None,
    fps: float,
    measured_scale: float | None = None,
    scheduler: SchedulerName = "fifo",
    slowdown: Callable[[float], float] | None = None,
) -> tuple[SelectionLoop, list[dict], list[Detections]]:
    """``policy`` replayed on a recording: its loop, one ``frames.jsonl`` record per frame (timely scores
    too) and each frame's detections (none on a frame the scheduler skipped). ``slowdown``: the platform's
    compute over time (``SelectionLoop``)."""
    loop, steps = replay(
        recorded,
        selection,
        policy,
        profile=profile,
        queue_capacity=capacity,
        measured_scale=measured_scale,
        scheduler=scheduler,
        fps=fps,
        slowdown=slowdown,
    )
    records = [
        frame_record(
            f.t,
            f.index,
            f.regime,
            ego_speed=f.ego_speed,
            decision=d.to_record(),
            dets=dets,
            required=f.required,
            ignore=f.ignore,
        )
        for f, (d, dets) in zip(recorded, steps)
    ]
    add_timely_scores(records, [(f.required, f.ignore, dets) for f, (_, dets) in zip(recorded, steps)])
    return loop, records, [dets for _, dets in steps]


def score_replay(
    recorded: list[FrameOutcomes],
    records: list[dict],
    dets: list[Detections],
    *,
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
    return score_with_consumer(records, boxes, motions, gt=gt, fps=fps, settings=settings, objects=objects)


def outcome_tables(
    recorded: list[FrameOutcomes],
    profile: LatencyProfile,
    selection: SelectionConfig,
    *,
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
        [match_frame(d.boxes, d.scores, f.required, ignore=f.ignore).counts()["found"] for d, _, _ in f.outcomes]
        for f in recorded
    ]
    return np.array(costs), np.array(found, float)


def ceiling_of(
    recorded: list[FrameOutcomes],
    selection: SelectionConfig,
    costs: np.ndarray,
    *,
    scheduler: SchedulerName,
    fps: float,
    capacity: float | None,
) -> TimelyCeiling:
    """The timely ceiling of a recording (``selection/timely_ceiling.py``); ``costs`` [s]: ``outcome_tables``."""
    memo: dict[tuple[int, int, int], int] = {}

    def found(i: int, a: int, j: int) -> int:
        if (i, a, j) not in memo:
            dets = recorded[i].outcomes[a][0]
            memo[i, a, j] = match_frame(
                dets.boxes, dets.scores, recorded[j].required, ignore=recorded[j].ignore
            ).counts()["found"]
        return memo[i, a, j]

    services = [a.service for a in selection.actions]
    times = [f.t for f in recorded]
    return timely_ceiling(
        times,
        costs,
        services,
        found=found,
        scheduler=scheduler,
        w_fps=selection.weights.w_fps,
        fps=fps,
        capacity=capacity,
    )


def score_policies(
    recorded: list[FrameOutcomes],
    gt: dict,
    selection: SelectionConfig,
    *,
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
    costs, found = outcome_tables(recorded, profile, selection, slowdown=slowdown)
    if ceiling is None:
        ceiling = ceiling_of(recorded, selection, costs, scheduler=scheduler, fps=fps, capacity=capacity)
    results, traces = {}, {}
    names = [a.name for a in selection.actions]
    for policy in policies:
        mine = selection if V_of is None else selection.with_V(V_of(policy))
        loop, records, chosen = replay_records(
            recorded, mine, policy, profile=profile, capacity=capacity, fps=fps, scheduler=scheduler, slowdown=slowdown
        )
        # the ceiling bounds results as computed; the consumer's forecast (below) rescores them
        as_computed = sum(r["timely_scores"]["found"] for r in records if "timely_scores" in r)
        _, streaming = score_replay(
            recorded,
            records,
            chosen,
            gt=gt,
            fps=fps,
            settings=forecast or ForecastSettings(),
            names=names,
            objects=object_subsets(gt),
        )
        summary = summarise(records, loop.record())
        summary["streaming"] = streaming
        summary["offline_optimum"] = _capture_optimum(records, summary, costs, found, scheduler)
        summary["timely_ceiling"] = {
            **ceiling.to_record(),
            "found": as_computed,
            "fraction": round(as_computed / ceiling.upper, 4) if ceiling.upper else None,
        }
        results[policy], traces[policy] = summary, records
    return results, traces, ceiling


def _capture_optimum(records: list[dict], summary: dict, costs: np.ndarray, found: np.ndarray, scheduler: str):
    """The capture-time optimum at the policy's own compute (fifo: every frame is processed); None under
    ``latest``, whose skipped frames have no capture-time result to choose."""
    if scheduler != "fifo":
        return None
    best = offline_optimum(costs, found, sum(r["decision"]["latency_ms"] for r in records) / 1e3)
    got = summary["overall"]["capture"]["found"]
    return {**best, "found": got, "fraction": round(got / best["score"], 4) if best["score"] else None}
