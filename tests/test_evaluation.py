"""Scoring against ground truth: matching statuses, COCO mAP through faster-coco-eval, bands."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.scoring.coco_format import CATEGORIES
from flowdet_plugin.scoring.matching import match_frame, precision_recall
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.evaluate import EvalRecord, score
from flowdet_plugin.types import Detections


def test_matching_statuses_follow_design_4_3():
    required = np.array([[0, 0, 10, 10], [20, 0, 30, 10]], float)
    ignore = np.array([[50, 0, 54, 4]], float)
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 9.5], [50, 0, 54, 4], [80, 80, 90, 90]], float)
    m = match_frame(boxes, np.array([0.9, 0.8, 0.7, 0.6]), required, ignore=ignore)
    assert m.status == ["correct", "overlapped", "ignored", "false"]
    assert m.gt_matched.tolist() == [True, False]
    pr = precision_recall(m.counts())
    assert pr == {"precision": pytest.approx(1 / 3, abs=1e-4), "recall": 0.5}


def test_matching_gives_each_box_to_the_most_confident_detection():
    required = np.array([[0, 0, 10, 10]], float)
    boxes = np.array([[0, 0, 10, 8], [0, 0, 10, 10]], float)  # the better-fitting box has the lower score
    assert match_frame(boxes, np.array([0.9, 0.5]), required, ignore=np.zeros((0, 4))).status == [
        "correct",
        "overlapped",
    ]


def _detections_from(objects, drop=lambda o: False) -> Detections:
    kept = [o for o in objects if o.visible_box is not None and not o.ignore and not drop(o)]
    n = len(kept)
    return Detections(
        boxes=np.array([o.visible_box for o in kept], np.float32).reshape(n, 4),
        scores=np.linspace(0.9, 0.6, n).astype(np.float32),
        class_ids=np.array([CATEGORIES.index(o.category) for o in kept], np.int64),
        grid=np.zeros(n, np.int64),
        cells=np.zeros((n, 2), np.int64),
        anchors=np.zeros(n, np.int64),
        class_names=CATEGORIES,
    )


@pytest.fixture(scope="module")
def frames():
    from scenarios.catalogue import load_scenario

    spec = load_scenario("dense_traffic").with_overrides(camera={"width": 320, "height": 192})
    return list(SimulatedClip(spec, seed=4, frames=6, frame_step=2))


def test_ground_truth_as_detections_scores_perfectly(frames):
    record = EvalRecord()
    for f in frames:
        record.add(f, _detections_from(f.objects), 1.0)
    m = score(record)
    assert m["overall"]["objects"] > 10
    assert m["overall"]["mAP50"] == pytest.approx(1.0) and m["overall"]["mAP50_95"] == pytest.approx(1.0)
    assert m["overall"]["precision@0.5"] == 1.0 and m["overall"]["recall@0.5"] == 1.0


def test_missing_the_far_vehicles_shows_in_the_far_band_only(frames):
    record = EvalRecord()
    far = lambda o: o.distance >= 50.0  # noqa: E731
    for f in frames:
        record.add(f, _detections_from(f.objects, drop=far), 1.0)
    m = score(record)
    bands = m["per_distance"]
    assert bands["far >=50 m"]["objects"] > 0
    assert bands["far >=50 m"]["recall@0.5"] == 0.0 and bands["far >=50 m"]["mAP50"] == 0.0
    assert bands["near <25 m"]["recall@0.5"] == 1.0 and bands["near <25 m"]["mAP50"] == pytest.approx(1.0)
    assert m["overall"]["recall@0.5"] < 1.0
    assert bands["near <25 m"]["precision@0.5"] is None  # a false detection belongs to no band


def _object(track_id: int, box, ignore: bool = False, visible: bool = True):
    from flowdet_plugin.types import Box3D, GroundTruthObject

    return GroundTruthObject(
        track_id=track_id,
        category="car",
        visible_box=tuple(map(float, box)) if visible else None,
        amodal_box=tuple(map(float, box)),
        visible_pixels=100 if visible else 0,
        truncation=0.0,
        visible_fraction=1.0 if visible else 0.0,
        distance=20.0,
        range_rate=0.0,
        relative_velocity=(0.0, 0.0),
        ignore=ignore,
        box3d=Box3D(center=(20.0, 0.0, 0.7), size=(4.5, 1.8, 1.4), yaw=0.0),
    )


def _frame_of(objects):
    from flowdet_plugin.types import CameraModel, EgoState, Frame

    camera = CameraModel(
        width=64, height=48, fx=50.0, fy=50.0, cx=32.0, cy=24.0, near=0.3, far=250.0, camera_to_world=np.eye(4)
    )
    return Frame(
        index=0,
        t=0.0,
        scenario="hand-made",
        seed=0,
        rgb=np.zeros((48, 64, 3), np.uint8),
        depth=np.ones((48, 64), np.float32),
        instance_ids=np.zeros((48, 64), np.int32),
        camera=camera,
        ego=EgoState(x=0.0, y=0.0, speed=0.0, yaw=0.0),
        objects=objects,
    )


def test_frame_boxes_splits_required_from_ignored_and_drops_the_invisible():
    from flowdet_plugin.scoring.matching import frame_boxes

    frame = _frame_of(
        [
            _object(1, (0, 0, 10, 10)),
            _object(2, (20, 0, 24, 3), ignore=True),
            _object(3, (30, 0, 40, 10), visible=False),
            _object(4, (40, 5, 50, 15)),
            _object(5, (1, 1, 2, 2), ignore=True, visible=False),
        ]
    )
    required, ignore = frame_boxes(frame)
    np.testing.assert_array_equal(required, [[0, 0, 10, 10], [40, 5, 50, 15]])
    np.testing.assert_array_equal(ignore, [[20, 0, 24, 3]])
    empty_required, empty_ignore = frame_boxes(_frame_of([]))
    assert empty_required.shape == (0, 4) and empty_ignore.shape == (0, 4)


def test_iou_is_exact_on_hand_computed_pairs_and_the_match_threshold_is_inclusive():
    from flowdet_plugin.scoring.matching import IOU_MATCH, iou_matrix

    a = np.array([[0, 0, 10, 10], [0, 0, 4, 2]], float)
    b = np.array([[5, 0, 15, 10], [0, 0, 10, 10], [20, 20, 30, 30], [2, 0, 6, 2]], float)
    np.testing.assert_allclose(iou_matrix(a, b), [[50 / 150, 1.0, 0.0, 8 / 100], [0.0, 8 / 100, 0.0, 4 / 12]])
    assert iou_matrix(a, np.zeros((0, 4))).shape == (2, 0) and iou_matrix(np.zeros((0, 4)), b).shape == (0, 4)
    assert IOU_MATCH == 0.5
    required = np.array([[0, 0, 10, 10]], float)
    half = np.array([[0, 0, 10, 5]], float)  # IoU exactly 0.5: a match
    assert match_frame(half, np.array([0.9]), required, ignore=np.zeros((0, 4))).status == ["correct"]
    under = np.array([[0, 0, 10, 4.9]], float)
    assert match_frame(under, np.array([0.9]), required, ignore=np.zeros((0, 4))).status == ["false"]
    assert match_frame(half, np.array([0.9]), np.zeros((0, 4)), ignore=required).status == [
        "ignored"
    ]  # an ignore region at exactly 0.5
    assert match_frame(under, np.array([0.9]), np.zeros((0, 4)), ignore=required).status == ["false"]
    m = match_frame(np.zeros((0, 4)), np.zeros(0), required, ignore=np.zeros((0, 4)))
    assert m.status == [] and m.counts() == {
        "detections": 0,
        "correct": 0,
        "overlapped": 0,
        "false": 0,
        "ignored": 0,
        "objects": 1,
        "found": 0,
    }


def test_a_detection_takes_the_free_box_it_overlaps_most_and_counts_add_up():
    required = np.array([[0, 0, 10, 10], [4, 0, 14, 10]], float)  # two overlapping cars
    boxes = np.array([[3, 0, 13, 10], [0, 0, 10, 10], [0, 0, 10, 10], [100, 100, 110, 110]], float)
    m = match_frame(boxes, np.array([0.9, 0.8, 0.7, 0.6]), required, ignore=np.zeros((0, 4)))
    # the first takes box 1 (IoU 0.82 > 0.54), the second box 0, the third finds both taken
    assert m.status == ["correct", "correct", "overlapped", "false"] and m.gt_matched.tolist() == [True, True]
    assert m.counts() == {
        "detections": 4,
        "correct": 2,
        "overlapped": 1,
        "false": 1,
        "ignored": 0,
        "objects": 2,
        "found": 2,
    }
    assert precision_recall(m.counts()) == {"precision": 0.5, "recall": 1.0}
    assert precision_recall({"correct": 0, "overlapped": 0, "false": 0, "found": 0, "objects": 0}) == {
        "precision": None,
        "recall": None,
    }
    assert precision_recall({"correct": 1, "overlapped": 0, "false": 2, "found": 1, "objects": 3}) == {
        "precision": 0.3333,
        "recall": 0.3333,
    }


def test_match_records_are_frozen_and_no_ground_truth_means_no_match_at_any_threshold():
    import dataclasses

    box = np.array([[0, 0, 10, 10]], float)
    m = match_frame(box, np.array([0.9]), np.zeros((0, 4)), ignore=np.zeros((0, 4)), iou_threshold=0.0)
    assert m.status == ["false"] and m.gt_matched.shape == (0,)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.status = []


def test_iou_uses_both_extents_and_a_half_overlap_on_a_taken_box_is_overlapped():
    from flowdet_plugin.scoring.matching import iou_matrix

    a = np.array([[2, 4, 6, 12]], float)  # 4 x 8, away from the origin on both axes
    b = np.array([[2, 8, 6, 12], [4, 4, 8, 12]], float)
    np.testing.assert_allclose(iou_matrix(a, b), [[16 / 32, 16 / 48]])
    required = np.array([[0, 0, 10, 10]], float)
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 5]], float)  # the second: IoU exactly 0.5 with the taken box
    assert match_frame(boxes, np.array([0.9, 0.8]), required, ignore=np.zeros((0, 4))).status == [
        "correct",
        "overlapped",
    ]


def test_far_recall_at_precision_picks_the_lowest_threshold_that_reaches_it(frames):
    from flowdet_plugin.training.evaluate import far_recall_at_precision

    record = EvalRecord()
    for f in frames:
        dets = _detections_from(f.objects)
        n = len(dets.scores)
        # every true box at 0.9, plus false boxes in the sky at 0.3: precision reaches 0.9 only above 0.3
        false = [[x, 0.0, x + 3.0, 3.0] for x in (0.0, 10.0, 20.0, 30.0)]
        record.add(
            f,
            Detections(
                boxes=np.concatenate([dets.boxes, false]).astype(np.float32),
                scores=np.concatenate([np.full(n, 0.9), np.full(len(false), 0.3)]).astype(np.float32),
                class_ids=np.concatenate([dets.class_ids, np.zeros(len(false), np.int64)]),
                grid=np.zeros(n + len(false), np.int64),
                cells=np.zeros((n + len(false), 2), np.int64),
                anchors=np.zeros(n + len(false), np.int64),
                class_names=CATEGORIES,
            ),
            1.0,
        )
    point = far_recall_at_precision(record)
    objects = sum(len([o for o in f.objects if o.visible_box is not None and not o.ignore]) for f in frames)
    assert objects / (objects + 4 * len(frames)) < 0.9  # with the false boxes precision falls short
    assert point == {"c_th": 0.35, "precision": 1.0, "far_recall": 1.0}
