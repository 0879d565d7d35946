"""Scoring against ground truth: matching statuses, COCO mAP through faster-coco-eval, bands."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.clip import SimulatedClip
from flowdet_plugin.detectors.evaluate import EvalRecord, score
from flowdet_plugin.export.coco import CATEGORIES
from flowdet_plugin.scoring.matching import match_frame, precision_recall
from flowdet_plugin.types import Detections


def test_matching_statuses_follow_design_4_3():
    required = np.array([[0, 0, 10, 10], [20, 0, 30, 10]], float)
    ignore = np.array([[50, 0, 54, 4]], float)
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 9.5], [50, 0, 54, 4], [80, 80, 90, 90]], float)
    m = match_frame(boxes, np.array([0.9, 0.8, 0.7, 0.6]), required, ignore)
    assert m.status == ["correct", "overlapped", "ignored", "false"]
    assert m.gt_matched.tolist() == [True, False]
    pr = precision_recall(m.counts())
    assert pr == {"precision": pytest.approx(1 / 3, abs=1e-4), "recall": 0.5}


def test_matching_gives_each_box_to_the_most_confident_detection():
    required = np.array([[0, 0, 10, 10]], float)
    boxes = np.array([[0, 0, 10, 8], [0, 0, 10, 10]], float)  # the better-fitting box has the lower score
    assert match_frame(boxes, np.array([0.9, 0.5]), required, np.zeros((0, 4))).status == ["correct", "overlapped"]


def _detections_from(objects, drop=lambda o: False) -> Detections:
    kept = [o for o in objects if o.visible_box is not None and not o.ignore and not drop(o)]
    n = len(kept)
    return Detections(
        boxes=np.array([o.visible_box for o in kept], np.float32).reshape(n, 4),
        scores=np.linspace(0.9, 0.6, n).astype(np.float32),
        class_ids=np.array([CATEGORIES.index(o.category) for o in kept], np.int64),
        grid=np.zeros(n, np.int64), cells=np.zeros((n, 2), np.int64), anchors=np.zeros(n, np.int64), class_names=CATEGORIES,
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
