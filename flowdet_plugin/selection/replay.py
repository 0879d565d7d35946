"""Replay: every action run once per frame, then any policy simulated on those outcomes.

With the ``model`` latency source a decision depends only on the queue and on the outcomes of
earlier chosen frames, and each action's output on a frame does not depend on which action ran on
the frame before (Hybrid always sees the previous frame). So recording every action's outcome per
frame and replaying the selection loop over them gives exactly the decisions and detections a
live ``PerceptionStep`` would, for every policy, from one pass over the frames.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.perception import ActionRunner, Decision, SelectionLoop
from flowdet_plugin.types import Detections, Frame


@dataclass(frozen=True)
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


def record_outcomes(frames: Iterable[Frame], config: SelectionConfig, c_th: float = 0.5, device: str | None = None, total: int | None = None) -> list[FrameOutcomes]:
    """Run every action of ``config`` on every frame."""
    detectors = {name: open_detector(name, device) for name in {a.detector for a in config.actions}}
    runners = [ActionRunner(a, detectors[a.detector], c_th) for a in config.actions]
    recorded = []
    for frame in tqdm(frames, total=total, desc="run every action", unit="frame", file=sys.stderr):
        required, ignore = frame_boxes(frame)
        outcomes, wall = [], []
        for runner in runners:
            t0 = time.perf_counter()
            outcomes.append(runner.run(frame))
            wall.append(time.perf_counter() - t0)
        recorded.append(FrameOutcomes(frame.t, frame.index, frame.regime.value, frame.ego.speed, required, ignore, tuple(outcomes), tuple(wall)))
    return recorded


def replay(recorded: list[FrameOutcomes], config: SelectionConfig, policy: str, profile: LatencyProfile, queue_capacity: float | None = None,
           measured_scale: float | None = None) -> tuple[SelectionLoop, list[tuple[Decision, Detections]]]:
    """The decisions and detections of ``policy`` on the recorded frames.

    Latency: the ``model`` profile, or with ``measured_scale`` each action's recorded wall time on
    the frame times that scale (the measured costs of this machine, on an emulated slower platform).
    """
    loop = SelectionLoop(config, policy, "model" if measured_scale is None else "measured", profile, queue_capacity)
    out = []
    for f in recorded:
        choice = loop.decide()
        dets, candidates, used_flow = f.outcomes[choice.index]
        wall = None if measured_scale is None else f.wall_s[choice.index] * measured_scale
        out.append((loop.charge(choice, f.t, f.index, candidates, len(dets), used_flow, wall), dets))
    return loop, out
