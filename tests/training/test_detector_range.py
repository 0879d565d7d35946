"""Training for range: approach scenes, views warped onto any network input, and the range probe."""

from __future__ import annotations

import numpy as np
import pytest

from flowdet_plugin.training.approach import END_GAP_M, approach_spec, approach_ticks
from flowdet_plugin.training.augment import AugmentConfig, augment
from flowdet_plugin.training.data import DataPlan
from flowdet_plugin.training.detection_range import RangeCurve, _bins, _held_from, probe_frames, probe_spec


def test_approach_scenes_are_seeded_far_and_end_before_the_target():
    specs = [approach_spec(s) for s in range(10000, 10040)]
    assert approach_spec(10007) == specs[7]
    assert all(120.0 <= s.lead.gap <= 190.0 and s.lead.initial_speed < s.ego.initial_speed for s in specs)
    assert sum(s.lead.initial_speed == 0.0 for s in specs) >= 16  # mostly stopped targets
    assert {s.lead.lane for s in specs} == {-1, 0, 1}
    for spec in specs:
        ticks = approach_ticks(spec, 10_000)
        closed = (spec.ego.initial_speed - spec.lead.initial_speed) * ticks / spec.camera.fps
        assert spec.lead.gap - closed == pytest.approx(END_GAP_M, abs=2.0)
    assert approach_ticks(specs[0], 8) == 8


def test_a_data_plan_refuses_held_out_approach_seeds():
    with pytest.raises(ValueError, match="seeds: detector training uses seeds >= 10000"):
        DataPlan(
            scenarios=("cruise",),
            seeds=(10000,),
            frames=8,
            frame_step=2,
            image_size=(640, 384),
            approach_seeds=(5,),
            approach_frame_step=3,
        )


def test_a_view_is_warped_onto_the_network_input_with_its_boxes():
    image = np.zeros((32, 64, 3), np.uint8)
    image[8:16, 16:32] = 255
    boxes = np.array([[0, 16.0, 8.0, 32.0, 16.0]], np.float32)
    fixed = AugmentConfig(scale=(1.0, 1.0), flip=0.0, brightness=0.0, contrast=0.0, saturation=0.0)
    view, kept, _ = augment(image, boxes, np.zeros((0, 4)), rng=np.random.default_rng(0), out_size=(80, 40), cfg=fixed)
    assert view.shape == (40, 80, 3)
    np.testing.assert_allclose(kept[0, 1:], [20.0, 10.0, 40.0, 20.0])  # 1.25 x the stored image
    assert view[12:18, 22:38].min() == 255 and view[:6, :70].max() == 0
    with pytest.raises(ValueError, match="does not keep the image's aspect"):
        augment(image, boxes, np.zeros((0, 4)), rng=np.random.default_rng(0), out_size=(80, 80))


def test_the_range_probe_bins_rates_and_the_distance_held_from():
    hits = [(12.0, True), (18.0, True), (25.0, True), (33.0, False), (41.0, True), (55.0, False)]
    assert _held_from(hits) == 25.0
    bins = _bins(hits)
    assert [b[:2] for b in bins] == [(10.0, 20.0), (20.0, 30.0), (30.0, 40.0), (40.0, 50.0), (50.0, 60.0)]
    curve = RangeCurve(
        detector="x", c_th=0.5, seeds=(1, 2), bins=bins, first_detected_m=(41.0, 18.0), held_from_m=(25.0, 18.0)
    )
    assert curve.range_at_rate(0.9) == 30.0 and curve.median_first_detected_m() == pytest.approx(29.5)
    missed = curve.model_copy(update={"first_detected_m": (41.0, None)})
    assert missed.median_first_detected_m() is None


def test_the_probe_scene_is_an_empty_road_with_a_stopped_car_ahead():
    spec = probe_spec(3)
    assert spec.road.vehicles_count == 0 and spec.lead.initial_speed == 0.0 and spec.lead.gap == 200.0
    assert probe_frames(spec) == 129  # (200 - 8) m at 80 km/h, 15 frames/s
    with pytest.raises(ValueError, match="held-out seeds"):
        from flowdet_plugin.training.detection_range import detection_ranges

        detection_ranges([], seeds=(10001,))
