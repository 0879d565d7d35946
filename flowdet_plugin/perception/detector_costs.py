"""A user's detector's cost against ours: each action timed with both networks, in turn, on the same frames.

Every action that runs the user's detector is timed beside the same action with ours (``calibrate.time_actions``:
rotating order so that neither always runs on a cold cache, the networks as deployed, the first frames untimed).
Its cost ratio is the median over frames of its cycle with the user's detector over its cycle with ours on that
frame: paired on a frame, so that what the frame costs either way (its flow, its candidates) and a load that
lasts across the two calls cancel; a median, so that a call the hypervisor or a neighbouring process slowed does
not move it; and a ratio, so that the latency profile of ours, calibrated once (``selection/latency.py``),
carries over to it whatever the host's speed today.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from flowdet_plugin.perception.calibrate import time_actions
from flowdet_plugin.selection.config import Action
from flowdet_plugin.types import Frame

THEIRS = ":user"  # suffix of the timed copy of an action that runs the user's detector


def cost_ratios(
    ours: Sequence[Action],
    theirs: Sequence[Action],
    frames: Sequence[Frame],
    *,
    c_th: float = 0.5,
    warmup: int = 3,
    device: str | None = None,
) -> tuple[dict[str, float], dict[str, dict]]:
    """Per action whose detector differs between ``ours`` and ``theirs`` (the same actions, in order): the median
    over frames of its cycle [ms] with theirs over its cycle with ours, and the median cycles and call counts."""
    if [a.name for a in ours] != [a.name for a in theirs]:
        raise ValueError("cost ratios: ours and theirs must be the same actions, in the same order")
    if len(frames) <= warmup:
        raise ValueError(f"cost ratios: need more than the {warmup} untimed frames, got {len(frames)}")
    pairs = [(a, b) for a, b in zip(ours, theirs) if a.detector != b.detector]
    if not pairs:
        return {}, {}
    timed_actions = [x for a, b in pairs for x in (a, b.model_copy(update={"name": b.name + THEIRS}))]
    timed = time_actions(timed_actions, frames, c_th, warmup=warmup, device=device)
    ratios, stats = {}, {}
    for a, _ in pairs:
        ours_ms, theirs_ms = (np.asarray(timed[name]["ms"]) for name in (a.name, a.name + THEIRS))
        ratios[a.name] = round(float(np.median(theirs_ms / ours_ms)), 4)
        stats[a.name] = {
            "ours_median_ms": round(float(np.median(ours_ms)), 3),
            "theirs_median_ms": round(float(np.median(theirs_ms)), 3),
            "ratio": ratios[a.name],
            "calls": len(timed[a.name]["ms"]),
        }
    return ratios, stats
