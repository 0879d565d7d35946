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
from collections import defaultdict
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from flowdet_plugin.common.camera_size import CameraSize, parse_camera_size
from flowdet_plugin.common.plotting import plt
from flowdet_plugin.common.progress import progress
from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.export.preview import PreviewWriter
from flowdet_plugin.export.staging import check_output_dir, refuse_reading_from, staged_output_dir
from flowdet_plugin.forecast.consumer import (
    DEFAULT_FORECAST,
    ForecasterName,
    ForecastSettings,
    MotionSource,
    score_with_consumer,
)
from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.report import report_beside
from flowdet_plugin.scoring.coco_format import CocoBuilder
from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.scoring.records import score_summary, scored_frame
from flowdet_plugin.scoring.streaming import object_subsets, regime_subsets, streaming_ap, write_stream_files
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, ActionSetName
from flowdet_plugin.selection.config import DEFAULT_POLICY, default_V
from flowdet_plugin.selection.latency import LatencySource
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.operating_point import OperatingPoint, Platform, announce, in_force, operating_point
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SchedulerName
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.sources.recorded import RecordedClip, SourceError
from flowdet_plugin.sources.unlabelled import ImageFolder, VideoFile
from flowdet_plugin.types import SKIPPED, Detections, Frame, Regime
from scenarios.catalogue import load_scenario
from scenarios.compute import ComputeName, ComputeSpec, compute_of
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.spec import ScenarioSpec

REGIME_COLOURS = {"stopped": "#f4cccc", "transition": "#fff2cc", "moving": "#d9ead3"}


SOURCE_FIELDS = ("clip", "video_file", "images")  # RunConfig's frame sources other than a render


