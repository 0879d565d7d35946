"""Timely scoring (DESIGN §4.3): a result meets the world as it is when the result becomes available.

A frame captured at t [s] with backlog Q[t] [frames] and a cycle of p [s] yields its result at
t + Q[t] / fps + p; it is scored against the ground truth of the first frame captured at or after
that time (the clip's last frame when none is).
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.scoring.records import FrameRecord
from flowdet_plugin.types import Detections

TIME_TOLERANCE_S = 1e-9  # float noise below this [s] never moves a result to another frame


def available_time(t_capture: float, backlog_frames: float, latency_s: float, fps: float) -> float:
    """When a frame's result is available [s]."""
    return t_capture + backlog_frames / fps + latency_s


def timely_frame(times: list[float], available_t: float) -> int:
    """Index of the first frame captured at or after ``available_t`` [s] (the last frame if none)."""
    i = int(np.searchsorted(np.asarray(times), available_t - TIME_TOLERANCE_S))
    return min(i, len(times) - 1)


def add_timely_scores(
    records: list[FrameRecord], boxes: list[tuple[np.ndarray, np.ndarray, Detections]], fps: float
) -> None:
    """Score each result against the frame at which it becomes available (DESIGN §4.3)."""
    times = [r["t"] for r in records]
    for rec, (_, _, dets) in zip(records, boxes):
        d = rec["decision"]
        available = available_time(rec["t"], d["backlog_before"], d["latency_ms"] / 1e3, fps)
        j = timely_frame(times, available)
        required, ignore, _ = boxes[j]
        rec["available_t"], rec["scored_against_frame"] = round(available, 4), records[j]["frame"]
        rec["timely_scores"] = match_frame(dets.boxes, dets.scores, required, ignore).counts()
