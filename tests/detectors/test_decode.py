"""Dense-grid decoding, per-cell thresholds and NMS on hand-made grids."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowdet_plugin.detectors.dense import DenseGrid, decode, decode_raw, nms
from flowdet_plugin.detectors.layout import DenseLayout, GridSpec
from flowdet_plugin.types import Detections

CLASSES = ("car", "truck", "bus")


def grid(rows=4, cols=6, k=2) -> DenseGrid:
    """All confidences 0; boxes 10x10 at each cell's own position (no overlaps between cells)."""
    boxes = np.zeros((rows, cols, k, 4), np.float32)
    for i in range(rows):
        for j in range(cols):
            boxes[i, j, :] = [j * 20, i * 20, j * 20 + 10, i * 20 + 10]
    return DenseGrid(np.zeros((rows, cols, k), np.float32), np.zeros((rows, cols, k), np.int64), boxes)


def test_scalar_threshold_keeps_candidates_at_or_above_it():
    g = grid()
    g.confidence[1, 2, 0] = 0.5
    g.confidence[3, 4, 1] = 0.49
    dets = decode([g], 0.5, CLASSES)
    assert len(dets) == 1
    assert dets.cells.tolist() == [[1, 2]] and dets.anchors.tolist() == [0] and dets.grid.tolist() == [0]
    np.testing.assert_allclose(dets.boxes[0], [40, 20, 50, 30])


def test_lowered_threshold_in_one_cell_keeps_exactly_that_cells_candidate():
    g = grid(k=1)
    g.confidence[:] = 0.3  # every candidate below c_th = 0.5
    thresholds = np.full(g.shape, 0.5, np.float32)
    thresholds[2, 5] = 0.25
    dets = decode([g], [thresholds], CLASSES)
    assert dets.cells.tolist() == [[2, 5]]
    np.testing.assert_allclose(dets.boxes[0], g.boxes[2, 5, 0])


def test_per_cell_threshold_applies_to_every_anchor_of_the_cell_and_nms_merges_duplicates():
    g = grid(k=2)
    g.confidence[0, 0] = [0.9, 0.8]
    g.boxes[0, 0, 1] = g.boxes[0, 0, 0] + 1.0  # near-identical box from the second anchor
    dets = decode([g], 0.5, CLASSES)
    assert len(dets) == 1 and dets.anchors.tolist() == [0] and dets.scores[0] == pytest.approx(0.9)


def test_threshold_maps_must_match_each_grid():
    g = grid()
    with pytest.raises(ValueError, match=r"thresholds\[0\]: expected shape \(4, 6\)"):
        decode([g], [np.full((3, 3), 0.5)], CLASSES)
    with pytest.raises(ValueError, match="one map per output grid"):
        decode([g], [np.full((4, 6), 0.5)] * 2, CLASSES)


def _pair(offset: float) -> np.ndarray:
    return np.array([[0, 0, 10, 10], [offset, 0, 10 + offset, 10]], np.float64)


@pytest.mark.parametrize("offset,iou_threshold,kept", [(6.0, 0.2, 1), (7.0, 0.2, 2), (5.0, 0.3, 1), (5.0, 0.34, 2)])
def test_nms_suppresses_when_iou_exceeds_the_threshold(offset, iou_threshold, kept):
    # IoU of two 10x10 boxes shifted by d is (10 - d) / (10 + d): 0.25 at 6, 0.176 at 7, 0.333 at 5.
    assert len(nms(_pair(offset), np.array([0.9, 0.8]), np.zeros(2, np.int64), iou_threshold=iou_threshold)) == kept


def test_nms_default_is_the_papers_0_2():
    assert len(nms(_pair(6.0), np.array([0.9, 0.8]), np.zeros(2, np.int64))) == 1


def test_nms_is_class_aware_and_keeps_the_higher_score():
    boxes = _pair(1.0)
    assert sorted(nms(boxes, np.array([0.6, 0.9]), np.array([0, 1]))) == [0, 1]
    assert nms(boxes, np.array([0.6, 0.9]), np.array([0, 0])).tolist() == [1]


def test_nms_greedy_order_a_suppressed_box_does_not_suppress():
    # A > B > C in score; A suppresses B; B would suppress C, but B is gone, and A-C do not overlap.
    boxes = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [10, 0, 20, 10]], np.float64)
    assert nms(boxes, np.array([0.9, 0.8, 0.7]), np.zeros(3, np.int64), iou_threshold=0.2).tolist() == [0, 2]


