"""Streaming AP (sAP) on hand-made streams: pairing by availability, misses, lag; sAP = AP for instant results."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.scoring.coco_format import coco_results
from flowdet_plugin.scoring.coco_map import coco_map
from flowdet_plugin.scoring.streaming import (
    StreamedResult,
    object_subsets,
    pair_stream,
    stream_records,
    stream_statistics,
    streaming_ap,
)
from flowdet_plugin.types import Detections

CLASSES = ("car", "truck", "bus")
FPS = 10.0


def _dets(boxes, scores=None) -> Detections:
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    n = len(boxes)
    return Detections(
        boxes=boxes,
        scores=np.asarray(scores if scores is not None else [0.9] * n, np.float32),
        class_ids=np.zeros(n, np.int64),
        grid=np.zeros(n, np.int64),
        cells=np.zeros((n, 2), np.int64),
        anchors=np.zeros(n, np.int64),
        class_names=CLASSES,
    )


def _car_at(i: int) -> list[float]:
    """A car that moves 30 px per frame: frame i's box overlaps no other frame's."""
    return [30.0 * i, 10.0, 30.0 * i + 20.0, 30.0]


def _stream(gt: dict, results: list[StreamedResult]) -> list[dict]:
    return stream_records(results, [im["id"] for im in gt["images"]])


def _ground_truth(frames: int) -> dict:
    images = [
        {"id": i + 1, "width": 640, "height": 64, "t": i / FPS, "regime": "moving" if i < 3 else "stopped"}
        for i in range(frames)
    ]
    annotations = [
        {
            "id": i + 1,
            "image_id": i + 1,
            "category_id": 1,
            "bbox": [30.0 * i, 10.0, 20.0, 20.0],
            "area": 400.0,
            "iscrowd": 0,
            "ignore": 0,
        }
        for i in range(frames)
    ]
    return {
        "images": images,
        "annotations": annotations,
        "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "truck"}, {"id": 3, "name": "bus"}],
    }


def test_each_frame_meets_the_last_result_available_by_its_time():
    times = [0.0, 0.1, 0.2, 0.3, 0.4]
    # results of frames 0, 1, 2: the first arrives after frame 1 was captured, one exactly at frame 3's time
    available = [0.15, 0.3, 0.41]
    assert pair_stream(times, available, FPS) == [None, None, 0, 1, 1]
    assert pair_stream(times, available, FPS, eta=-1.0) == [None, 0, 1, 1, 2]  # eta < 0: a frame later
    assert pair_stream(times, [], FPS) == [None] * 5
    # a later output that became available first: the newest available result answers
    assert pair_stream(times, [0.3, 0.2, 0.35], FPS) == [None, None, 1, 1, 2]


def test_miss_in_time_and_lag_by_hand():
    pairs = [None, None, 0, 1, 1, 2]
    stats = stream_statistics(range(6), pairs, capture_frames=[0, 1, 4])
    assert stats == {
        "frames": 6,
        "miss": 2,
        "in_time": 0,
        "mismatch": (2 - 0) + (3 - 1) + (4 - 1) + (5 - 4),
        "mean_lag_frames": 2.0,
    }
    instant = stream_statistics(range(3), [0, 1, 2], [0, 1, 2])
    assert instant["in_time"] == 3 and instant["mismatch"] == 0 and instant["miss"] == 0
    assert stream_statistics([], [], [])["mean_lag_frames"] is None


def test_instant_results_give_the_offline_ap_and_late_ones_less():
    n = 6
    gt = _ground_truth(n)
    rng = np.random.default_rng(3)
    dets = [
        _dets([_car_at(i), [500.0, 40.0, 520.0, 60.0]], [0.9, float(rng.uniform(0.2, 0.8))]) for i in range(n)
    ]  # a hit and a false alarm
    offline = coco_map(gt, [r for i, d in enumerate(dets) for r in coco_results(i + 1, d)])
    instant = streaming_ap(gt, _stream(gt, [StreamedResult(i, i / FPS, d) for i, d in enumerate(dets)]), FPS)
    assert (
        instant["overall"]["sAP50"] == pytest.approx(offline["mAP50"])
        and instant["overall"]["miss"] == 0
        and instant["overall"]["in_time"] == n
    )
    late = streaming_ap(
        gt, _stream(gt, [StreamedResult(i, i / FPS + 0.15, d) for i, d in enumerate(dets)]), FPS
    )  # every result 1.5 frames late
    o = late["overall"]
    assert (
        o["miss"] == 2 and o["in_time"] == 0 and o["mean_lag_frames"] == 2.0
    )  # frames 0, 1 unanswered; frame i meets frame i-2's boxes
    assert o["sAP50"] == 0.0  # the car has moved on: every streamed box misses
    subsets = {"moving": [1, 2, 3], "stopped": [4, 5, 6]}
    per = streaming_ap(
        gt, _stream(gt, [StreamedResult(i, i / FPS + 0.15, d) for i, d in enumerate(dets)]), FPS, subsets=subsets
    )
    assert per["moving"]["miss"] == 2 and per["stopped"]["miss"] == 0 and per["stopped"]["frames"] == 3


def test_a_standing_car_is_found_late_and_only_the_unanswered_frame_costs():
    n = 5
    gt = _ground_truth(n)
    for ann in gt["annotations"]:
        ann["bbox"] = [100.0, 10.0, 20.0, 20.0]  # the car stands still
    dets = [_dets([[100.0, 10.0, 120.0, 30.0]]) for _ in range(n)]
    late = streaming_ap(gt, _stream(gt, [StreamedResult(i, i / FPS + 0.1, d) for i, d in enumerate(dets)]), FPS)[
        "overall"
    ]
    assert late["miss"] == 1 and late["mean_lag_frames"] == 1.0
    # the same boxes one frame later still find the car on frames 2-5; frame 1, unanswered, costs its car
    offline_without_frame_1 = coco_map(gt, [r for i in range(1, n) for r in coco_results(i + 1, dets[i])])["mAP50"]
    assert late["sAP50"] == pytest.approx(offline_without_frame_1) and 0.75 < late["sAP50"] < 0.85


def test_a_runs_records_become_a_stream_that_files_reproduce(tmp_path):
    from flowdet_plugin.scoring.streaming import (
        regime_subsets,
        run_streaming_ap,
        stream_of,
        streaming_ap_of_folder,
        write_stream_files,
    )

    n = 5
    gt = _ground_truth(n)
    available = [i / FPS + 0.05 * i + 0.12 for i in range(n)]  # behind a backlog of 0.5 i frames, 120 ms each
    records = [{"t": i / FPS, "decision": {"action": "odn", "available_t": available[i]}} for i in range(n)]
    dets = [_dets([_car_at(i)]) for i in range(n)]
    stream = stream_of(records, dets)
    assert [r.capture_frame for r in stream] == list(range(n))
    assert [r.available_t for r in stream] == available
    assert regime_subsets(gt) == {"stopped": [4, 5], "moving": [1, 2, 3]}
    for ann in gt["annotations"]:
        ann.update(distance=10.0 * ann["id"], visible_fraction=1.0, truncation=0.0)  # 10-50 m, fully visible
    written, scores = run_streaming_ap(gt, records, dets, fps=FPS)
    assert written[1]["capture_image_id"] == 2 and written[1]["available_t"] == pytest.approx(0.27)
    assert scores["overall"]["miss"] == 2 and scores["moving"]["frames"] == 3 and scores["stopped"]["frames"] == 2
    assert {k: v["objects"] for k, v in scores["per_distance"].items()} == {
        "near <25 m": 2,
        "mid 25-50 m": 2,
        "far >=50 m": 1,
    }
    assert {k: v["objects"] for k, v in scores["per_difficulty"].items()} == {
        "easy": 5,
        "moderate": 5,
        "hard": 5,
    }  # 64-px-high images: KITTI heights scale to 6.8 / 4.3 px
    write_stream_files(tmp_path, gt, written)
    assert streaming_ap_of_folder(tmp_path, FPS) == scores
    assert (
        streaming_ap_of_folder(tmp_path, FPS, eta=-2.0)["overall"]["miss"] == 0
    )  # two frames of slack answer every frame


def test_a_skipped_frame_gives_no_result_and_its_frame_takes_the_newest_earlier_one():
    from flowdet_plugin.scoring.streaming import run_streaming_ap, stream_of
    from flowdet_plugin.types import SKIPPED

    n = 4
    gt = _ground_truth(n)
    for ann in gt["annotations"]:
        ann.update(distance=20.0, visible_fraction=1.0, truncation=0.0)
    records = [
        {"t": 0.0, "decision": {"action": "odn", "available_t": 0.0}},
        {"t": 0.1, "decision": {"action": SKIPPED, "available_t": None}},
        {"t": 0.2, "decision": {"action": "odn", "available_t": 0.2}},
        {"t": 0.3, "decision": {"action": SKIPPED, "available_t": None}},
    ]
    dets = [_dets([_car_at(i)]) for i in range(n)]
    assert [r.capture_frame for r in stream_of(records, dets)] == [0, 2]
    written, scores = run_streaming_ap(gt, records, dets, fps=FPS)
    assert [r["capture_image_id"] for r in written] == [1, 3]
    o = scores["overall"]
    assert (o["miss"], o["in_time"], o["mismatch"]) == (0, 2, 2)  # frames 1 and 3 take the result of the frame before


def test_class_agnostic_sap_ignores_a_wrong_class_and_records_are_frozen():
    import dataclasses

    gt = _ground_truth(3)
    truck = [
        Detections(
            boxes=np.asarray([_car_at(i)], np.float32),
            scores=np.full(1, 0.9, np.float32),
            class_ids=np.ones(1, np.int64),
            grid=np.zeros(1, np.int64),
            cells=np.zeros((1, 2), np.int64),
            anchors=np.zeros(1, np.int64),
            class_names=CLASSES,
        )
        for i in range(3)
    ]
    scores = streaming_ap(gt, _stream(gt, [StreamedResult(i, i / FPS, d) for i, d in enumerate(truck)]), FPS)["overall"]
    assert scores["sAP50"] == 0.0 and scores["sAP50_class_agnostic"] == pytest.approx(1.0)  # right place, wrong class
    with pytest.raises(dataclasses.FrozenInstanceError):
        StreamedResult(0, 0.0, truck[0]).available_t = 1.0
    assert stream_statistics([1, 2, 4], [0, 0, 0], [0])["mean_lag_frames"] == 2.3333  # (1 + 2 + 4) / 3, 4 decimals


def test_an_answer_replaces_each_paired_output_and_unanswered_frames_stay_misses():
    from flowdet_plugin.scoring.streaming import streaming_ap

    n = 5
    gt = _ground_truth(n)
    # each output is available two frames late, with the box of its own frame: late answers miss the moving car
    stream = stream_records(
        [StreamedResult(i, i / FPS + 2 / FPS, _dets([_car_at(i)])) for i in range(n)], list(range(1, n + 1))
    )
    late = streaming_ap(gt, stream, FPS)["overall"]
    asked = []

    def forecast(i: int, j: int) -> Detections:
        asked.append((i, j))
        return _dets([_car_at(i)])  # a perfect forecast to the frame's own time

    fixed = streaming_ap(gt, stream, FPS, answer=forecast)["overall"]
    assert asked == [(2, 0), (3, 1), (4, 2)]  # frames 0 and 1 have no output yet: nothing is asked for them
    assert fixed["miss"] == late["miss"] == 2 and fixed["sAP50"] > late["sAP50"]
    assert fixed["sAP50"] == pytest.approx(0.6, abs=0.01)  # 3 of 5 cars found, each with the only detection


def test_sap_scores_the_ranked_list_and_the_operating_cut_beside_it():
    n = 4
    gt = _ground_truth(n)
    for ann in list(gt["annotations"]):  # a second car per frame, which only a low score finds
        gt["annotations"].append({**ann, "id": ann["id"] + 100, "bbox": [600.0, 10.0, 20.0, 20.0]})
    ranked = [_dets([_car_at(i), [600.0, 10.0, 620.0, 30.0]], [0.9, 0.2]) for i in range(n)]
    operating = [_dets([_car_at(i)], [0.9]).with_scored(r) for i, r in enumerate(ranked)]  # cut at 0.5
    scores = streaming_ap(gt, _stream(gt, [StreamedResult(i, i / FPS, d) for i, d in enumerate(operating)]), FPS)
    o = scores["overall"]
    assert o["sAP50"] == pytest.approx(1.0)  # the ranked list finds both cars, each at its own rank
    assert o["sAP50_at_threshold"] == pytest.approx(0.5, abs=0.01)  # the cut finds one car of two
    written = _stream(gt, [StreamedResult(0, 0.0, operating[0])])[0]
    assert len(written["detections"]) == 2 and len(written["operating"]) == 1
    halves = {"first": [1, 2], "second": [3, 4]}
    split = streaming_ap(
        gt, _stream(gt, [StreamedResult(i, i / FPS, d) for i, d in enumerate(operating)]), FPS, subsets=halves
    )
    assert "sAP50_at_threshold" in split["overall"] and all("sAP50_at_threshold" not in split[h] for h in halves)
    bare = [{k: v for k, v in r.items() if k != "operating"} for r in _stream(gt, [StreamedResult(0, 0.0, ranked[0])])]
    assert "sAP50_at_threshold" not in streaming_ap(gt, bare, FPS)["overall"]  # a stream of ranked lists alone


def test_kitti_levels_ignore_detections_lower_than_their_minimum_height():
    n = 3
    gt = _ground_truth(n)
    for im in gt["images"]:
        im["height"] = 375  # KITTI's own image height: easy >= 40 px, moderate and hard >= 25 px
    for ann in gt["annotations"]:
        ann.update(bbox=[30.0 * (ann["id"] - 1), 10.0, 50.0, 50.0], distance=20.0, visible_fraction=1.0, truncation=0.0)
    # each frame: its 50-px car (score 0.6) and, ranked above it, a 30-px false alarm (0.9)
    dets = [_dets([[30.0 * i, 10.0, 30.0 * i + 50.0, 60.0], [400.0, 10.0, 420.0, 40.0]], [0.6, 0.9]) for i in range(n)]
    scores = streaming_ap(
        gt,
        _stream(gt, [StreamedResult(i, i / FPS, d) for i, d in enumerate(dets)]),
        FPS,
        objects=object_subsets(gt),
    )["per_difficulty"]
    assert scores["easy"]["sAP50"] == pytest.approx(1.0)  # the 30-px box is below easy's 40 px: not counted
    assert scores["moderate"]["sAP50"] < 0.8  # above moderate's 25 px: a false alarm ranked first
