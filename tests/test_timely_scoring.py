"""Timely scoring (DESIGN §4.3), by hand: when each result becomes available, which frame it is scored against."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.scoring.timely import add_timely_scores, timely_frame
from flowdet_plugin.types import Detections

FPS = 10.0
CLASSES = ("car", "truck", "bus")


def _box(j: int) -> np.ndarray:
    """Frame j's only vehicle: a 10x10 box of its own, overlapping no other frame's."""
    return np.array([[20.0 * j, 0.0, 20.0 * j + 10.0, 10.0]])


def _detection_at(j: int) -> Detections:
    return Detections(
        boxes=_box(j).astype(np.float32),
        scores=np.array([0.9], np.float32),
        class_ids=np.zeros(1, np.int64),
        grid=np.zeros(1, np.int64),
        cells=np.zeros((1, 2), np.int64),
        anchors=np.zeros(1, np.int64),
        class_names=CLASSES,
    )


# (backlog before [frames], latency [ms]) -> availability time and the frame position it meets, by hand:
CASES = [
    (0.0, 150.0, 0.15, 2),  # 0.0 + 0 + 0.15 -> the frame at 0.2
    (2.0, 50.0, 0.35, 4),  # 0.1 + 2 / 10 + 0.05: queueing counts
    (0.5, 123.456, 0.373456, 4),  # 0.2 + 0.05 + 0.123456 (rounded to 0.3735 in the record)
    (0.0, 100.0, 0.4, 4),  # 0.3 + 0.1 = 0.4 exactly: the frame captured at that instant
    (0.0, 30.0, 0.43, 5),
    (7.0, 10.0, 1.21, 5),  # past the clip: its last frame
]


def test_each_result_is_scored_against_the_first_frame_at_or_after_its_availability():
    times = [0.1 * i for i in range(len(CASES))]
    records = [
        {"t": t, "frame": 100 + i, "decision": {"backlog_before": b, "latency_ms": lat}}
        for i, (t, (b, lat, _, _)) in enumerate(zip(times, CASES))
    ]
    boxes = [(_box(j), np.zeros((0, 4)), _detection_at(target)) for j, (_, _, _, target) in enumerate(CASES)]
    add_timely_scores(records, boxes, FPS)
    for rec, (_, _, available, target) in zip(records, CASES):
        assert rec["available_t"] == round(available, 4)
        assert rec["scored_against_frame"] == 100 + target
        assert (
            rec["timely_scores"]["found"] == 1
            and rec["timely_scores"]["correct"] == 1
            and rec["timely_scores"]["objects"] == 1
        )


def test_a_result_scored_against_another_frame_misses_what_moved():
    records = [
        {"t": 0.0, "frame": 0, "decision": {"backlog_before": 0.0, "latency_ms": 250.0}},
        *({"t": 0.1 * i, "frame": i, "decision": {"backlog_before": 0.0, "latency_ms": 0.0}} for i in (1, 2, 3)),
    ]
    boxes = [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(4)]  # every frame detects its own vehicle
    add_timely_scores(records, boxes, FPS)
    assert (
        records[0]["scored_against_frame"] == 3
        and records[0]["timely_scores"]["found"] == 0
        and records[0]["timely_scores"]["false"] == 1
    )
    assert [r["timely_scores"]["found"] for r in records[1:]] == [1, 1, 1]  # instant results: timely = capture


def test_timely_frame_on_hand_made_times():
    times = [0.0, 0.1, 0.2, 0.3]
    assert [timely_frame(times, t) for t in (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.31, 9.0)] == [0, 1, 1, 2, 2, 3, 3, 3]
    assert timely_frame(times, 0.1 - 5e-10) == 1  # float noise below a frame time does not skip it
    assert timely_frame([0.0], 5.0) == 0


@pytest.mark.parametrize("fps", [5.0, 30.0])
def test_queueing_delay_scales_with_the_frame_rate(fps):
    records = [
        {"t": i / fps, "frame": i, "decision": {"backlog_before": 3.0 if i == 0 else 0.0, "latency_ms": 0.0}}
        for i in range(6)
    ]
    add_timely_scores(records, [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(6)], fps)
    assert records[0]["available_t"] == round(3.0 / fps, 4) and records[0]["scored_against_frame"] == 3


def test_timely_scoring_uses_the_first_frame_at_or_after_availability():
    from flowdet_plugin.scoring.timely import timely_frame

    times = [0.0, 0.1, 0.2, 0.3]
    assert timely_frame(times, 0.0) == 0 and timely_frame(times, 0.15) == 2 and timely_frame(times, 0.2) == 2
    assert timely_frame(times, 9.0) == 3  # past the clip: its last frame