def test_decode_raw_follows_the_declared_box_encoding():
    layout = DenseLayout(
        input_width=64, input_height=32, class_names=CLASSES, grids=[GridSpec(stride=16, anchors=((8.0, 4.0),))]
    )
    raw = np.full((1 * 8, 2, 4), -20.0, np.float32)  # (K*(5+C), rows, cols): sigmoid ~ 0 everywhere
    raw[0:4, 1, 2] = 0.0  # sigmoid 0.5 -> offset 0.5, size (2*0.5)^2 = 1 anchor
    raw[4, 1, 2] = 20.0  # objectness ~ 1
    raw[5 + 1, 1, 2] = 20.0  # class 1
    (g,) = decode_raw([raw], layout, (128, 64))  # image twice the input size
    # centre = (0.5 + col) * 16 = 40, (0.5 + row) * 16 = 24 in input px; box 8x4 -> x2 in the image
    np.testing.assert_allclose(g.boxes[1, 2, 0], [72, 44, 88, 52], atol=1e-3)
    assert g.confidence[1, 2, 0] == pytest.approx(1.0, abs=1e-6) and g.class_ids[1, 2, 0] == 1
    assert g.confidence[0, 0, 0] < 1e-6
    with pytest.raises(ValueError, match=r"output grid 0: expected shape \(8, 2, 4\)"):
        decode_raw([raw[:, :1]], layout, (64, 32))


def test_detections_validate_their_fields():
    with pytest.raises(ValueError, match=r"Detections.boxes: expected an array of shape \(1, 4\)"):
        Detections(
            boxes=np.zeros((1, 3)),
            scores=np.ones(1, np.float32),
            class_ids=np.zeros(1, np.int64),
            grid=np.zeros(1, np.int64),
            cells=np.zeros((1, 2), np.int64),
            anchors=np.zeros(1, np.int64),
            class_names=CLASSES,
        )
    with pytest.raises(ValueError, match="scores"):
        Detections(
            boxes=np.zeros((1, 4)),
            scores=np.full(1, 1.5, np.float32),
            class_ids=np.zeros(1, np.int64),
            grid=np.zeros(1, np.int64),
            cells=np.zeros((1, 2), np.int64),
            anchors=np.zeros(1, np.int64),
            class_names=CLASSES,
        )
    assert len(Detections.empty(CLASSES)) == 0


