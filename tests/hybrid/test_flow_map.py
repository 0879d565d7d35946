"""Flow-map processing (Algorithm 1) on small hand-made maps, and the flow estimators' interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flowdet_plugin.flow import make_estimator
from flowdet_plugin.hybrid.flow_map import deviation, flow_magnitude, normalise, resize_clamped, threshold_maps

C_TH = 0.5
GRIDS = [(36, 60), (18, 30), (9, 15)]


def field(h=48, w=80, background=(1.0, 0.0)) -> np.ndarray:
    flow = np.zeros((h, w, 2), np.float32)
    flow[...] = background
    return flow


def test_equations_2_and_3_on_a_hand_made_map():
    mag = np.array([[1.0, 2.0], [3.0, 6.0]], np.float32)
    np.testing.assert_allclose(normalise(mag, "paper"), [[0, 1], [2, 5]])
    np.testing.assert_allclose(normalise(mag, "minmax"), [[0, 0.2], [0.4, 1.0]])
    np.testing.assert_allclose(deviation(mag), [[1.5, 0.5], [0.5, 3.5]])  # median 2.5


def test_paper_thresholds_lie_in_the_designs_interval():
    rng = np.random.default_rng(0)
    flow = rng.normal(0, 5, (48, 80, 2)).astype(np.float32)
    flow[10:20, 30:40] += 40.0
    for variant in ("paper", "minmax"):
        for m in threshold_maps(flow, GRIDS, C_TH, variant=variant):
            assert (m > C_TH / (1 + math.e**2)).all() and (m <= C_TH / (1 + math.e) + 1e-7).all()


def test_flat_field_gives_the_static_threshold_and_calibrated_keeps_c_th():
    flat = field()
    for m in threshold_maps(flat, GRIDS, C_TH, variant="paper"):
        np.testing.assert_allclose(m, C_TH / (1 + math.e), rtol=1e-6)  # sigmoid(0) = 0.5 -> c_th / (1 + e)
    for m in threshold_maps(flat, GRIDS, C_TH, variant="calibrated"):
        np.testing.assert_allclose(m, C_TH)


def test_calibrated_lowers_the_threshold_exactly_on_a_moving_blob():
    flow = field(h=72, w=120)
    flow[24:48, 40:80] = (12.0, 0.0)  # a blob moving 12 px against a 1 px background
    (m,) = threshold_maps(flow, [(9, 15)], C_TH, variant="calibrated")  # 8 px cells: blob = rows 3-5, cols 5-9
    inside = np.zeros_like(m, bool)
    inside[3:6, 5:10] = True
    assert (m[inside] < 0.5 * C_TH).all()
    far = np.ones_like(m, bool)
    far[2:7, 4:11] = False  # cells next to the blob may see bicubic spill-over
    np.testing.assert_allclose(m[far], C_TH)


def test_bicubic_resize_hits_every_grid_shape_and_stays_in_range():
    values = np.zeros((48, 80), np.float32)
    values[20:28, 30:50] = 1.0  # a step: bicubic overshoots it
    for shape in [(36, 60), (18, 30), (9, 15), (1, 1), (96, 160)]:
        out = resize_clamped(values, shape)
        assert out.shape == shape and out.min() >= 0.0 and out.max() <= 1.0


def test_non_finite_flow_is_handled_not_propagated():
    flow = field()
    flow[5:9, 5:9] = np.nan
    flow[0, 0] = np.inf
    assert np.isfinite(flow_magnitude(flow)).all()
    for variant in ("paper", "minmax", "calibrated"):
        maps = threshold_maps(flow, GRIDS, C_TH, variant=variant)
        assert all(np.isfinite(m).all() for m in maps)
    assert np.isfinite(flow_magnitude(np.full((4, 4, 2), np.nan, np.float32))).all()


def test_bad_inputs_are_clear_errors():
    with pytest.raises(ValueError, match="HxWx2"):
        threshold_maps(np.zeros((4, 4)), GRIDS)
    with pytest.raises(ValueError, match="variant"):
        threshold_maps(field(), GRIDS, C_TH, variant="nope")
    with pytest.raises(ValueError, match="unknown 'nope'"):
        make_estimator("nope")


def test_estimators_recover_a_known_image_shift(small_spec):
    from flowdet_plugin.sources.clip import SimulatedClip

    frames = list(
        SimulatedClip(small_spec("cruise", camera={"width": 320, "height": 192}), seed=3, frames=2, with_flow=True)
    )
    shifted = frames[0].rgb.copy()
    shifted[:, 2:] = frames[0].rgb[:, :-2]  # everything moves 2 px right
    moved = type(frames[0])(**{**frames[0].__dict__, "rgb": shifted, "index": 1})
    for name in ("dis_ultrafast", "dis_ultrafast_x0.5", "dis_medium", "farneback"):
        flow = make_estimator(name)(frames[0], moved)
        assert flow.shape == (192, 320, 2)
        assert np.median(flow[40:150, 40:280, 0]) == pytest.approx(2.0, abs=0.3), name
    gt = make_estimator("ground_truth")(frames[0], frames[1])
    assert gt is frames[0].flow


@pytest.mark.parametrize(
    "values", [[3.0], [2.0, 1.0], [1.0, 1.0, 2.0, 2.0], [5.0, 1.0, 4.0, 2.0, 3.0], list(range(10, 0, -1))]
)
def test_selection_median_equals_numpys(values):
    from flowdet_plugin.hybrid.flow_map import median

    assert median(np.array(values)) == pytest.approx(float(np.median(values)))


def test_hybrid_falls_back_on_the_first_frame_and_gt_flow_finds_at_least_as_many_objects():
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.hybrid.detector import HybridDetector
    from flowdet_plugin.scoring.matching import frame_boxes, match_frame
    from flowdet_plugin.sources.clip import SimulatedClip
    from scenarios.catalogue import load_scenario

    odn = load_detector("tiny", "cpu")
    hybrid = HybridDetector(odn, make_estimator("ground_truth"), C_TH, variant="paper")
    found = {"odn": 0, "hybrid": 0}
    for frame in SimulatedClip(load_scenario("cruise"), seed=6, frames=6, with_flow=True):
        result = hybrid(frame)
        assert result.used_flow == (frame.index > 0)
        required, ignore = frame_boxes(frame)
        plain = odn.detect(frame.rgb, C_TH)
        if frame.index == 0:
            assert result.detections.to_records() == plain.to_records()
            continue
        found["odn"] += int(match_frame(plain.boxes, plain.scores, required, ignore=ignore).gt_matched.sum())
        found["hybrid"] += int(
            match_frame(result.detections.boxes, result.detections.scores, required, ignore=ignore).gt_matched.sum()
        )
    assert found["odn"] > 0 and found["hybrid"] >= found["odn"]


def test_end_point_error_splits_by_band_regime_and_vehicle_pixels():
    from flowdet_plugin.flow.errors import EndPointError

    truth = np.zeros((4, 4, 2), np.float32)
    truth[:2, :, 0] = 20.0  # top half moves 20 px (band 10-30), bottom half still (band 0-1)
    truth[3, 3] = np.nan  # undefined ground truth is skipped
    ids = -np.ones((4, 4), np.int32)
    ids[:2, :2] = 7  # a vehicle in the moving half
    epe = EndPointError()
    epe.update(truth.copy(), truth, ids, regime="moving")
    assert epe.compute()["overall"] == {"epe_px": 0.0, "pixels": 15}
    epe.reset()
    epe.update(np.zeros_like(truth), truth, ids, regime="stopped")  # a zero estimate errs by the true motion
    m = epe.compute()
    assert m["overall"]["epe_px"] == pytest.approx(20.0 * 8 / 15, abs=1e-4)  # reported to 4 decimals
    assert m["per_magnitude"]["10-30 px"] == {"epe_px": 20.0, "pixels": 8}
    assert m["per_magnitude"]["0-1 px"] == {"epe_px": 0.0, "pixels": 7}
    assert m["vehicle"] == {"epe_px": 20.0, "pixels": 4} and m["background"]["pixels"] == 11
    assert m["per_regime"] == {"stopped": m["overall"]}


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def _spread_field(scale: float, seed: int = 5) -> np.ndarray:
    """A flow field with real spread: magnitudes vary by about ``scale`` px, plus one fast blob."""
    rng = np.random.default_rng(seed)
    flow = np.stack([2.0 + scale * rng.standard_normal((36, 60)), scale * rng.standard_normal((36, 60))], -1).astype(
        np.float32
    )
    flow[10:16, 20:30] = (25.0, 0.0)
    return flow


@pytest.mark.parametrize("scale", [0.05, 1.5])  # tau at its floor TAU_MIN_PX, and tau = 3 x 1.4826 x MAD above it
def test_threshold_maps_value_by_value_against_the_docstring_formulas(scale):
    from flowdet_plugin.hybrid.flow_map import MAD_TO_SIGMA, TAU_MIN_PX, motion_map

    assert (MAD_TO_SIGMA, TAU_MIN_PX) == (1.4826, 0.5)
    flow = _spread_field(scale)
    mag = np.hypot(flow[..., 0].astype(np.float64), flow[..., 1])
    d = np.abs(mag - np.median(mag))
    tau = max(3 * 1.4826 * np.median(d), 0.5)
    assert (tau > 0.5) == (scale > 1.0)
    g = np.maximum(d - tau, 0.0) / tau
    expected_motion = {"paper": _sigmoid(d), "minmax": _sigmoid(d / (mag.max() - mag.min())), "calibrated": g}
    expected_threshold = {
        "paper": C_TH / (1 + np.exp(2 * _sigmoid(d))),
        "minmax": C_TH / (1 + np.exp(2 * expected_motion["minmax"])),
        "calibrated": np.maximum(2 * C_TH / (1 + np.exp(2 * g)), C_TH / (1 + np.e**2)),
    }
    for variant in ("paper", "minmax", "calibrated"):
        np.testing.assert_allclose(motion_map(flow, variant), expected_motion[variant], rtol=1e-4, atol=1e-5)
        (m,) = threshold_maps(flow, [(36, 60)], C_TH, variant=variant)  # the input's own shape: resize is the identity
        np.testing.assert_allclose(m, expected_threshold[variant], rtol=1e-4, atol=1e-6)
    (m,) = threshold_maps(flow, [(36, 60)], C_TH, variant="calibrated")
    assert m.min() == pytest.approx(C_TH / (1 + math.e**2), rel=1e-6)  # the blob reaches the floor
    assert (m > C_TH - 1e-6).mean() > 0.5  # ordinary flow keeps c_th


def test_c_th_bounds_and_unknown_variants_are_errors():
    flow = field()
    assert threshold_maps(flow, GRIDS, 1.0, variant="paper")[0].max() == pytest.approx(1.0 / (1 + math.e))
    for bad in (0.0, -0.1, 1.01):
        with pytest.raises(ValueError, match=r"c_th: expected a confidence in \(0, 1\]"):
            threshold_maps(flow, GRIDS, bad)
    from flowdet_plugin.hybrid.flow_map import motion_map

    with pytest.raises(ValueError, match="flow-map variant: expected one of"):
        motion_map(flow, "fancy")
    with pytest.raises(ValueError, match=r"flow: expected an HxWx2 array, got shape \(4, 4, 3\)"):
        flow_magnitude(np.zeros((4, 4, 3), np.float32))


def test_median_and_non_finite_magnitudes_by_hand():
    from flowdet_plugin.hybrid.flow_map import median

    assert median(np.array([3.0, 1.0, 2.0], np.float32)) == 2.0
    assert median(np.array([4.0, 1.0, 3.0, 2.0], np.float32)) == 2.5
    assert median(np.array([[0.0, 7.0]], np.float32)) == 3.5
    flow = np.array([[[3.0, 4.0], [np.nan, 0.0]], [[0.0, 1.0], [np.inf, 0.0]]], np.float32)
    np.testing.assert_allclose(flow_magnitude(flow), [[5.0, 3.0], [1.0, 3.0]])  # non-finite -> median of (5, 1) = 3
    np.testing.assert_allclose(flow_magnitude(np.full((2, 2, 2), np.nan, np.float32)), 0.0)


def test_resize_clamped_clamps_to_the_given_range():
    values = np.zeros((8, 8), np.float32)
    values[3:5, 3:5] = 1.0
    out = resize_clamped(values, (16, 16), (0.0, 0.5))
    assert out.shape == (16, 16) and out.max() == pytest.approx(0.5) and out.min() >= 0.0
    own = resize_clamped(values, (16, 16))
    assert own.max() <= 1.0 and own.min() >= 0.0 and own.max() > 0.9


def test_minmax_scales_by_a_span_below_one_pixel():
    from flowdet_plugin.hybrid.flow_map import motion_map

    flow = field(h=8, w=8)
    flow[..., 0] = np.linspace(1.0, 1.4, 64, dtype=np.float32).reshape(8, 8)  # magnitudes span 0.4 px
    mag = flow[..., 0].astype(np.float64)
    expected = _sigmoid(np.abs(mag - np.median(mag)) / 0.4)
    np.testing.assert_allclose(normalise(flow_magnitude(flow), "minmax").max(), 1.0, rtol=1e-5)
    np.testing.assert_allclose(motion_map(flow, "minmax"), expected, rtol=1e-4)


def test_the_default_c_th_is_the_papers_and_an_infinite_vector_alone_is_replaced():
    flow = _spread_field(1.0)
    for got, want in zip(threshold_maps(flow, GRIDS), threshold_maps(flow, GRIDS, 0.5)):
        np.testing.assert_array_equal(got, want)
    inf_only = np.array([[[3.0, 4.0], [np.inf, 0.0]], [[0.0, 1.0], [0.0, 2.0]]], np.float32)  # no NaN: min stays finite
    np.testing.assert_allclose(flow_magnitude(inf_only), [[5.0, 2.0], [1.0, 2.0]])  # inf -> median of (5, 1, 2)
