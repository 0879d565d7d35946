"""Timely scoring (docs/design.md §4.3): a result meets the world as it is when the result becomes available.

Each processed frame's decision says when its result is available (``available_t`` [s]; the
scheduler's compute model, ``selection/schedulers.py``: under ``fifo`` capture time + Q[t] / fps +
cycle time). The result is scored against the ground truth of the first frame captured at or
after that time. A result available only after the clip's last frame is late: it is scored as an
empty answer to its own frame (every object of it missed, ``scored_against_frame`` None), never
against the last frame. A frame the scheduler skipped has no result and no timely score.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from flowdet_plugin.common.frame_time import first_frame_at
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.scoring.records import FrameRecord
from flowdet_plugin.types import Detections


def add_timely_scores(
    records: list[FrameRecord],
    boxes: list[tuple[np.ndarray, np.ndarray, Detections]],
    answer: Callable[[int, int], Detections] | None = None,
    *,
    usable_t: Sequence[float | None] | None = None,
) -> None:
    """Score each result against the frame at which it becomes available (docs/design.md §4.3).

    ``answer(i, j)``: what record i's result shows when it meets frame j (e.g. its boxes forecast
    to that frame's time; called in record order); by default its own detections. ``usable_t``
    [s]: when each record's result can be used (a consumer's forecast takes time after the result
    arrives); by default its decision's ``available_t``.
    """
    times = [r["t"] for r in records]
    for i, (rec, (_, _, dets)) in enumerate(zip(records, boxes)):
        available = rec["decision"]["available_t"] if usable_t is None else usable_t[i]
        if available is None:
            continue
        j = first_frame_at(times, available)
        if j is None:  # after the clip's end: nothing of it arrived in time
            required, ignore, _ = boxes[i]
            shown = Detections.empty(dets.class_names)
        else:
            required, ignore, _ = boxes[j]
            shown = dets if answer is None else answer(i, j)
        rec["available_t"] = round(available, 4)
        rec["scored_against_frame"] = None if j is None else records[j]["frame"]
        rec["timely_scores"] = match_frame(shown.boxes, shown.scores, required, ignore=ignore).counts()
