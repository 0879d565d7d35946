"""Per-frame records of a perception run (one line of ``frames.jsonl``) and their score summaries.

Each record holds the frame's time, regime and ego speed, the decision, the detections and the
match counts at capture time; ``timely.add_timely_scores`` adds the timely ones once every frame
is known. Summaries sum the counts overall or per regime (``counts.counts_summary``).
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.scoring.counts import COUNT_KEYS, counts_summary
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.types import Detections


def frame_record(
    t: float,
    index: int,
    regime: str,
    ego_speed: float,
    decision: dict,
    dets: Detections,
    required: np.ndarray,
    ignore: np.ndarray,
) -> dict:
    """One line of frames.jsonl (timely scores are added once every frame is known)."""
    return {
        "t": t,
        "frame": index,
        "regime": regime,
        "ego_speed": ego_speed,
        "decision": decision,
        "detections": dets.to_records(),
        "scores": match_frame(dets.boxes, dets.scores, required, ignore).counts(),
    }


def _totals(records: list[dict], key: str, regime: str | None) -> tuple[dict[str, int], int]:
    """Summed match counts under ``key`` ('scores' or 'timely_scores') and the frame count."""
    chosen = [x for x in records if regime is None or x["regime"] == regime]
    return {k: sum(x[key][k] for x in chosen) for k in COUNT_KEYS}, len(chosen)


def score_summary(records: list[dict], regime: str | None = None) -> dict:
    """Capture-time and timely scores of ``records`` (all, or those of one ``regime``)."""
    return {
        "capture": counts_summary(*_totals(records, "scores", regime)),
        "timely": counts_summary(*_totals(records, "timely_scores", regime)),
    }
