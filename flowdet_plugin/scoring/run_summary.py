"""The summary of one run's frame records: scores overall and per regime, the queue, switches and shares."""

from __future__ import annotations

import numpy as np

from flowdet_plugin.scoring.records import score_summary
from flowdet_plugin.types import SKIPPED, Regime


def summarise(records: list[dict], loop: dict, speed: dict | None = None) -> dict:
    """Scores overall and per regime (capture time and timely), queue statistics, switches, shares, and
    ``speed`` (wall-clock fields) as given. ``loop``: the selection loop's own record
    (``SelectionLoop.record()``: its action names, queue statistics and decision FLOPs).

    Switches and action shares count the processed frames (all of them under ``fifo``; ``latest``
    skips some, counted in ``queue.skipped_frames``).
    """
    frames = len(records)
    regimes = [r.value for r in Regime if any(x["regime"] == r.value for x in records)]
    processed = [x for x in records if x["decision"]["action"] != SKIPPED]

    def shares(chosen: list[dict]) -> dict[str, float]:
        return {
            a: round(sum(1 for x in chosen if x["decision"]["action"] == a) / max(1, len(chosen)), 3)
            for a in loop["actions"]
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
            **loop["queue"],
        },
        "switches": sum(1 for a, b in zip(actions, actions[1:]) if a != b),
        "action_share": shares(processed),
        "action_share_per_regime": {r: shares([x for x in processed if x["regime"] == r]) for r in regimes},
        "decision_flops": loop["decision_flops"],
        **(speed or {}),
    }
