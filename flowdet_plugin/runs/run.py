"""``flowdet run SCENARIO``: the main job. Perception with stabilised selection on a rendered clip.

Every frame goes through the perception step (selector -> ODN or Hybrid -> queue). The run
writes into DIR:

- ``frames.jsonl``: per frame: t, regime, ego speed, the decision record, the detections, and the
  frame's scores at capture time and timely;
- ``summary.json``: scores overall and per regime (capture time and timely), time-average and max
  Q, frames dropped on overflow, switches, the Hybrid share per regime, decision FLOPs, and the
  wall time per stage;
- ``queue.png`` (backlog and recall over time, ego speed and regimes shaded), ``latency_cdf.png``;
- ``annotated.mp4``: boxes, the chosen model, Q and the ego speed.

Timely scoring (docs/design.md §4.3): a result is available at capture time + queueing (Q[t] / fps) +
its latency, and is scored against the ground truth of the first frame at or after that time.
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path

from flowdet_plugin.common.progress import progress
from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.export.annotate import annotate
from flowdet_plugin.export.preview import PreviewWriter
from flowdet_plugin.export.run_plots import plot_run
from flowdet_plugin.export.staging import check_output_dir, refuse_reading_from, staged_output_dir
from flowdet_plugin.forecast.consumer import (
    ForecastSettings,
    MotionSource,
    score_with_consumer,
)
from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.report import report_beside
from flowdet_plugin.runs.config import RunConfig
from flowdet_plugin.runs.user_detector import detector_setup
from flowdet_plugin.scoring.coco_format import CocoBuilder
from flowdet_plugin.scoring.records import scored_frame
from flowdet_plugin.scoring.run_summary import summarise
from flowdet_plugin.scoring.streaming import object_subsets, regime_subsets, streaming_ap, write_stream_files
from flowdet_plugin.selection.operating_point import OperatingPoint, announce, in_force
from flowdet_plugin.sources.clip_folder import SourceError
from flowdet_plugin.types import Detections
from scenarios.compute import ComputeSpec


def announce_compute(compute: ComputeSpec) -> None:
    """The compute profile on stderr before a long run starts, unless it is steady."""
    if not compute.steady:
        print(f"flowdet: compute {compute.describe()}", file=sys.stderr)


def unscored_record(t: float, index: int, decision: dict, *, dets: Detections) -> dict:
    """One line of frames.jsonl for a frame without ground truth: its time [s], decision and detections."""
    return {
        "t": t,
        "frame": index,
        "regime": None,
        "ego_speed": None,
        "decision": decision,
        "detections": dets.to_records(),
    }


def run_speed(clock: StageClock, frames: int, loop_s: float) -> dict:
    """The wall-clock fields of a summary: ms per frame of each stage (in whichever process it ran) and
    frames/s over the whole frame loop [s] (setup of the world and the first frame included)."""
    return {
        "wall_ms_per_frame": clock.ms_per(frames),
        "frames_per_second": round(frames / max(loop_s, 1e-9), 2),
    }


def _as_delivered(gt: dict, stream: list[dict], fps: float) -> dict:
    """sAP of the results as delivered, without the consumer's forecast: what ``results.stream.json`` rescores to."""
    return streaming_ap(gt, stream, fps, eta=0.0, subsets=regime_subsets(gt), objects=object_subsets(gt))


@dataclass
class FrameLoop:
    """What the frame loop of a run collects: each frame's record, its scored boxes (frames with ground
    truth), the consumer's box motions (the flow forecast) and the clip's COCO ground truth."""

    records: list[dict] = field(default_factory=list)
    boxes: list = field(default_factory=list)
    motions: list = field(default_factory=list)
    loop_s: float = 0.0  # [s] wall time of the whole loop


def _perceive(frames, step: PerceptionStep, *, info, cfg: RunConfig, coco: CocoBuilder, video) -> FrameLoop:
    """Every frame through the perception step, the consumer's motion, scoring and the video, each stage
    timed on the source's clock."""
    clock, loop, previous = frames.clock, FrameLoop(), None
    source = MotionSource((info.width, info.height)) if cfg.forecast == "flow" and info.scored else None
    start = time.perf_counter()
    shown = progress(frames, total=frames.rendered_count, desc=f"flowdet run {info.name} ({cfg.policy})", unit="frame")
    for frame in iter(shown):
        with clock("perception"):
            dets, decision = step(frame)
        with clock("consumer_motion"):  # the consumer's measurement, on its own processor: not charged to the queue
            if source is not None:
                loop.motions.append(None if decision.skipped else source(previous, frame, dets, step.last_flow))
        previous = frame
        with clock("scoring_and_writing"):
            if info.scored:
                rec, scored = scored_frame(frame, decision.to_record(), dets)
                loop.boxes.append(scored)
                coco.add(frame, f"{frame.index:06d}")
            else:
                rec = unscored_record(frame.t, frame.index, decision.to_record(), dets=dets)
            loop.records.append(rec)
        with clock("video"):
            if video is not None:
                video.add_image(annotate(frame, dets, rec["decision"]))
    with clock("video"):
        if video is not None:
            video.close()
    if not loop.records:
        raise SourceError(f"{info.name}: no frames to run on")
    loop.loop_s = time.perf_counter() - start
    return loop


