"""Timely scoring (docs/design.md §4.3), by hand: when each result becomes available, which frame it is
scored against."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.common.frame_time import first_frame_at
from flowdet_plugin.scoring.timely import add_timely_scores
from flowdet_plugin.selection.schedulers import FifoScheduler
from flowdet_plugin.types import SKIPPED, Detections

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


# (wait before the processor starts it [s], latency [ms]) -> availability time and the frame position it meets:
CASES = [
    (0.0, 150.0, 0.15, 2),  # 0.0 + 0 + 0.15 -> the frame at 0.2
    (0.2, 50.0, 0.35, 4),  # 0.1 + 0.2 + 0.05: waiting for the processor counts
    (0.05, 123.456, 0.373456, 4),  # 0.2 + 0.05 + 0.123456 (rounded to 0.3735 in the record)
    (0.0, 100.0, 0.4, 4),  # 0.3 + 0.1 = 0.4 exactly: the frame captured at that instant
    (0.0, 30.0, 0.43, 5),
    (0.7, 10.0, 1.21, None),  # after the clip's last frame (0.5 s): late, meets no frame
]


def _fifo_decision(t: float, wait_s: float, latency_ms: float, fps: float = FPS) -> dict:
    """The decision record's timing fields of a frame captured at ``t`` that waits ``wait_s`` for the processor."""
    scheduler = FifoScheduler(fps, fps, None)
    scheduler.accepts_at = t + wait_s
    return {"action": "odn", "available_t": scheduler.serve(t, latency_ms / 1e3, 2.41).available_t}


@pytest.mark.parametrize("wait_s, latency_ms, available, _", CASES)
def test_fifo_makes_a_result_available_after_the_processors_wait_and_its_own_cycle(wait_s, latency_ms, available, _):
    t = 0.1 * CASES.index((wait_s, latency_ms, available, _))
    assert _fifo_decision(t, wait_s, latency_ms)["available_t"] == pytest.approx(available, abs=1e-12)


def test_each_result_is_scored_against_the_first_frame_at_or_after_its_availability():
    times = [0.1 * i for i in range(len(CASES))]
    records = [
        {"t": t, "frame": 100 + i, "decision": _fifo_decision(t, b, lat)}
        for i, (t, (b, lat, _, _)) in enumerate(zip(times, CASES))
    ]
    boxes = [(_box(j), np.zeros((0, 4)), _detection_at(j if t is None else t)) for j, (*_, t) in enumerate(CASES)]
    add_timely_scores(records, boxes)
    for rec, (_, _, available, target) in zip(records, CASES):
        assert rec["available_t"] == round(available, 4)
        assert rec["scored_against_frame"] == (None if target is None else 100 + target)
        found = 0 if target is None else 1  # a late result found none of its own frame's objects in time
        assert rec["timely_scores"]["found"] == rec["timely_scores"]["correct"] == found
        assert rec["timely_scores"]["objects"] == 1
    late = records[-1]["timely_scores"]
    assert late["detections"] == late["false"] == 0  # its detections never reached the world


def test_a_result_scored_against_another_frame_misses_what_moved():
    records = [
        {"t": 0.0, "frame": 0, "decision": _fifo_decision(0.0, 0.0, 250.0)},
        *({"t": 0.1 * i, "frame": i, "decision": _fifo_decision(0.1 * i, 0.0, 0.0)} for i in (1, 2, 3)),
    ]
    boxes = [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(4)]  # every frame detects its own vehicle
    add_timely_scores(records, boxes)
    assert (
        records[0]["scored_against_frame"] == 3
        and records[0]["timely_scores"]["found"] == 0
        and records[0]["timely_scores"]["false"] == 1
    )
    assert [r["timely_scores"]["found"] for r in records[1:]] == [1, 1, 1]  # instant results: timely = capture


def test_first_frame_at_on_hand_made_times():
    times = [0.0, 0.1, 0.2, 0.3]
    moments = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.3 + 5e-10, 0.31, 9.0)
    assert [first_frame_at(times, t) for t in moments] == [0, 1, 1, 2, 2, 3, 3, None, None]  # None: after the end
    assert first_frame_at(times, 0.1 - 5e-10) == 1  # float noise below a frame time does not skip it
    assert first_frame_at(times, 0.1 + 5e-10) == 1
    assert first_frame_at([0.0], 5.0) is None and first_frame_at([0.0], 0.0) == 0


@pytest.mark.parametrize("fps", [5.0, 30.0])
def test_a_wait_of_three_frame_intervals_meets_the_third_frame_at_any_rate(fps):
    records = [
        {"t": i / fps, "frame": i, "decision": _fifo_decision(i / fps, 3.0 / fps if i == 0 else 0.0, 0.0, fps)}
        for i in range(6)
    ]
    add_timely_scores(records, [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(6)])
    assert records[0]["available_t"] == round(3.0 / fps, 4) and records[0]["scored_against_frame"] == 3


def test_a_skipped_frame_has_no_timely_score_and_is_not_scored_against():
    records = [
        {"t": 0.0, "frame": 0, "decision": _fifo_decision(0.0, 0.0, 150.0)},
        {"t": 0.1, "frame": 1, "decision": {"action": SKIPPED, "available_t": None}},
        {"t": 0.2, "frame": 2, "decision": _fifo_decision(0.2, 0.0, 0.0)},
    ]
    add_timely_scores(records, [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(3)])
    assert "timely_scores" not in records[1] and "available_t" not in records[1]
    assert records[0]["scored_against_frame"] == 2 and records[0]["timely_scores"]["found"] == 0
    assert records[2]["timely_scores"]["found"] == 1


def test_an_answer_shows_each_result_as_it_is_when_it_meets_its_frame():
    records = [{"t": 0.1 * i, "frame": i, "decision": _fifo_decision(0.1 * i, 0.0, 250.0)} for i in range(4)]
    boxes = [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(4)]
    asked = []

    def forecast(i: int, j: int) -> Detections:
        asked.append((i, j))
        return _detection_at(j)  # a perfect forecast to the frame it meets

    add_timely_scores(records, boxes, forecast)
    assert asked == [(0, 3)]  # 250 ms late: frame 3 (0.3 s); the later results arrive after the clip has ended
    assert [r["timely_scores"]["found"] for r in records] == [1, 0, 0, 0]
    assert [r["scored_against_frame"] for r in records] == [3, None, None, None]
    add_timely_scores(records, boxes)  # without it, the result that arrived misses what moved
    assert [r["timely_scores"]["found"] for r in records] == [0, 0, 0, 0]


def test_results_that_all_arrive_after_the_clip_ended_are_all_missed():
    """10 frames of 0.6 s whose results come 12-33 s later: timely recall 0, not the capture recall."""
    times = [0.0667 * i for i in range(10)]
    records = [
        {"t": t, "frame": i, "decision": _fifo_decision(t, 0.0, 12000.0 + 2000.0 * i)} for i, t in enumerate(times)
    ]
    add_timely_scores(records, [(_box(j), np.zeros((0, 4)), _detection_at(j)) for j in range(10)])
    assert all(r["scored_against_frame"] is None for r in records)
    assert sum(r["timely_scores"]["found"] for r in records) == 0
    assert sum(r["timely_scores"]["objects"] for r in records) == 10
