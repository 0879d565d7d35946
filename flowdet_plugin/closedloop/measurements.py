"""Detector boxes as the function sees them: each box's monocular position and its standard deviation.

The ray through a box's bottom-centre pixel meets the flat road (``geometry.box_ranges``). That point is
not quite the vehicle's rear face: a box's lowest row is where the rear tyres meet the road, about
``rear_offset_m`` behind the rear face, and a rendered mask's last row ends about ``bottom_bias_px`` above
the contact line (a pixel joins the mask only when its centre is covered). Both are calibrated on ground-
truth boxes (``benchmarks/range_bias.py``) and taken off: the bottom edge moves down by ``bottom_bias_px``
before the ray is cast, and the range shrinks by ``rear_offset_m``.

Range by the ground plane is r = f_y h / (v - v_horizon), so a bottom-edge error of ``bottom_px`` pixels
gives sigma_r = r^2 bottom_px / (f_y h) (h: the camera's height): the range error grows with the range
squared over the focal length. The lateral error is r ``centre_px`` / f_x. Each has a floor (``floor_m``).
Width and height follow from the box at that range.
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.closedloop.contract import DetectedObject, Dimension3, Vector3
from flowdet_plugin.closedloop.geometry import box_ranges
from flowdet_plugin.types import CameraModel, EgoState


class MeasurementNoise(BaseModel):
    """How a box's bottom edge is read as a position: its calibrated offsets and the errors it is assumed to carry."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    bottom_bias_px: float = Field(0.57, description="a box's bottom edge lies this far above the contact line [px]")
    rear_offset_m: float = Field(0.89, description="the contact line lies this far behind the rear face [m]")
    bottom_px: float = Field(1.5, gt=0.0, description="the box bottom's error [px]: the range's")
    centre_px: float = Field(2.0, gt=0.0, description="the box centre's horizontal error [px]: the bearing's")
    floor_m: float = Field(0.15, gt=0.0, description="the least standard deviation of a position [m]")


def box_objects(
    camera: CameraModel,
    ego: EgoState,
    boxes: np.ndarray,
    *,
    t_capture: float,
    ego_length: float,
    noise: MeasurementNoise,
    scores: np.ndarray | None = None,
) -> list[DetectedObject]:
    """One ``DetectedObject`` per box (x0 y0 x1 y1 [px]) whose bottom lies on the road ahead of the ego's front
    bumper; ``scores`` (the detector's confidences) are their existence probabilities (1 without)."""
    boxes = np.asarray(boxes, float).reshape(-1, 4)
    height = float(camera.camera_to_world[2, 3])  # [m] above the road
    contact = boxes + np.array([0.0, 0.0, 0.0, noise.bottom_bias_px])
    out = []
    for i, (box, where) in enumerate(zip(boxes, box_ranges(camera, ego, contact))):
        if where is None:
            continue
        x = where.forward - ego_length / 2.0 - noise.rear_offset_m
        if x <= 0.0:
            continue
        r = math.hypot(where.forward, where.lateral)
        sigma_x = max(noise.floor_m, r * r * noise.bottom_px / (camera.fy * height))
        sigma_y = max(noise.floor_m, r * noise.centre_px / camera.fx)
        out.append(
            DetectedObject(
                id=i,
                existence_probability=1.0 if scores is None else float(scores[i]),
                measurement_time=t_capture,
                position=Vector3(round(x, 6), round(where.lateral, 6)),
                position_std=Vector3(round(sigma_x, 6), round(sigma_y, 6)),
                dimension=Dimension3(
                    None, round((box[2] - box[0]) * r / camera.fx, 4), round((box[3] - box[1]) * r / camera.fy, 4)
                ),
                box=tuple(float(v) for v in box),
            )
        )
    return out
