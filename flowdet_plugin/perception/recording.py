"""Every action of a selection run once on every frame: the recording that replays (``selection/replay.py``) read."""

from __future__ import annotations

import time
from collections.abc import Iterable

from flowdet_plugin.common.progress import progress
from flowdet_plugin.forecast.consumer import MotionSource, motion_of
from flowdet_plugin.perception.step import action_runners
from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.replay import FrameOutcomes
from flowdet_plugin.types import Frame


def record_outcomes(
    frames: Iterable[Frame],
    config: SelectionConfig,
    c_th: float = 0.5,
    *,
    device: str | None = None,
    total: int | None = None,
    motion_flow: str | None = None,
) -> list[FrameOutcomes]:
    """Run every action of ``config`` on every frame.

    With ``motion_flow`` (a flow estimator's name) the consumer's flow previous -> current is
    estimated on every frame and each action's detections get their image motion
    (``forecast/consumer.py``: from the action's own flow where it used one, Hybrid's, else from the
    consumer's): what the flow forecaster moves them by.
    """
    runners = action_runners(config.actions, c_th, device)
    recorded, previous, source = [], None, None
    for frame in progress(frames, total=total, desc="run every action", unit="frame"):
        required, ignore = frame_boxes(frame)
        outcomes, wall, flows = [], [], []
        for runner in runners:
            t0 = time.perf_counter()
            dets, candidates, used_flow = runner.run(frame)
            wall.append(time.perf_counter() - t0)
            outcomes.append((runner.ranked(dets), candidates, used_flow))
            flows.append(runner.last_flow)
        motions, motion_s = (), None
        if motion_flow is not None:
            t0 = time.perf_counter()
            size = (frame.rgb.shape[1], frame.rgb.shape[0])
            source = source or MotionSource(size, motion_flow)
            consumer = source.consumer_flow(previous, frame)
            motions = tuple(
                motion_of(own if own is not None else consumer, dets, size)
                for (dets, _, _), own in zip(outcomes, flows)
            )
            motion_s = time.perf_counter() - t0
            previous = frame
        recorded.append(
            FrameOutcomes(
                t=frame.t,
                index=frame.index,
                regime=frame.regime.value,
                ego_speed=frame.ego.speed,
                required=required,
                ignore=ignore,
                outcomes=tuple(outcomes),
                wall_s=tuple(wall),
                motions=motions,
                motion_s=motion_s,
            )
        )
    return recorded
