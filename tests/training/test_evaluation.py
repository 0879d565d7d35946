"""Scoring against ground truth: matching statuses, COCO mAP through faster-coco-eval, bands."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.scoring.coco_format import CATEGORIES
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.training.evaluate import EvalRecord, score
from flowdet_plugin.types import Detections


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
