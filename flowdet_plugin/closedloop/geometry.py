"""Range to a detected vehicle from its box, by ground-plane geometry (flat road, known camera pose).

The bottom edge of a vehicle's box is where its nearest face meets the road. The ray through the
bottom-centre pixel, cast from the camera (intrinsics and camera-to-world pose of the frame, OpenCV
axes), hits the ground plane z = 0 at that face; its offset from the ego, in the ego's heading
frame, is the range (forward, lateral) [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdet_plugin.types import CameraModel, EgoState


@dataclass(frozen=True)
class BoxRange:
    """Where a box's bottom-centre lands on the road, relative to the ego centre [m]."""

    forward: float  # along the ego's heading
    lateral: float  # to the ego's left


def ground_points(camera: CameraModel, pixels: np.ndarray) -> np.ndarray:
    """World (x, y) [m] where the rays through ``pixels`` (N x 2, u v [px]) meet z = 0; NaN above the horizon."""
    uv = np.asarray(pixels, float).reshape(-1, 2)
    rays_cam = np.column_stack(
        [(uv[:, 0] - camera.cx) / camera.fx, (uv[:, 1] - camera.cy) / camera.fy, np.ones(len(uv))]
    )
    rotation, origin = camera.camera_to_world[:3, :3], camera.camera_to_world[:3, 3]
    rays = rays_cam @ rotation.T
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(rays[:, 2] < -1e-9, -origin[2] / rays[:, 2], np.nan)
    return origin[:2] + depth[:, None] * rays[:, :2]


def box_ranges(camera: CameraModel, ego: EgoState, boxes: np.ndarray) -> list[BoxRange | None]:
    """The ``BoxRange`` of each box (x0, y0, x1, y1 [px]); None when its bottom lies above the horizon."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    points = ground_points(camera, np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]]))
    heading = np.array([np.cos(ego.yaw), np.sin(ego.yaw)])
    left = np.array([-heading[1], heading[0]])
    offsets = points - np.array([ego.x, ego.y])
    return [None if not np.all(np.isfinite(o)) else BoxRange(float(o @ heading), float(o @ left)) for o in offsets]