def _logistic(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def test_decode_raw_equals_an_independent_decode_of_random_logits():
    layout = DenseLayout(
        input_width=64,
        input_height=48,
        class_names=CLASSES,
        grids=[
            GridSpec(stride=8, anchors=((6.0, 5.0), (12.0, 9.0))),
            GridSpec(stride=16, anchors=((20.0, 14.0), (30.0, 40.0))),
        ],
    )
    rng = np.random.default_rng(7)
    raw = [rng.normal(0.0, 2.0, (layout.channels(g), *layout.grid_shape(g))).astype(np.float32) for g in range(2)]
    image = (96, 60)  # (w, h): x1.5 and x1.25 of the input
    grids = decode_raw(raw, layout, image)
    sx, sy = image[0] / 64, image[1] / 48
    for g, (values, spec, dense) in enumerate(zip(raw, layout.grids, grids)):
        rows, cols = layout.grid_shape(g)
        for k, (aw, ah) in enumerate(spec.anchors):
            for i in range(rows):
                for j in range(cols):
                    t = [float(v) for v in values[k * 8 : (k + 1) * 8, i, j]]
                    cx = (2 * _logistic(t[0]) - 0.5 + j) * spec.stride
                    cy = (2 * _logistic(t[1]) - 0.5 + i) * spec.stride
                    w, h = (2 * _logistic(t[2])) ** 2 * aw, (2 * _logistic(t[3])) ** 2 * ah
                    classes = [_logistic(x) for x in t[5:]]
                    np.testing.assert_allclose(
                        dense.boxes[i, j, k],
                        [(cx - w / 2) * sx, (cy - h / 2) * sy, (cx + w / 2) * sx, (cy + h / 2) * sy],
                        rtol=1e-5,
                        atol=1e-4,
                    )
                    assert dense.confidence[i, j, k] == pytest.approx(_logistic(t[4]) * max(classes), rel=1e-5)
                    assert dense.class_ids[i, j, k] == int(np.argmax(classes))


def _random_grids(seed: int = 3) -> list[DenseGrid]:
    rng = np.random.default_rng(seed)
    grids = []
    for rows, cols in ((6, 8), (3, 4)):
        g = grid(rows, cols, k=2)
        g.confidence[:] = rng.uniform(0.0, 1.0, g.confidence.shape).astype(np.float32)
        g.class_ids[:] = rng.integers(0, 3, g.class_ids.shape)
        grids.append(g)
    return grids


def test_candidates_passing_equals_decode_at_any_threshold_even_at_equality():
    from flowdet_plugin.detectors.dense import Candidates

    grids = _random_grids()
    floor = Candidates.gather(grids, 0.1)
    exact = float(np.sort(floor.scores)[len(floor.scores) // 2])  # a threshold equal to a candidate's own score
    for thr in (exact, 0.1, 0.7):
        selected = floor.passing(thr)
        assert (selected.scores >= thr).all() and int((floor.scores >= thr).sum()) == selected.scores.size
        assert selected.suppress(CLASSES).to_records() == decode(grids, thr, CLASSES).to_records()
    assert exact in floor.passing(exact).scores  # equality passes, as in decode
    maps = [np.full(g.shape, 0.9, np.float32) for g in grids]
    i, j, k = np.argwhere(grids[1].confidence > 0.2)[0]
    maps[1][i, j] = grids[1].confidence[i, j, k]  # this cell's threshold is exactly its candidate's score
    selected = floor.passing(maps)
    assert selected.suppress(CLASSES).to_records() == decode(grids, maps, CLASSES).to_records()
    assert any(g == 1 and (r, c) == (i, j) for g, r, c in zip(selected.grid, selected.rows, selected.cols))


def test_candidate_and_detection_caps_are_exact():
    from flowdet_plugin.detectors.dense import MAX_CANDIDATES, MAX_DETECTIONS, Candidates

    n = MAX_CANDIDATES + 1
    g = grid(rows=1, cols=n, k=1)  # n separate boxes, distinct confidences
    g.confidence[0, :, 0] = np.linspace(0.2, 0.9, n, dtype=np.float32)
    cands = Candidates.gather([g], 0.1)
    everything = cands.suppress(CLASSES, max_detections=10 * n)
    assert len(everything) == MAX_CANDIDATES == 2000  # the lowest-scoring one never enters NMS
    assert float(everything.scores.min()) > float(g.confidence.min())
    assert len(cands.suppress(CLASSES)) == MAX_DETECTIONS == 300
    np.testing.assert_allclose(cands.suppress(CLASSES).scores, np.sort(g.confidence.ravel())[::-1][:300])


def test_the_ranked_list_holds_the_best_hundred_above_the_floor():
    from flowdet_plugin.detectors.dense import MAX_RANKED, SCORE_FLOOR, ranked_list

    g = grid(rows=3, cols=50, k=1)  # 150 separate boxes, distinct confidences, 10 below the floor
    g.confidence[:, :, 0] = np.linspace(0.01, 0.95, 150, dtype=np.float32).reshape(3, 50)
    ranked = ranked_list([g], CLASSES)
    assert len(ranked) == MAX_RANKED == 100
    np.testing.assert_allclose(ranked.scores, np.sort(g.confidence.ravel())[::-1][:100])
    few = grid(k=1)
    few.confidence[0, :3, 0] = [SCORE_FLOOR, 0.5, SCORE_FLOOR - 0.01]
    assert sorted(ranked_list([few], CLASSES).scores.tolist()) == pytest.approx([SCORE_FLOOR, 0.5])


def test_candidates_are_built_by_keyword_only():
    from flowdet_plugin.detectors.dense import Candidates

    fields = Candidates.gather([grid()], 0.5)
    with pytest.raises(TypeError):
        Candidates(*(getattr(fields, f) for f in ("grid", "rows", "cols", "anchors", "scores", "class_ids", "boxes")))


def test_nms_of_nothing_is_an_empty_index_array_and_grids_are_frozen():
    import dataclasses

    kept = nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0, np.int64))
    assert isinstance(kept, np.ndarray) and kept.dtype == np.int64 and kept.shape == (0,)
    g = grid()
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.boxes = None
    from flowdet_plugin.detectors.dense import Candidates

    with pytest.raises(dataclasses.FrozenInstanceError):
        Candidates.gather([g], 0.5).scores = None


def test_nms_keeps_overlapping_boxes_of_other_classes_at_any_threshold():
    boxes = np.array([[0, 0, 100, 100], [0, 0, 100, 100], [2, 2, 102, 102]], float)
    kept = nms(boxes, np.array([0.9, 0.8, 0.7]), np.array([0, 1, 2]), iou_threshold=0.01)
    assert kept.tolist() == [0, 1, 2]  # three classes: nothing suppresses across them
    assert nms(boxes, np.array([0.9, 0.8, 0.7]), np.array([1, 1, 1]), iou_threshold=0.01).tolist() == [0]


def test_no_candidate_gives_empty_detections_and_exactly_the_cap_enters_nms_whole():
    from flowdet_plugin.detectors.dense import MAX_CANDIDATES, Candidates

    empty = decode([grid()], 0.5, CLASSES)  # every confidence 0
    assert isinstance(empty, Detections) and len(empty) == 0 and empty.class_names == CLASSES
    g = grid(rows=1, cols=MAX_CANDIDATES, k=1)
    g.confidence[0, :, 0] = np.linspace(0.2, 0.9, MAX_CANDIDATES, dtype=np.float32)
    assert len(Candidates.gather([g], 0.1).suppress(CLASSES, max_detections=10 * MAX_CANDIDATES)) == MAX_CANDIDATES


def test_nms_keeps_classes_apart_even_for_boxes_within_a_pixel_of_the_origin():
    boxes = np.array(
        [[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0]]
    )  # |box| max 1: a span of 1 - 1 would not shift at all
    assert nms(boxes, np.array([0.9, 0.8]), np.array([0, 1]), iou_threshold=0.2).tolist() == [0, 1]


def test_nms_keeps_a_box_whose_iou_equals_the_threshold():
    boxes = np.array([[0.0, 0.0, 10.0, 10.0], [0.0, 0.0, 10.0, 2.0]])  # IoU exactly 20 / 100 = 0.2
    assert nms(boxes, np.array([0.9, 0.8]), np.array([0, 0]), iou_threshold=0.2).tolist() == [
        0,
        1,
    ]  # suppressed only above
    assert nms(boxes, np.array([0.9, 0.8]), np.array([0, 0]), iou_threshold=0.19).tolist() == [0]
