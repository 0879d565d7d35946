"""The consumer of results: where forecasting runs, what it costs there, and what each frame is answered with.

Compute model (docs/design.md §4.3): the detector's processor runs the chosen action behind its queue (the
scheduler says when its result is available). The consumer that receives the result forecasts it,
on a processor of its own: its cost is charged there, so a result becomes *usable* ``cost`` after it
is available, and the detector's cycle does not grow.

- ``none``: a result is used as it is, the moment it arrives.
- ``flow``: the boxes move by the flow inside each box (``box_motion``) over the time from capture
  to use (``shift_by_flow``). The flow is the action's own where it had one (Hybrid's, so the consumer
  only takes the box medians) or the consumer's half-size DIS ultrafast between the result's frame and
  the one before.
- ``kalman``: a constant-velocity Kalman tracker over results (*Towards Streaming Perception*'s
  baseline); no flow. It tracks the operating detections, so what it answers (and sAP scores) is
  its tracks, not a ranked list.

A result's ranked list (``Detections.ranked``, what sAP scores) moves with it: ``flow`` moves every
box of it by its own motion, measured from the same flow.

Each frame (an sAP query) is answered by the newest usable result moved to the frame's time; a
result's timely score is taken at the frame at which it becomes usable, moved to that time.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.flow.estimators import make_estimator
from flowdet_plugin.forecast.box_motion import box_motion
from flowdet_plugin.forecast.forecasters import KalmanForecaster, shift_by_flow
from flowdet_plugin.scoring.streaming import StreamedResult, regime_subsets, stream_records, streaming_ap
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.types import Detections, Frame

ForecasterName = Literal["none", "flow", "kalman"]
FORECASTERS: tuple[str, ...] = get_args(ForecasterName)
DEFAULT_FORECAST: ForecasterName = "flow"  # of `flowdet run`
CONSUMER_FLOW = "dis_ultrafast_x0.5"  # the consumer's own flow: DIS ultrafast on half-size frames
# The consumer's cost per result on this 2-core CPU [ms] (medians of 39 results of stop_and_go seed
# 10003 with both cores busy): DIS ultrafast x0.5 1.6 + per-box medians 2.1; the tracker 2.0. A result
# that brings its own flow (Hybrid) costs the medians only.
COST_MS = {"none": 0.0, "flow": 3.7, "flow_reused": 2.1, "kalman": 2.0}


class ForecastSettings(BaseModel):
    """Which forecaster the consumer runs and its settings (tuned on training seed 10003:
    ``flowdet experiment forecast``)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    kind: ForecasterName = "none"
    gain: float = Field(default=0.7, ge=0.0, description="flow: share of the box motion applied over the horizon")
    deadband_px: float = Field(default=0.5, ge=0.0, description="flow: motion below this is noise [px per frame]")
    accel_px_s2: float = Field(default=300.0, gt=0.0, description="kalman: process noise [px / s^2]")
    consumer_scale: float = Field(default=1.0, gt=0.0, description="the consumer's costs x this")

    def cost_s(self, own_flow: bool = False) -> float:
        """The consumer's cost of one result [s] (``own_flow``: the result brings its action's flow)."""
        key = "flow_reused" if self.kind == "flow" and own_flow else self.kind
        return self.consumer_scale * COST_MS[key] / 1e3


@dataclass(frozen=True, kw_only=True)
class Output:
    """One result as the consumer holds it: the clip position of its frame, its detections, each box's motion
    (``motion_of``'s rows; zeros without flow) and when it becomes usable [s]."""

    capture: int
    detections: Detections
    motion: np.ndarray
    usable_t: float


def motion_boxes(dets: Detections) -> np.ndarray:
    """The boxes a result's motion has rows for: its detections', then its ranked list's (when it has one)."""
    return dets.boxes if dets.scored is None else np.concatenate([dets.boxes, dets.scored.boxes])


def motion_of(flow: np.ndarray | None, dets: Detections, image_wh: tuple[int, int]) -> np.ndarray:
    """Each box's image motion per frame from ``flow`` (previous -> this frame), zeros without one: (N, 4),
    one row per box of ``motion_boxes``."""
    boxes = motion_boxes(dets)
    if flow is None:
        return np.zeros((len(boxes), 4), np.float32)
    return box_motion(flow, boxes, image_wh)


def shift_result(
    dets: Detections,
    motion: np.ndarray,
    horizon_frames: float,
    *,
    image_wh: tuple[int, int],
    settings: ForecastSettings,
) -> Detections:
    """``dets`` and their ranked list moved ``horizon_frames`` ahead by their rows of ``motion`` (``motion_of``)."""
    n = len(dets)
    moved = shift_by_flow(
        dets, motion[:n], horizon_frames, image_wh=image_wh, gain=settings.gain, deadband_px=settings.deadband_px
    )
    if dets.scored is None:
        return moved
    ranked = shift_by_flow(
        dets.scored, motion[n:], horizon_frames, image_wh=image_wh, gain=settings.gain, deadband_px=settings.deadband_px
    )
    return moved.with_scored(ranked)