def _streaming_part(loop: FrameLoop, *, gt: dict, fps: float, cfg: RunConfig, stage: Path, clock) -> dict:
    """sAP of the answers the consumer gives (forecast or not), the stream files, and the forecast's
    settings and costs: the summary's scoring fields."""
    settings = ForecastSettings(kind=cfg.forecast)
    with clock("streaming_scores"):  # before the summary reads the clock and the records' timely scores
        stream, streaming = score_with_consumer(
            loop.records,
            loop.boxes,
            loop.motions or [None] * len(loop.records),
            gt=gt,
            fps=fps,
            settings=settings,
            objects=object_subsets(gt),
        )
    write_stream_files(stage, gt, stream)
    return {
        "streaming": streaming,
        **({} if cfg.forecast == "none" else {"streaming_as_delivered": _as_delivered(gt, stream, fps)}),
        "forecast": {
            **settings.model_dump(),
            "consumer_ms": {"own_flow": 1e3 * settings.cost_s(True), "other": 1e3 * settings.cost_s(False)},
        },
    }


def run_scenario(cfg: RunConfig, out: Path, overwrite: bool = False) -> dict:
    """Run the perception loop on the config's frames (a render, a recorded clip, a video or images) and
    write every output into ``out``; the summary. Frames without ground truth are not scored."""
    frames, info = cfg.frame_source()  # a bad source fails before the output folder is looked at
    refuse_reading_from(out, cfg.inputs())
    check_output_dir(out, overwrite)  # before any work
    fps = info.fps
    setup, detector = detector_setup(
        fps,
        detector=cfg.detector,
        V=cfg.V_used,
        platform_scale=cfg.platform_scale,
        platform=cfg.platform,
        actions=cfg.actions,
    )
    announce(setup.point)
    compute = cfg.compute_for(info)
    announce_compute(compute)
    step = PerceptionStep(
        setup.selection,
        cfg.policy,
        cfg.latency,
        profile=setup.profile,
        c_th=cfg.c_th,
        device=None,
        queue_capacity=cfg.queue_capacity,
        scheduler=cfg.scheduler,
        fps=fps,
        slowdown=None if compute.steady else compute.slowdown,
    )
    coco = CocoBuilder(f"flowdet run {info.name} seed {info.identity['seed']}")
    with staged_output_dir(out, overwrite=overwrite, command="run") as stage, closing(step):
        video = PreviewWriter(stage / "annotated.mp4", fps) if cfg.video else None
        loop = _perceive(frames, step, info=info, cfg=cfg, coco=coco, video=video)
        summary = _settings_record(
            cfg, info, setup=setup, actions=step.actions, compute=compute, frames=len(loop.records)
        ) | ({"detector": detector} if detector else {})
        if info.scored:
            scoring = _streaming_part(loop, gt=coco.to_dict(), fps=fps, cfg=cfg, stage=stage, clock=frames.clock)
        else:
            scoring = {
                "scored": False,
                "not_scored_because": f"{info.name} has no ground truth (a video or images): detections, decisions "
                "and the queue only",
            }
        speed = run_speed(frames.clock, len(loop.records), loop.loop_s)
        summary |= {**summarise(loop.records, step.loop.record(), speed), **scoring}
        with open(stage / "frames.jsonl", "w") as fh:
            for rec in loop.records:
                fh.write(json.dumps(rec) + "\n")
        (stage / "summary.json").write_text(json.dumps(summary, indent=2))
        plot_run(loop.records, stage, fps, scheduler=cfg.scheduler)
        report_beside(stage)
    return summary


def _settings_record(cfg: RunConfig, info, *, setup, actions, compute, frames: int) -> dict:
    """summary.json's opening: the config, the frames' identity, and the operating point, actions, latency
    profile and compute in force (``frames``: how many the run processed)."""
    return {
        "config": cfg.model_dump(),
        "scenario": info.identity,
        "scenario_fps": info.fps,
        "operating_point": setup.point.model_dump(),
        "actions": [a.model_dump(mode="json") for a in actions],
        "profile": setup.profile.model_dump(),
        "compute": compute.model_dump(),
        "in_force": in_force(
            setup.point, V=cfg.V_used, width=info.width, height=info.height, frames=frames, compute=compute.profile
        ),
    }


def summary_lines(summary: dict) -> list[str]:
    """A few lines for the terminal."""
    lines = []
    if "operating_point" in summary:
        point = OperatingPoint(**summary["operating_point"])
        lines += [f"warning: {point.warning}"] if point.warning else []
    lines += [
        f"{summary['frames']} frames, {summary['frames_per_second']} frames/s; queue: time-average "
        f"{summary['queue']['time_average']}, max {summary['queue']['max']}, "
        f"dropped {summary['queue']['dropped_frames']}"
        + (f", skipped {summary['queue']['skipped_frames']} (latest)" if summary["queue"].get("skipped_frames") else "")
        + f"; switches {summary['switches']}"
    ]
    if "overall" not in summary:
        return [*lines, f"  not scored: {summary['not_scored_because']}; action share {summary['action_share']}"]
    for name, s in [("overall", summary["overall"]), *summary["per_regime"].items()]:
        c, t = s["capture"], s["timely"]
        share = summary["action_share_per_regime"].get(name)
        stream = summary.get("streaming", {}).get(name)
        sap = (
            f"  sAP50 {stream['sAP50']} (miss {stream['miss']}, lag {stream['mean_lag_frames']} frames)"
            if stream
            else ""
        )
        lines.append(
            f"  {name:10s} recall {c['recall']}  precision {c['precision']}  timely recall {t['recall']}{sap}"
            + (f"  share {share}" if share else "")
        )
    return lines
