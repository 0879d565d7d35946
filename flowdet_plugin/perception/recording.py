"""Every action of a selection run once on every frame: the recording that replays (``selection/replay.py``) read."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable

from tqdm import tqdm

from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.perception.step import ActionRunner
from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.replay import FrameOutcomes
from flowdet_plugin.types import Frame


def record_outcomes(
    frames: Iterable[Frame],
    config: SelectionConfig,
    c_th: float = 0.5,
    device: str | None = None,
    total: int | None = None,
) -> list[FrameOutcomes]:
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
        recorded.append(
            FrameOutcomes(
                frame.t,
                frame.index,
                frame.regime.value,
                frame.ego.speed,
                required,
                ignore,
                tuple(outcomes),
                tuple(wall),
            )
        )
    return recorded
