"""Object subsets: distance bands and the KITTI difficulty mapping, on hand-made annotations."""

from __future__ import annotations

import pytest

from flowdet_plugin.scoring.subsets import band, difficulties, kitti_difficulty


def _ann(height: float, visible: float, truncation: float, distance: float = 30.0) -> dict:
    return {
        "bbox": [0.0, 0.0, 20.0, height],
        "visible_fraction": visible,
        "truncation": truncation,
        "distance": distance,
    }


def test_kitti_levels_are_cumulative_and_hit_each_limit_on_both_sides():
    easy, moderate, hard = (kitti_difficulty(n, 375) for n in ("easy", "moderate", "hard"))
    assert (
        easy(_ann(40.0, 0.85, 0.15))
        and not easy(_ann(39.9, 0.85, 0.15))
        and not easy(_ann(40.0, 0.84, 0.15))
        and not easy(_ann(40.0, 0.9, 0.16))
    )
    assert (
        moderate(_ann(25.0, 0.5, 0.30))
        and not moderate(_ann(24.9, 0.9, 0.0))
        and not moderate(_ann(30.0, 0.49, 0.0))
        and not moderate(_ann(30.0, 0.9, 0.31))
    )
    assert hard(_ann(25.0, 0.1, 0.50)) and not hard(_ann(25.0, 0.09, 0.0)) and not hard(_ann(25.0, 0.9, 0.51))
    for a in (_ann(h, v, t) for h in (10, 25, 40, 80) for v in (0.05, 0.3, 0.6, 0.95) for t in (0.0, 0.2, 0.4, 0.6)):
        assert (not easy(a) or moderate(a)) and (not moderate(a) or hard(a))  # easy within moderate within hard
    assert difficulties(750)["easy"](_ann(80.0, 1.0, 0.0)) and not difficulties(750)["easy"](
        _ann(79.0, 1.0, 0.0)
    )  # heights scale
    with pytest.raises(ValueError, match="KITTI difficulty: expected one of easy, moderate, hard"):
        kitti_difficulty("extreme", 375)


def test_bands_are_half_open():
    near = band("distance", 0.0, 25.0)
    assert (
        near(_ann(30, 1, 0, distance=0.0))
        and near(_ann(30, 1, 0, distance=24.99))
        and not near(_ann(30, 1, 0, distance=25.0))
    )


def test_the_bands_as_documented_and_difficulty_follows_the_images_height():
    from flowdet_plugin.scoring.streaming import object_subsets
    from flowdet_plugin.scoring.subsets import DISTANCE_BANDS, VISIBILITY_BANDS

    assert DISTANCE_BANDS == {
        "near <25 m": (0.0, 25.0),
        "mid 25-50 m": (25.0, 50.0),
        "far >=50 m": (50.0, float("inf")),
    }
    assert VISIBILITY_BANDS == {"occluded <0.5": (0.0, 0.5), "partial 0.5-0.9": (0.5, 0.9), "clear >=0.9": (0.9, 1.01)}
    tall = object_subsets({"images": [{"id": 1, "height": 750}]})["per_difficulty"]["easy"]
    assert tall(_ann(80.0, 1.0, 0.0)) and not tall(_ann(79.0, 1.0, 0.0))
    assert object_subsets({"images": []})["per_difficulty"]["easy"](
        _ann(40.0, 1.0, 0.0)
    )  # no image: KITTI's own 375 px


def test_a_kitti_level_counts_a_detection_exactly_at_its_minimum_height():
    from flowdet_plugin.scoring.subsets import min_height_px

    easy = difficulties(375)["easy"]
    px = min_height_px("easy", 375)
    assert px == 40.0
    assert easy.detections({"bbox": [0.0, 0.0, 10.0, px]}) and not easy.detections({"bbox": [0.0, 0.0, 10.0, px - 0.1]})
