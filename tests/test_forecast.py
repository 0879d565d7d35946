"""Forecasters on hand-made motion: per-box flow statistics, the flow shift, the Kalman tracker."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.forecast.box_motion import box_motion
from flowdet_plugin.forecast.forecasters import KalmanForecaster, shift_by_flow
from flowdet_plugin.types import Detections

CLASSES = ("car", "truck", "bus")
W, H = 320, 200


def _dets(boxes, scores=None) -> Detections:
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    n = len(boxes)
    z = np.zeros(n, np.int64)
    scores = np.full(n, 0.9, np.float32) if scores is None else np.asarray(scores, np.float32)
    return Detections(boxes, scores, z, z.copy(), np.zeros((n, 2), np.int64), z.copy(), CLASSES)


def test_box_motion_reads_translation_and_growth_inside_each_box():
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    flow = np.stack([np.full_like(xs, 3.0), np.full_like(xs, -1.0)], axis=-1)
    flow[:, 200:] = np.stack([0.05 * (xs[:, 200:] - 250.0), 0.05 * (ys[:, 200:] - 100.0)], axis=-1)  # expanding
    flow[0:10, 0:10] = np.nan  # unknown flow is ignored
    motion = box_motion(flow, np.array([[0.0, 0.0, 40.0, 40.0], [230.0, 80.0, 270.0, 120.0]]), (W, H))
    assert motion[0] == pytest.approx([3.0, -1.0, 0.0, 0.0])
    assert motion[1, :2] == pytest.approx([0.0, 0.0], abs=0.1) and motion[1, 2:] == pytest.approx(
        [0.05, 0.05], abs=0.005
    )
    half = flow[::2, ::2]  # at half resolution (vectors still in frame pixels) the same boxes give the same motion
    assert box_motion(half, np.array([[0.0, 0.0, 40.0, 40.0]]), (W, H))[0] == pytest.approx([3.0, -1.0, 0.0, 0.0])
    assert box_motion(flow, np.zeros((0, 4)), (W, H)).shape == (0, 4)


def test_shift_by_flow_moves_and_grows_boxes_and_keeps_border_edges():
    dets = _dets([[100, 100, 120, 110], [0, 50, 20, 60], [150, 50, 170, 70]])
    motion = np.array([[2.0, 1.0, 0.0, 0.0], [2.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.1, 0.0]], np.float32)
    moved = shift_by_flow(dets, motion, 3.0, (W, H), gain=1.0).boxes
    assert moved[0] == pytest.approx([106, 103, 126, 113])
    assert moved[1] == pytest.approx([0, 53, 26, 63])  # the left edge lies on the border: it stays
    assert moved[2] == pytest.approx([147, 50, 173, 70])  # 30% wider after 3 frames of 10% growth
    assert shift_by_flow(dets, motion, 3.0, (W, H), gain=0.5).boxes[0] == pytest.approx([103, 101.5, 123, 111.5])
    assert shift_by_flow(dets, motion, 0.0, (W, H), gain=1.0) is dets  # nothing to forecast
    far = shift_by_flow(dets, motion, 200.0, (W, H), gain=1.0).boxes
    assert far.min() >= 0 and far[:, 2].max() <= W and far[:, 3].max() <= H  # clipped to the image


def test_kalman_forecaster_learns_a_constant_velocity_and_forecasts_it():
    kf = KalmanForecaster(CLASSES, (W, H))
    for k in range(8):
        t = 0.1 * k
        kf.update(t, _dets([[50 + 40 * t, 80, 70 + 40 * t, 95]]))  # 40 px/s to the right
    box = kf.forecast(0.7 + 0.5).boxes[0]
    assert box == pytest.approx([50 + 40 * 1.2, 80, 70 + 40 * 1.2, 95], abs=1.5)
    assert kf.forecast(0.7).scores[0] == pytest.approx(0.9)


def test_kalman_forecaster_starts_and_drops_tracks():
    kf = KalmanForecaster(CLASSES, (W, H), max_misses=1)
    kf.update(0.0, _dets([[10, 10, 30, 30]]))
    kf.update(0.1, _dets([[10, 10, 30, 30], [200, 100, 240, 130]]))  # a second vehicle appears
    assert len(kf.forecast(0.1)) == 2
    kf.update(0.2, _dets([[200, 100, 240, 130]]))  # the first is not seen: kept in memory, not shown
    assert len(kf.tracks) == 2 and len(kf.forecast(0.2)) == 1
    kf.update(0.3, _dets([[200, 100, 240, 130]]))  # unseen twice: dropped
    assert len(kf.tracks) == 1
    kf.update(0.4, _dets(np.zeros((0, 4))))
    assert len(kf.forecast(0.4)) == 0 and len(kf.tracks) == 1


def test_a_deadband_keeps_flow_noise_from_moving_slow_boxes():
    dets = _dets([[100, 100, 120, 110], [150, 50, 170, 70]])
    motion = np.array([[0.3, -0.4, 0.0, 0.0], [2.0, 0.0, 0.0, 0.0]], np.float32)
    moved = shift_by_flow(dets, motion, 4.0, (W, H), gain=1.0, deadband_px=0.5).boxes
    assert moved[0] == pytest.approx([100, 100, 120, 110])  # under the deadband: stays
    assert moved[1] == pytest.approx([156, 50, 176, 70])  # 2 - 0.5 = 1.5 px per frame for 4 frames
