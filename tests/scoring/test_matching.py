"""Greedy matching of one frame's detections to its ground truth (scoring/matching.py), by hand."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.scoring.matching import match_frame, precision_recall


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
