"""Replay: any policy simulated on recorded outcomes of every action (``perception/recording.py`` records them).

With the ``model`` latency source a decision (and whether the scheduler takes the frame at all)
depends only on the queue and on the outcomes of earlier chosen frames, and each action's output on
a frame does not depend on which action ran on the frame before (Hybrid always sees the previous
frame). So recording every action's outcome per frame and replaying the selection loop over them
gives exactly the decisions and detections a live ``PerceptionStep`` would, for every policy, from
one pass over the frames.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.function_value import FunctionContext
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.schedulers import SchedulerName
from flowdet_plugin.selection.selectors import Selector
from flowdet_plugin.types import Decision, Detections


@dataclass(frozen=True, kw_only=True)
class FrameOutcomes:
    """One frame's ground truth boxes and each action's (detections, candidates, used_flow)."""

    t: float
    index: int
    regime: str
    ego_speed: float
    required: np.ndarray
    ignore: np.ndarray
    outcomes: tuple[tuple[Detections, int, bool], ...]
    wall_s: tuple[float, ...] = ()  # each action's measured run time on this frame [s]
    motions: tuple[np.ndarray, ...] = ()  # per action, each detection's image motion (forecast/box_motion.py)
    motion_s: float | None = None  # measured time of the consumer's flow on this frame [s]


def with_actions(recorded: list[FrameOutcomes], indices: list[int]) -> list[FrameOutcomes]:
    """The recording reduced to the actions at ``indices`` (in that order): what a selection of those alone replays."""
    return [
        replace(
            f,
            outcomes=tuple(f.outcomes[i] for i in indices),
            wall_s=tuple(f.wall_s[i] for i in indices),
            motions=tuple(f.motions[i] for i in indices) if f.motions else (),
        )
        for f in recorded
    ]


def replay(
    recorded: list[FrameOutcomes],
    config: SelectionConfig,
    policy: str | Selector,
    *,
    profile: LatencyProfile,
    queue_capacity: float | None = None,
    measured_scale: float | None = None,
    scheduler: SchedulerName = "fifo",
    fps: float | None = None,
    slowdown: Callable[[float], float] | None = None,
) -> tuple[SelectionLoop, list[tuple[Decision, Detections]]]:
    """The decisions and detections of ``policy`` on the recorded frames (a skipped frame: no detections).

    Latency: the ``model`` profile, or with ``measured_scale`` each action's recorded wall time on
    the frame times that scale (the measured costs of this machine, on an emulated slower platform).
    ``scheduler``, ``fps`` [frames/s] and ``slowdown`` (the platform's compute over time; ``model``
    latency only) as in ``SelectionLoop``.
    """
    latency = "model" if measured_scale is None else "measured"
    loop = SelectionLoop(
        config,
        policy,
        latency,
        profile=profile,
        queue_capacity=queue_capacity,
        scheduler=scheduler,
        fps=fps,
        slowdown=slowdown,
    )
    out = []
    for f in recorded:
        if f.ego_speed is not None:  # what a live step tells the selector by default
            loop.selector.observe_function(FunctionContext(ego_speed_mps=f.ego_speed))
        choice = loop.decide(f.t)
        if choice is None:
            out.append((loop.skip(f.t, f.index), Detections.empty(f.outcomes[0][0].class_names)))
            continue
        dets, candidates, used_flow = f.outcomes[choice.index]
        wall = None if measured_scale is None else f.wall_s[choice.index] * measured_scale
        out.append(
            (
                loop.charge(
                    choice,
                    f.t,
                    f.index,
                    candidates=candidates,
                    detections=len(dets),
                    used_flow=used_flow,
                    wall_s=wall,
                    boxes=dets.boxes,
                ),
                dets,
            )
        )
    return loop, out