Answer = Callable[[int, int], Detections]  # (frame position i, output index j) -> output j as frame i gets it


def answers(
    settings: ForecastSettings,
    outputs: Sequence[Output],
    times: Sequence[float],
    *,
    fps: float,
    image_wh: tuple[int, int],
    class_names: tuple[str, ...],
) -> Answer:
    """(i, j) -> output j's detections moved to frame i's time (called in frame order; ``kalman`` keeps state,
    so each use needs an ``answers`` of its own)."""
    if settings.kind == "none":
        return lambda i, j: outputs[j].detections
    if settings.kind == "flow":
        return lambda i, j: shift_result(
            outputs[j].detections,
            outputs[j].motion,
            (times[i] - times[outputs[j].capture]) * fps,
            image_wh=image_wh,
            settings=settings,
        )
    tracker, fed = KalmanForecaster(class_names=class_names, image_wh=image_wh, accel_px_s2=settings.accel_px_s2), [0]

    def tracked(i: int, j: int) -> Detections:
        while fed[0] <= j:
            tracker.update(times[outputs[fed[0]].capture], outputs[fed[0]].detections)
            fed[0] += 1
        return tracker.forecast(times[i])

    return tracked


class MotionSource:
    """Each result's box motion as the ``flow`` consumer measures it: from the action's own flow when it
    brings one, else from the consumer's flow (``flow_name``, default half-size DIS ultrafast) between the
    result's frame and the one before (none for a first frame or after a gap)."""

    def __init__(self, image_wh: tuple[int, int], flow_name: str = CONSUMER_FLOW) -> None:
        self.image_wh, self.flow = image_wh, make_estimator(flow_name)

    def consumer_flow(self, previous: Frame | None, frame: Frame) -> np.ndarray | None:
        """The consumer's flow from ``previous`` to ``frame`` at its working size; None unless they are consecutive."""
        if previous is None or previous.index + 1 != frame.index:
            return None
        return self.flow.working_flow(previous, frame)

    def __call__(
        self, previous: Frame | None, frame: Frame, dets: Detections, own_flow: np.ndarray | None
    ) -> np.ndarray:
        """(N, 4) motion of ``dets`` (``box_motion``)."""
        flow = own_flow if own_flow is not None else self.consumer_flow(previous, frame)
        return motion_of(flow, dets, self.image_wh)


def consumer_outputs(
    records: Sequence[dict],
    detections: Sequence[Detections],
    motions: Sequence[np.ndarray | None],
    *,
    settings: ForecastSettings,
) -> tuple[list[Output], list[float | None]]:
    """The outputs of a run's processed frames and, per record, when its result is usable [s] (None: skipped)."""
    outputs, usable = [], []
    for i, (rec, dets, motion) in enumerate(zip(records, detections, motions)):
        available = rec["decision"]["available_t"]
        if available is None:
            usable.append(None)
            continue
        t = available + settings.cost_s(own_flow=bool(rec["decision"]["used_flow"]))
        motion = np.zeros((len(motion_boxes(dets)), 4), np.float32) if motion is None else motion
        outputs.append(Output(capture=i, detections=dets, motion=motion, usable_t=t))
        usable.append(t)
    return outputs, usable


def score_with_consumer(
    records: list[dict],
    boxes: Sequence[tuple[np.ndarray, np.ndarray, Detections]],
    motions: Sequence[np.ndarray | None],
    *,
    gt: dict,
    fps: float,
    settings: ForecastSettings,
    objects: dict | None = None,
) -> tuple[list[dict], dict]:
    """Timely scores (into ``records``) and the stream and its sAP, each result used as the consumer gives it.

    ``boxes``: per record (required, ignore, detections); ``motions``: per record its result's box
    motion (``MotionSource``; None when not measured). With ``none`` this is the plain scoring.
    """
    dets = [d for _, _, d in boxes]
    outputs, usable = consumer_outputs(records, dets, motions, settings=settings)
    times = [r["t"] for r in records]
    image_wh = (gt["images"][0]["width"], gt["images"][0]["height"]) if gt["images"] else (0, 0)
    names = dets[0].class_names if dets else ()
    output_of = {o.capture: j for j, o in enumerate(outputs)}
    timely = answers(settings, outputs, times, fps=fps, image_wh=image_wh, class_names=names)
    add_timely_scores(
        records,
        list(boxes),
        None if settings.kind == "none" else (lambda i, m: timely(m, output_of[i])),
        usable_t=usable,
    )
    image_ids = [im["id"] for im in gt["images"]]
    stream = stream_records([StreamedResult(o.capture, o.usable_t, o.detections) for o in outputs], image_ids)
    query = (
        None
        if settings.kind == "none"
        else answers(settings, outputs, times, fps=fps, image_wh=image_wh, class_names=names)
    )
    return stream, streaming_ap(gt, stream, fps, subsets=regime_subsets(gt), objects=objects, answer=query)
