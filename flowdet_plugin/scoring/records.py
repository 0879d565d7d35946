"""Per-frame records of a perception run (one line of ``frames.jsonl``) and their score summaries.

Each record holds the frame's time, regime and ego speed, the decision, the detections and the
match counts at capture time; ``timely.add_timely_scores`` adds the timely ones once every frame
is known. Summaries sum the counts overall or per regime (``counts.counts_summary``) over the processed
frames.
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np

from flowdet_plugin.scoring.counts import COUNT_KEYS, counts_summary
from flowdet_plugin.scoring.matching import frame_boxes, match_frame
from flowdet_plugin.types import SKIPPED, Detections, Frame


class _CaptureRecord(TypedDict):
    t: float  # capture time [s]
    frame: int  # frame index in the clip
    regime: str  # stopped / moving / transition
    ego_speed: float  # [m/s]
    decision: dict  # ``Decision.to_record()``
    detections: list[dict]  # ``Detections.to_records()``
    scores: dict[str, int]  # match counts at capture time (``FrameMatch.counts``)


class FrameRecord(_CaptureRecord, total=False):
    """One line of ``frames.jsonl``: a dict at run time (written as JSON), typed for readers and checkers.

    The capture-time fields are always there; the timely ones once ``timely.add_timely_scores`` ran.
    """

    available_t: float  # when the result is available [s]
    scored_against_frame: int  # the frame whose ground truth it meets then
    timely_scores: dict[str, int]  # match counts against that frame
    closed_loop: dict  # the closed loop's truth, estimate and command (``closedloop/runner.py``)


def frame_record(
    t: float,
    index: int,
    regime: str,
    *,
    ego_speed: float,
    decision: dict,
    dets: Detections,
    required: np.ndarray,
    ignore: np.ndarray,
) -> FrameRecord:
    """One line of frames.jsonl (timely scores are added once every frame is known)."""
    return {
        "t": t,
        "frame": index,
        "regime": regime,
        "ego_speed": ego_speed,
        "decision": decision,
        "detections": dets.to_records(),
        "scores": match_frame(dets.boxes, dets.scores, required, ignore=ignore).counts(),
    }


def scored_frame(
    frame: Frame, decision: dict, dets: Detections
) -> tuple[FrameRecord, tuple[np.ndarray, np.ndarray, Detections]]:
    """A rendered frame's record against its own ground truth, and the (required, ignore, detections) that
    its timely scores need once every frame is known (``scoring/timely.add_timely_scores``)."""
    required, ignore = frame_boxes(frame)
    rec = frame_record(
        frame.t,
        frame.index,
        frame.regime.value,
        ego_speed=frame.ego.speed,
        decision=decision,
        dets=dets,
        required=required,
        ignore=ignore,
    )
    return rec, (required, ignore, dets)


def _totals(records: list[FrameRecord], key: str, regime: str | None) -> tuple[dict[str, int], int]:
    """Summed match counts under ``key`` ('scores' or 'timely_scores') and the frame count, over the
    processed frames (a frame the scheduler skipped has no result to score; sAP counts it)."""
    chosen = [x for x in records if (regime is None or x["regime"] == regime) and x["decision"]["action"] != SKIPPED]
    return {k: sum(x[key][k] for x in chosen) for k in COUNT_KEYS}, len(chosen)


def score_summary(records: list[FrameRecord], regime: str | None = None) -> dict:
    """Capture-time and timely scores of ``records`` (all, or those of one ``regime``)."""
    return {
        "capture": counts_summary(*_totals(records, "scores", regime)),
        "timely": counts_summary(*_totals(records, "timely_scores", regime)),
    }
