"""Forecasters on hand-made motion: per-box flow statistics, the flow shift, the Kalman tracker."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.forecast.box_motion import box_motion
from flowdet_plugin.forecast.forecasters import KalmanForecaster, shift_by_flow
from flowdet_plugin.types import Detections

CLASSES = ("car", "truck", "bus")
W, H = 320, 200
# the default filter on the jittered 40 px/s track below: box at 0.8 s and the position / size variances [px^2]
PINNED_KALMAN = [84.8952, 80.0, 104.8952, 93.628]
PINNED_KALMAN_VAR = [6.7466, 5.8166, 6.7466, 5.8166]


def _dets(boxes, scores=None) -> Detections:
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    n = len(boxes)
    z = np.zeros(n, np.int64)
    scores = np.full(n, 0.9, np.float32) if scores is None else np.asarray(scores, np.float32)
    return Detections(
        boxes=boxes,
        scores=scores,
        class_ids=z,
        grid=z.copy(),
        cells=np.zeros((n, 2), np.int64),
        anchors=z.copy(),
        class_names=CLASSES,
    )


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
    moved = shift_by_flow(dets, motion, 3.0, image_wh=(W, H), gain=1.0).boxes
    assert moved[0] == pytest.approx([106, 103, 126, 113])
    assert moved[1] == pytest.approx([0, 53, 26, 63])  # the left edge lies on the border: it stays
    assert moved[2] == pytest.approx([147, 50, 173, 70])  # 30% wider after 3 frames of 10% growth
    assert shift_by_flow(dets, motion, 3.0, image_wh=(W, H), gain=0.5).boxes[0] == pytest.approx(
        [103, 101.5, 123, 111.5]
    )
    assert shift_by_flow(dets, motion, 0.0, image_wh=(W, H), gain=1.0) is dets  # nothing to forecast
    far = shift_by_flow(dets, motion, 200.0, image_wh=(W, H), gain=1.0).boxes
    assert far.min() >= 0 and far[:, 2].max() <= W and far[:, 3].max() <= H  # clipped to the image


def test_kalman_forecaster_learns_a_constant_velocity_and_forecasts_it():
    kf = KalmanForecaster(class_names=CLASSES, image_wh=(W, H))
    for k in range(8):
        t = 0.1 * k
        kf.update(t, _dets([[50 + 40 * t, 80, 70 + 40 * t, 95]]))  # 40 px/s to the right
    box = kf.forecast(0.7 + 0.5).boxes[0]
    assert box == pytest.approx([50 + 40 * 1.2, 80, 70 + 40 * 1.2, 95], abs=1.5)
    assert kf.forecast(0.7).scores[0] == pytest.approx(0.9)


def test_kalman_forecasts_are_clipped_to_the_image():
    kf = KalmanForecaster(class_names=CLASSES, image_wh=(W, H))
    for k in range(6):
        t = 0.1 * k
        kf.update(t, _dets([[20 - 100 * t, 80, 40 - 100 * t, 95]]))  # 100 px/s to the left, towards the border
    box = kf.forecast(1.0).boxes[0]
    assert box[0] == 0.0 and 0.0 <= box[2] < 20.0


def test_kalman_forecaster_starts_and_drops_tracks():
    kf = KalmanForecaster(class_names=CLASSES, image_wh=(W, H), max_misses=1)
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
    moved = shift_by_flow(dets, motion, 4.0, image_wh=(W, H), gain=1.0, deadband_px=0.5).boxes
    assert moved[0] == pytest.approx([100, 100, 120, 110])  # under the deadband: stays
    assert moved[1] == pytest.approx([156, 50, 176, 70])  # 2 - 0.5 = 1.5 px per frame for 4 frames


def test_box_motion_reads_exactly_the_pixels_under_the_box_at_half_resolution():
    ys, xs = np.mgrid[0 : H // 2, 0 : W // 2].astype(np.float32)
    flow = np.stack([xs, ys], axis=-1)  # u = the half-res column, v = the half-res row
    (motion,) = box_motion(flow, np.array([[40.0, 20.0, 80.0, 40.0]]), (W, H))  # half-res cols 20-39, rows 10-19
    assert motion[0] == pytest.approx(29.5) and motion[1] == pytest.approx(14.5)
    assert motion[2] == pytest.approx((34.5 - 24.5) / 20.0) and motion[3] == pytest.approx((17.0 - 12.0) / 10.0)
    (edge,) = box_motion(flow, np.array([[300.0, 180.0, 330.0, 210.0]]), (W, H))  # runs off the image: clipped
    assert edge[0] == pytest.approx(154.5) and edge[1] == pytest.approx(94.5)
    thin = box_motion(flow, np.array([[40.0, 20.0, 41.0, 21.0], [50.0, 20.0, 50.0, 40.0]]), (W, H))
    assert thin[0, 0] == pytest.approx(20.0) and thin[0, 2] == 0.0 and thin[0, 3] == 0.0  # one pixel: no spread
    assert thin[1, 0] == pytest.approx(25.0) and thin[1, 2] == 0.0  # no width: its column, no growth
    (flat,) = box_motion(flow, np.array([[40.0, 30.0, 60.0, 30.0]]), (W, H))
    assert flat[1] == pytest.approx(15.0) and flat[3] == 0.0  # no height: its row
    corner = box_motion(flow, np.array([[0.0, 0.0, 4.0, 4.0], [330.0, 210.0, 340.0, 220.0]]), (W, H))
    assert corner[0] == pytest.approx([0.5, 0.5, 0.5, 0.5])  # half-res cols / rows 0-1: (1 - 0) / 2
    assert corner[1, :2] == pytest.approx([159.0, 99.0]) and corner[1, 2] == 0.0  # past the image: its last pixel
    unknown = np.full_like(flow, np.nan)
    assert box_motion(unknown, np.array([[40.0, 20.0, 80.0, 40.0]]), (W, H))[0] == pytest.approx([0, 0, 0, 0])


def test_shift_by_flow_grows_shrinks_and_clips_on_every_side():
    dets = _dets([[100, 100, 120, 110], [100, 5, 120, 15], [1.5, 50, 20, 60]])
    grow_y = np.array([[0.0, 0.0, 0.0, 0.1], [0.0, -3.0, 0.0, 0.0], [-1.0, 0.0, -0.1, 0.0]], np.float32)
    moved = shift_by_flow(dets, grow_y, 3.0, image_wh=(W, H), gain=1.0).boxes
    assert moved[0] == pytest.approx([100, 98.5, 120, 111.5])  # 30% taller
    assert moved[1] == pytest.approx([100, 0, 120, 6])  # moved up past the top: clipped at 0
    # 1.5 px from the border is not on it: the centre moves 3 px left, the width shrinks by 30%
    assert moved[2] == pytest.approx([7.75 - 6.475, 50, 7.75 + 6.475, 60], abs=1e-5)
    on_borders = _dets([[0, 0, 20, 10], [300, 190, W, H]])
    still = np.array([[5.0, 5.0, 0.0, 0.0], [-5.0, -5.0, 0.0, 0.0]], np.float32)
    moved = shift_by_flow(on_borders, still, 2.0, image_wh=(W, H), gain=1.0).boxes
    assert moved[0] == pytest.approx([0, 0, 30, 20]) and moved[1] == pytest.approx([290, 180, W, H])


def test_the_deadband_on_growth_is_relative_to_each_half_size():
    dets = _dets([[60, 100, 80, 110]])  # half sizes 10 x 5 px
    motion = np.array([[0.0, 0.0, 0.06, 0.12]], np.float32)
    moved = shift_by_flow(dets, motion, 4.0, image_wh=(W, H), gain=1.0, deadband_px=0.5).boxes[0]
    # growth shrunk by 0.5 / 10 = 0.05 in x and 0.5 / 5 = 0.1 in y: 1% and 2% per frame for 4 frames
    assert moved == pytest.approx([60 - 0.4, 100 - 0.4, 80 + 0.4, 110 + 0.4], abs=1e-5)


def test_kalman_forecaster_numbers_on_a_noisy_track_are_pinned():
    kf = KalmanForecaster(class_names=CLASSES, image_wh=(W, H))
    jitter = [0.0, 1.0, -1.0, 0.5, -0.5, 1.0]
    for k, dx in enumerate(jitter):
        t = 0.1 * k
        kf.update(t, _dets([[50 + 40 * t + dx, 80, 70 + 40 * t + dx, 96 - dx]]))
    assert kf.forecast(0.8).boxes[0] == pytest.approx(PINNED_KALMAN, abs=1e-3)
    (track,) = kf.tracks
    assert np.diag(track.p)[:4] == pytest.approx(PINNED_KALMAN_VAR, rel=1e-3)


def cv2_blur(image: np.ndarray) -> np.ndarray:
    """Noise smoothed to a texture DIS can follow."""
    import cv2

    return cv2.GaussianBlur(image, (0, 0), 2.0)


def _frame_record(i: int, t: float, available: float, used_flow: bool) -> dict:
    return {
        "t": t,
        "frame": i,
        "regime": "stopped",
        "decision": {"action": "odn", "available_t": available, "used_flow": used_flow},
    }


def _gt(frames: int, fps: float = 10.0) -> dict:
    """One 20 px car per frame moving 4 px per frame (as ``_frame_record``'s boxes), 10 fps."""
    return {
        "images": [
            {"id": i + 1, "width": 320, "height": 200, "t": i / fps, "regime": "stopped"} for i in range(frames)
        ],
        "annotations": [
            {
                "id": i + 1,
                "image_id": i + 1,
                "category_id": 1,
                "bbox": [10.0 + 4 * i, 10.0, 20.0, 20.0],
                "area": 400.0,
                "iscrowd": 0,
                "ignore": 0,
            }
            for i in range(frames)
        ],
        "categories": [{"id": 1, "name": "car"}, {"id": 2, "name": "truck"}, {"id": 3, "name": "bus"}],
    }


def test_the_consumer_without_a_forecast_scores_as_the_plain_path_and_charges_its_cost_after_arrival():
    from flowdet_plugin.forecast.consumer import ForecastSettings, consumer_outputs, score_with_consumer
    from flowdet_plugin.scoring.streaming import regime_subsets, stream_of, stream_records, streaming_ap
    from flowdet_plugin.scoring.timely import add_timely_scores

    frames = [_frame_record(i, 0.1 * i, 0.1 * i + 0.25, used_flow=i % 2 == 1) for i in range(6)]
    dets = [_dets([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]) for i in range(6)]
    boxes = [(np.array([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]), np.zeros((0, 4)), d) for i, d in enumerate(dets)]
    gt = _gt(6)
    plain = [dict(r) for r in frames]
    add_timely_scores(plain, boxes)
    plain_stream = stream_records(stream_of(plain, dets), [im["id"] for im in gt["images"]])
    plain_sap = streaming_ap(gt, plain_stream, 10.0, subsets=regime_subsets(gt))
    none = [dict(r) for r in frames]
    none_stream, none_sap = score_with_consumer(none, boxes, [None] * 6, gt=gt, fps=10.0, settings=ForecastSettings())
    assert none == plain and none_stream == plain_stream and none_sap == plain_sap
    settings = ForecastSettings(kind="flow", consumer_scale=2.0)
    _, usable = consumer_outputs(frames, dets, [None] * 6, settings=settings)
    for rec, t in zip(frames, usable):  # 2 x 3.7 ms, or 2 x 2.1 ms where the result brought its own flow
        cost = 2 * (2.1 if rec["decision"]["used_flow"] else 3.7) / 1e3
        assert t == pytest.approx(rec["decision"]["available_t"] + cost)
    motion = [np.array([[4.0, 0.0, 0.0, 0.0]], np.float32)] * 6  # 4 px per frame, as the boxes move
    moved = [dict(r) for r in frames]
    _, moved_sap = score_with_consumer(
        moved, boxes, motion, gt=gt, fps=10.0, settings=ForecastSettings(kind="flow", gain=1.0)
    )
    assert sum(r["timely_scores"]["found"] for r in moved) > sum(r["timely_scores"]["found"] for r in plain)
    assert moved_sap["overall"]["sAP50"] >= plain_sap["overall"]["sAP50"]


def test_the_consumer_measures_motion_from_the_action_flow_or_its_own_dis():
    from types import SimpleNamespace

    from flowdet_plugin.forecast.consumer import MotionSource, motion_of

    rng = np.random.default_rng(0)
    texture = cv2_blur((rng.random((H, W, 3)) * 255).astype(np.uint8))
    prev = SimpleNamespace(index=4, rgb=texture)
    cur = SimpleNamespace(index=5, rgb=np.roll(texture, 4, axis=1))  # everything 4 px to the right
    dets = _dets([[100.0, 50.0, 180.0, 130.0]])
    source = MotionSource((W, H))  # half-size DIS ultrafast, the real estimator
    measured = source(prev, cur, dets, None)
    assert measured[0, 0] == pytest.approx(4.0, abs=0.75) and abs(measured[0, 1]) < 0.75
    own = np.zeros((H, W, 2), np.float32)
    own[..., 1] = -2.0
    assert source(prev, cur, dets, own)[0, :2] == pytest.approx([0.0, -2.0])  # the action's own flow wins
    zero = [[0.0, 0.0, 0.0, 0.0]]
    assert source(None, cur, dets, None).tolist() == zero  # a first frame: no flow, no motion
    gap = SimpleNamespace(index=2, rgb=texture)
    assert source.consumer_flow(gap, cur) is None and source(gap, cur, dets, None).tolist() == zero
    assert motion_of(None, dets, (W, H)).tolist() == zero and motion_of(own, dets, (W, H))[0, 1] == -2.0


def test_the_consumer_settings_and_the_tracker_path():
    from pydantic import ValidationError

    from flowdet_plugin.forecast.consumer import ForecastSettings, answers, consumer_outputs, score_with_consumer

    default = ForecastSettings()
    assert (default.kind, default.gain, default.deadband_px, default.accel_px_s2, default.consumer_scale) == (
        "none",
        0.7,
        0.5,
        300.0,
        1.0,
    )
    assert default.cost_s() == 0.0 and ForecastSettings(kind="kalman").cost_s(own_flow=True) == pytest.approx(2e-3)
    assert ForecastSettings(kind="flow").cost_s() == pytest.approx(3.7e-3)
    with pytest.raises(ValidationError):
        ForecastSettings(kind="flow", spare=1)
    with pytest.raises(ValidationError):
        default.gain = 1.0  # frozen
    frames = [_frame_record(i, 0.1 * i, 0.1 * i + 0.25, used_flow=False) for i in range(8)]
    dets = [_dets([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]) for i in range(8)]
    boxes = [(np.array([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]), np.zeros((0, 4)), d) for i, d in enumerate(dets)]
    kalman = ForecastSettings(kind="kalman")
    outputs, _ = consumer_outputs(frames, dets, [None] * 8, settings=kalman)
    answer = answers(kalman, outputs, [r["t"] for r in frames], fps=10.0, image_wh=(W, H), class_names=CLASSES)
    late = answer(7, 5)  # output 5 (frame 5) asked at frame 7: the track, moved 2 frames on
    assert late.boxes[0, 0] == pytest.approx(10.0 + 4 * 7, abs=1.5)
    plain, tracked = [dict(r) for r in frames], [dict(r) for r in frames]
    score_with_consumer(plain, boxes, [None] * 8, gt=_gt(8), fps=10.0, settings=ForecastSettings())
    score_with_consumer(tracked, boxes, [None] * 8, gt=_gt(8), fps=10.0, settings=kalman)
    assert sum(r["timely_scores"]["found"] for r in tracked) > sum(r["timely_scores"]["found"] for r in plain)


def test_the_consumer_guards_and_edges():
    from pydantic import ValidationError

    from flowdet_plugin.forecast.consumer import ForecastSettings, answers, consumer_outputs, score_with_consumer

    with pytest.raises(ValidationError):
        ForecastSettings(gain=float("inf"))
    assert ForecastSettings(accel_px_s2=0.5).accel_px_s2 == 0.5 and ForecastSettings(consumer_scale=0.5).cost_s() == 0
    assert ForecastSettings(gain=0.5, deadband_px=0.2).gain == 0.5  # fractions of a frame's motion are fine
    frames = [_frame_record(i, 0.1 * i, 0.1 * i + 0.25, used_flow=False) for i in range(8)]
    dets = [_dets([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]) for i in range(8)]
    boxes = [(np.array([[10.0 + 4 * i, 10.0, 30.0 + 4 * i, 30.0]]), np.zeros((0, 4)), d) for i, d in enumerate(dets)]
    kalman = ForecastSettings(kind="kalman")
    outputs, _ = consumer_outputs(frames, dets, [None] * 8, settings=kalman)
    assert (
        len(answers(kalman, outputs, [r["t"] for r in frames], fps=10.0, image_wh=(W, H), class_names=CLASSES)(0, 0))
        == 1
    )  # fed first
    plain, tracked, still = ([dict(r) for r in frames] for _ in range(3))
    _, plain_sap = score_with_consumer(plain, boxes, [None] * 8, gt=_gt(8), fps=10.0, settings=ForecastSettings())
    _, tracked_sap = score_with_consumer(tracked, boxes, [None] * 8, gt=_gt(8), fps=10.0, settings=kalman)
    assert tracked_sap["overall"]["sAP50"] > plain_sap["overall"]["sAP50"]  # the sAP queries are forecast too
    # flow without measured motion: every box stays where it was, as with no forecast
    _, still_sap = score_with_consumer(
        still, boxes, [None] * 8, gt=_gt(8), fps=10.0, settings=ForecastSettings(kind="flow")
    )
    assert [r["timely_scores"] for r in still] == [r["timely_scores"] for r in plain]
    assert still_sap["overall"]["sAP50"] == plain_sap["overall"]["sAP50"]


def test_a_box_just_inside_the_top_border_moves_and_a_tracked_size_is_never_negative():
    from flowdet_plugin.forecast.forecasters import _to_box

    near_top = _dets([[50, 1.5, 70, 20]])  # 1.5 px below the top: not on the border, so it moves
    moved = shift_by_flow(near_top, np.array([[0.0, 2.0, 0.0, 0.0]], np.float32), 1.0, image_wh=(W, H), gain=1.0)
    assert moved.boxes[0] == pytest.approx([50, 3.5, 70, 22])
    assert _to_box(np.array([10.0, 10.0, 4.0, 0.5])) == pytest.approx([8.0, 9.75, 12.0, 10.25])  # thin is kept
    assert _to_box(np.array([10.0, 10.0, -4.0, -1.0])) == pytest.approx([10.0, 10.0, 10.0, 10.0])


def test_a_flow_answer_moves_a_result_by_the_frames_since_its_own_capture():
    from flowdet_plugin.forecast.consumer import ForecastSettings, Output, answers, shift_result

    settings = ForecastSettings(kind="flow", gain=1.0, deadband_px=0.0)
    motion = np.array([[2.0, 0.0, 0.0, 0.0]])  # 2 px per frame to the right
    output = Output(capture=3, detections=_dets([[100, 50, 120, 70]]), motion=motion, usable_t=0.35)
    times = [0.1 * i for i in range(8)]
    answer = answers(settings, [output], times, fps=10.0, image_wh=(W, H), class_names=CLASSES)
    expected = shift_result(output.detections, motion, 4.0, image_wh=(W, H), settings=settings)  # frame 7 - frame 3
    assert answer(7, 0).boxes[0] == pytest.approx(expected.boxes[0]) and answer(7, 0).boxes[0][0] == pytest.approx(108)


def test_a_consumer_output_is_built_by_keyword_and_cannot_change():
    import dataclasses

    from flowdet_plugin.forecast.consumer import Output

    with pytest.raises(TypeError):
        Output(0, _dets([]), np.zeros((0, 4)), 0.0)
    output = Output(capture=0, detections=_dets([]), motion=np.zeros((0, 4)), usable_t=0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        output.usable_t = 1.0
