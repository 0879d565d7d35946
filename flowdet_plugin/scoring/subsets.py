"""Object subsets for scores: distance and visibility bands, and the KITTI difficulty levels.

A subset is a predicate on a COCO annotation (``coco_map``'s ``keep``): objects outside it become
ignore regions, so detections on them count neither way while the objects inside must be found.
A ``Subset`` may also say which detections count: KITTI's devkit ignores the detections lower than
a level's minimum box height as it ignores the objects (neither a hit nor a false alarm). Where such
a detection is the one that overlaps a required object, the devkit leaves the object unscored and
here it is missed (COCO has no ignored detections): the difference is confined to boxes within a few
pixels of the height floor.

KITTI difficulty (Geiger et al., CVPR 2012), cumulative as in KITTI: easy = box height >= 40 px,
fully visible, truncation <= 0.15; moderate = >= 25 px, at most partly occluded, truncation <=
0.30; hard = >= 25 px, at most largely occluded, truncation <= 0.50. Our mapping: KITTI's heights
are for its 375-px-high images and scale with ours (height x image height / 375); its occlusion
levels map onto our visible fraction (occlusion only, truncation apart): fully visible >= 0.85,
partly occluded >= 0.5, largely occluded >= 0.1 (the ground-truth ignore floor). Truncation is our
own field (amodal box area outside the image).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

Keep = Callable[[dict], bool]  # on a COCO annotation, or on a COCO result (bbox xywh [px])


@dataclass(frozen=True)
class Subset:
    """The objects inside a subset and, optionally, the detections that count in it (None: every one)."""

    objects: Keep
    detections: Keep | None = None

    def __call__(self, ann: dict) -> bool:
        """Whether the annotation ``ann`` is inside."""
        return self.objects(ann)


DISTANCE_BANDS = {"near <25 m": (0.0, 25.0), "mid 25-50 m": (25.0, 50.0), "far >=50 m": (50.0, float("inf"))}
VISIBILITY_BANDS = {"occluded <0.5": (0.0, 0.5), "partial 0.5-0.9": (0.5, 0.9), "clear >=0.9": (0.9, 1.01)}

KITTI_IMAGE_HEIGHT_PX = 375
MIN_VISIBLE_AT_OCCLUSION = (0.85, 0.5, 0.1)  # KITTI occlusion level 0 / 1 / 2 -> our visible fraction
KITTI_DIFFICULTY = {  # name: (min box height [px at 375], max occlusion level, max truncation)
    "easy": (40.0, 0, 0.15),
    "moderate": (25.0, 1, 0.30),
    "hard": (25.0, 2, 0.50),
}


def band(key: str, lo: float, hi: float) -> Keep:
    """Annotations with ``lo <= ann[key] < hi``."""
    return lambda ann: lo <= ann[key] < hi


def kitti_difficulty(name: str, image_height: int) -> Keep:
    """Annotations inside KITTI difficulty ``name`` for images ``image_height`` px high (mapping above)."""
    if name not in KITTI_DIFFICULTY:
        raise ValueError(f"KITTI difficulty: expected one of {', '.join(KITTI_DIFFICULTY)}, got {name!r}")
    _, occlusion, max_truncation = KITTI_DIFFICULTY[name]
    min_px, min_visible = min_height_px(name, image_height), MIN_VISIBLE_AT_OCCLUSION[occlusion]
    return lambda ann: (
        ann["bbox"][3] >= min_px and ann["visible_fraction"] >= min_visible and ann["truncation"] <= max_truncation
    )


def min_height_px(name: str, image_height: int) -> float:
    """KITTI level ``name``'s minimum box height [px] in images ``image_height`` px high."""
    return KITTI_DIFFICULTY[name][0] * image_height / KITTI_IMAGE_HEIGHT_PX


def distance_bands() -> dict[str, Subset]:
    """The distance bands (every detection counts: a false alarm has no distance)."""
    return {name: Subset(band("distance", lo, hi)) for name, (lo, hi) in DISTANCE_BANDS.items()}


def difficulties(image_height: int) -> dict[str, Subset]:
    """KITTI's levels: their objects, and the detections at least as high as the level's minimum."""
    return {
        name: Subset(
            kitti_difficulty(name, image_height),
            lambda result, px=min_height_px(name, image_height): result["bbox"][3] >= px,
        )
        for name in KITTI_DIFFICULTY
    }