class RunConfig(BaseModel):
    """What ``flowdet run`` does; every field has an embedded default."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = "stop_and_go"
    seed: int | None = Field(
        default=None, ge=0, le=EVAL_SEED_MAX, description="held-out seed (default: the scenario's)"
    )
    frames: int | None = Field(default=None, gt=0, description="default: the scenario's duration")
    policy: str = DEFAULT_POLICY
    actions: ActionSetName = Field(
        default=DEFAULT_ACTION_SET, description="action set by name: paper, sizes or full (selection/action_sets.py)"
    )
    latency: LatencySource = "model"
    scheduler: SchedulerName = Field(
        default=DEFAULT_SCHEDULER,
        description="fifo: every frame, in order, on a pipelined processor (b frames in flight); latest: the newest "
        "frame when the processor frees, the overtaken ones skipped",
    )
    compute: ComputeName | None = Field(
        default=None,
        description="the platform's compute over time: steady, bursty or throttled (scenarios/compute.py); default: "
        "the scenario's compute section, steady for a video or images",
    )
    platform_scale: float | None = Field(
        default=None,
        gt=0.0,
        description="model latency x this (> 1 emulates slower hardware); default: follows the camera fps "
        "(selection/operating_point.py)",
    )
    V: float | None = Field(
        default=None,
        ge=0.0,
        description="Lyapunov trade-off; default the policy's (lyapunov_timely 3, the others 0.1; the paper's 90 "
        "never switches within a clip here)",
    )
    queue_capacity: float | None = Field(
        default=300.0, gt=0.0, description="frames buffered before the oldest are dropped"
    )
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)
    size: CameraSize | None = Field(default=None, description="camera WxH [px] instead of the scenario's, e.g. 320x192")
    fps: float | None = Field(
        default=None, gt=0.0, le=120.0, description="camera frames per second instead of the scenario's"
    )
    platform: Platform = Field(
        default="measured-here", description="latency profile: measured-here, paper-cpu or paper-gpu"
    )
    video: bool = True
    render_process: bool = Field(
        default=True,
        description="simulate and render in a second process, a few frames ahead of perception (the same outputs, "
        "byte for byte); false: everything in this process",
    )
    forecast: ForecasterName = Field(
        default=DEFAULT_FORECAST,
        description="the consumer's forecast of each result to the time it is used: none, flow (the flow inside "
        "each box) or kalman (a tracker over results); charged to the consumer, not the detector's queue",
    )
    clip: str | None = Field(
        default=None, description="a folder `flowdet render` wrote: its frames and ground truth instead of a render"
    )
    video_file: str | None = Field(default=None, description="a video file: frames without ground truth")
    images: str | None = Field(default=None, description="a folder of images: frames without ground truth")

    @model_validator(mode="after")
    def _one_source(self) -> RunConfig:
        given = [k for k in SOURCE_FIELDS if getattr(self, k) is not None]
        if len(given) > 1:
            raise ValueError(f"give one frame source, not {' and '.join(given)}")
        fixed = {"clip": ("seed", "size", "fps"), "video_file": ("seed", "size"), "images": ("seed", "size")}
        for name in fixed.get(given[0], ()) if given else ():
            if getattr(self, name) is not None:
                raise ValueError(f"{name}: the frames of {given[0]} are already made; it cannot change them")
        if given and "scenario" in self.model_fields_set:
            raise ValueError(f"scenario: give a scenario or {given[0]}, not both")
        return self

    def inputs(self) -> list[Path]:
        """The files or folders the frames are read from (none for a render)."""
        return [Path(getattr(self, k)) for k in SOURCE_FIELDS if getattr(self, k) is not None]

    def frame_source(self):
        """The frames to run on, and what the run records of them (``FrameSourceInfo``)."""
        if self.clip is not None:
            clip = RecordedClip(Path(self.clip), frames=self.frames)
            return clip, FrameSourceInfo.of_spec(clip.spec, clip.seed)
        if self.video_file is not None:
            frames = VideoFile(Path(self.video_file), self.fps, self.frames)
        elif self.images is not None:
            frames = ImageFolder(Path(self.images), self.fps, self.frames)
        else:
            spec = self.scenario_spec()
            clip = SimulatedClip(spec, seed=self.seed, frames=self.frames, pipelined=self.render_process)
            return clip, FrameSourceInfo.of_spec(spec, clip.seed)
        info = FrameSourceInfo(frames.name, frames.fps, frames.width, frames.height, frames.identity(), scored=False)
        return frames, info

    def compute_for(self, info: FrameSourceInfo) -> ComputeSpec:
        """The compute profile in force: ``compute`` as given, else the frames' scenario's (steady without one)."""
        return info.compute if self.compute is None else compute_of(self.compute)

    @property
    def V_used(self) -> float:
        """V as given, else the policy's default (``selection.config.default_V``)."""
        return default_V(self.policy) if self.V is None else self.V

    def scenario_spec(self) -> ScenarioSpec:
        """The scenario, with the camera size and frame rate replaced where ``size`` / ``fps`` are given."""
        spec = load_scenario(self.scenario)
        camera = {}
        if self.size is not None:
            camera["width"], camera["height"] = parse_camera_size(self.size)
        if self.fps is not None:
            camera["fps"] = self.fps  # the duration stays: frames = duration x fps
        return spec.with_overrides(camera=camera) if camera else spec


@dataclass(frozen=True)
class FrameSourceInfo:
    """What a run needs to know of its frames: a name, the rate [frames/s], the size [px], the summary's
    ``scenario`` record, and whether they carry ground truth to score against."""

    name: str
    fps: float
    width: int
    height: int
    identity: dict
    scored: bool
    compute: ComputeSpec = ComputeSpec()  # the scenario's compute profile (steady without a scenario)

    @classmethod
    def of_spec(cls, spec: ScenarioSpec, seed: int) -> FrameSourceInfo:
        """A scenario's frames (rendered or recorded): they carry ground truth."""
        c = spec.camera
        return cls(spec.name, c.fps, c.width, c.height, spec.identity(seed), scored=True, compute=spec.compute)


def announce_compute(compute: ComputeSpec) -> None:
    """The compute profile on stderr before a long run starts, unless it is steady."""
    if not compute.steady:
        print(f"flowdet: compute {compute.describe()}", file=sys.stderr)


def unscored_record(t: float, index: int, decision: dict, dets: Detections) -> dict:
    """One line of frames.jsonl for a frame without ground truth: its time [s], decision and detections."""
    return {
        "t": t,
        "frame": index,
        "regime": None,
        "ego_speed": None,
        "decision": decision,
        "detections": dets.to_records(),
    }


def annotate(frame: Frame, dets: Detections, decision: dict) -> np.ndarray:
    """RGB image with detections (magenta), ground truth where known (green) and a status line."""
    image = frame.rgb.copy()
    if frame.objects is not None:
        required, _ = frame_boxes(frame)
        for x0, y0, x1, y1 in required.astype(int):
            cv2.rectangle(image, (x0, y0), (x1, y1), (60, 220, 60), 1)
    for x0, y0, x1, y1 in dets.boxes.astype(int):
        cv2.rectangle(image, (x0, y0), (x1, y1), (255, 0, 255), 1)
    ego = "" if frame.ego is None else f"{frame.ego.speed:4.1f} m/s "
    regime = "no ground truth" if frame.regime is None else frame.regime.value
    status = f"t={frame.t:5.1f}s {ego}{regime:10s} {decision['action']:7s} Q={decision['backlog_after']:6.1f}"
    cv2.rectangle(image, (0, 0), (image.shape[1], 16), (0, 0, 0), -1)
    cv2.putText(image, status, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def summarise(records: list[dict], loop: SelectionLoop, speed: dict | None = None) -> dict:
    """Scores overall and per regime (capture time and timely), queue statistics, switches, shares, and
    ``speed`` (wall-clock fields) as given.

    Switches and action shares count the processed frames (all of them under ``fifo``; ``latest``
    skips some, counted in ``queue.skipped_frames``).
    """
    frames = len(records)
    regimes = [r.value for r in Regime if any(x["regime"] == r.value for x in records)]
    processed = [x for x in records if x["decision"]["action"] != SKIPPED]

    def shares(chosen: list[dict]) -> dict[str, float]:
        return {
            a.name: round(sum(1 for x in chosen if x["decision"]["action"] == a.name) / max(1, len(chosen)), 3)
            for a in loop.actions
        }

    q = np.array([x["decision"]["backlog_after"] for x in records])
    actions = [x["decision"]["action"] for x in processed]
    scored = "scores" in records[0]  # frames without ground truth have none
    return {
        "frames": frames,
        **({"overall": score_summary(records)} if scored else {}),
        **({"per_regime": {r: score_summary(records, r) for r in regimes}} if scored else {}),
        "queue": {
            "time_average": round(float(q.mean()), 3),
            "max": round(float(q.max()), 3),
            "final": round(float(q[-1]), 3),
            "dropped_frames": loop.queue.overflows,  # frames whose cycle overflowed the buffer
            "dropped_work": round(loop.queue.dropped, 3),  # the backlog it discarded [frames of work]
            "capacity": loop.queue.capacity,
            "scheduler": loop.scheduler,
            "skipped_frames": loop.queue.skipped,
        },
        "switches": sum(1 for a, b in zip(actions, actions[1:]) if a != b),
        "action_share": shares(processed),
        "action_share_per_regime": {r: shares([x for x in processed if x["regime"] == r]) for r in regimes},
        "decision_flops": loop.selector.decision_flops,
        **(speed or {}),
    }


def regime_runs(regimes: list[str]) -> list[tuple[int, int, str]]:
    """(first, last, regime) of each run of consecutive frames in the same regime."""
    runs = []
    for i, regime in enumerate(regimes):
        if runs and runs[-1][2] == regime:
            runs[-1] = (runs[-1][0], i, regime)
        else:
            runs.append((i, i, regime))
    return runs


QUEUE_LEGEND = {
    "fifo": "Q [frames]: the paper's queue backlog",
    "latest": "Q [frames]: the processor's lag (latest)",
}


def plot_run(records: list[dict], out: Path, fps: float, scheduler: str) -> None:
    """queue.png (backlog, frames run with flow, ego speed and regimes; recall where scored), latency_cdf.png;
    the backlog's legend says what Q is under ``scheduler``."""
    scored = "scores" in records[0]
    t = np.array([x["t"] for x in records])
    q = np.array([x["decision"]["backlog_after"] for x in records])
    processed = np.array([x["decision"]["action"] != SKIPPED for x in records])
    fig, axes = plt.subplots(2 if scored else 1, 1, figsize=(10, 6 if scored else 3.5), sharex=True, squeeze=False)
    ax_q = axes[0, 0]
    for ax in axes[:, 0]:
        for first, last, regime in regime_runs([x["regime"] for x in records]):  # one patch per run of frames
            if regime is not None:
                ax.axvspan(t[first] - 0.5 / fps, t[last] + 0.5 / fps, color=REGIME_COLOURS[regime], lw=0)
    ax_q.plot(t, q, color="k", label=QUEUE_LEGEND[scheduler])
    flow = np.array([x["decision"]["used_flow"] for x in records])
    ax_q.scatter(t[flow], q[flow], s=4, color="tab:orange", label="frames run with flow")
    skipped = ~processed
    if skipped.any():
        ax_q.scatter(t[skipped], q[skipped], s=4, color="tab:grey", marker="x", label="frames skipped (latest)")
    ax_q.set_ylabel("Q [frames]")
    ax_q.legend(loc="upper left", fontsize=8)
    if not scored:
        ax_q.set_xlabel("time [s] (index / fps; no ground truth: no recall, ego speed or regimes)")
    else:
        speed_ax = ax_q.twinx()
        speed_ax.plot(t, [x["ego_speed"] for x in records], color="tab:blue", alpha=0.6)
        speed_ax.set_ylabel("ego speed [m/s]", color="tab:blue")
        found = np.array([x["scores"]["found"] for x in records], float) * processed
        objects = np.array([x["scores"]["objects"] for x in records], float) * processed
        k = min(15, len(records))  # rolling window [frames]
        recall = np.convolve(found, np.ones(k), "same") / np.maximum(np.convolve(objects, np.ones(k), "same"), 1)
        ax_r = axes[1, 0]
        ax_r.plot(t, recall, color="tab:green")
        ax_r.set_ylabel(f"recall ({k}-frame window, processed frames)")
        ax_r.set_xlabel("sim time [s]  (shading: red stopped, yellow transition, green moving)")
    fig.savefig(out / "queue.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    by_action = defaultdict(list)
    for x in records:
        if x["decision"]["action"] != SKIPPED:
            by_action[x["decision"]["action"]].append(x["decision"]["latency_ms"])
    for name, values in by_action.items():
        v = np.sort(values)
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=f"{name} ({v.size} frames)")
    ax.set_xlabel("latency charged to the queue [ms]")
    ax.set_ylabel("CDF")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(out / "latency_cdf.png", dpi=100, bbox_inches="tight")
    plt.close(fig)


def run_speed(clock: StageClock, frames: int, loop_s: float) -> dict:
    """The wall-clock fields of a summary: ms per frame of each stage (in whichever process it ran) and
    frames/s over the whole frame loop [s] (setup of the world and the first frame included)."""
    return {
        "wall_ms_per_frame": clock.ms_per(frames),
        "frames_per_second": round(frames / max(loop_s, 1e-9), 2),
    }


def _as_delivered(gt: dict, stream: list[dict], fps: float) -> dict:
    """sAP of the results as delivered, without the consumer's forecast: what ``results.stream.json`` rescores to."""
    return streaming_ap(gt, stream, fps, 0.0, regime_subsets(gt), object_subsets(gt))


def run_scenario(cfg: RunConfig, out: Path, overwrite: bool = False) -> dict:
    """Run the perception loop on the config's frames (a render, a recorded clip, a video or images) and
    write every output into ``out``; the summary. Frames without ground truth are not scored."""
    frames, info = cfg.frame_source()  # a bad source fails before the output folder is looked at
    refuse_reading_from(out, cfg.inputs())
    check_output_dir(out, overwrite)  # before any work
    fps = info.fps
    selection, profile, point = operating_point(fps, cfg.V_used, cfg.platform_scale, cfg.platform, cfg.actions)
    announce(point)
    compute = cfg.compute_for(info)
    announce_compute(compute)
    step = PerceptionStep(
        selection,
        cfg.policy,
        cfg.latency,
        profile,
        cfg.c_th,
        None,
        cfg.queue_capacity,
        cfg.scheduler,
        fps,
        slowdown=None if compute.steady else compute.slowdown,
    )
    clock = frames.clock  # the source's stages (world and camera, or reading) and this loop's
    records, boxes, motions, previous = [], [], [], None
    settings = ForecastSettings(kind=cfg.forecast)
    source = MotionSource((info.width, info.height)) if cfg.forecast == "flow" and info.scored else None
    coco = CocoBuilder(f"flowdet run {info.name} seed {info.identity['seed']}")
    with staged_output_dir(out, overwrite=overwrite, command="run") as stage, closing(step):
        video = PreviewWriter(stage / "annotated.mp4", fps) if cfg.video else None
        frames_iter = iter(
            progress(
                frames,
                total=frames.rendered_count,
                desc=f"flowdet run {info.name} ({cfg.policy})",
                unit="frame",
            )
        )
        start = time.perf_counter()
        for frame in frames_iter:
            with clock("perception"):
                dets, decision = step(frame)
            with clock("consumer_motion"):  # the consumer's measurement, on its own processor: not charged to the queue
                if source is not None:
                    motions.append(None if decision.skipped else source(previous, frame, dets, step.last_flow))
            previous = frame
            with clock("scoring_and_writing"):
                if info.scored:
                    rec, scored = scored_frame(frame, decision.to_record(), dets)
                    boxes.append(scored)
                    coco.add(frame, f"{frame.index:06d}")
                else:
                    rec = unscored_record(frame.t, frame.index, decision.to_record(), dets)
                records.append(rec)
            with clock("video"):
                if video is not None:
                    video.add_image(annotate(frame, dets, rec["decision"]))
        with clock("video"):
            if video is not None:
                video.close()
        if not records:
            raise SourceError(f"{info.name}: no frames to run on")
        loop_s = time.perf_counter() - start
        summary = {
            "config": cfg.model_dump(),
            "scenario": info.identity,
            "scenario_fps": fps,
            "operating_point": point.model_dump(),
            "actions": [a.model_dump(mode="json") for a in step.actions],
            "profile": profile.model_dump(),
            "compute": compute.model_dump(),
            "in_force": in_force(
                point, V=cfg.V_used, width=info.width, height=info.height, frames=len(records), compute=compute.profile
            ),
        }
        if info.scored:
            gt = coco.to_dict()
            with clock("streaming_scores"):  # before the summary reads the clock and the records' timely scores
                stream, streaming = score_with_consumer(
                    records, boxes, motions or [None] * len(records), gt, fps, settings, object_subsets(gt)
                )
            write_stream_files(stage, gt, stream)
            scoring = {
                "streaming": streaming,
                **({} if cfg.forecast == "none" else {"streaming_as_delivered": _as_delivered(gt, stream, fps)}),
                "forecast": {
                    **settings.model_dump(),
                    "consumer_ms": {"own_flow": 1e3 * settings.cost_s(True), "other": 1e3 * settings.cost_s(False)},
                },
            }
        else:
            scoring = {
                "scored": False,
                "not_scored_because": f"{info.name} has no ground truth (a video or images): detections, decisions "
                "and the queue only",
            }
        summary |= {**summarise(records, step.loop, run_speed(clock, len(records), loop_s)), **scoring}
        with open(stage / "frames.jsonl", "w") as fh:
            for rec in records:
                fh.write(json.dumps(rec) + "\n")
        (stage / "summary.json").write_text(json.dumps(summary, indent=2))
        plot_run(records, stage, fps, cfg.scheduler)
        report_beside(stage)
    return summary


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
