"""Shared record types: the data contract between scenarios, renderers and perception.

Everything here is plain data (dataclasses + numpy arrays) so that the three packages can
exchange it without importing each other's machinery.

Conventions
-----------
* World frame: pybullet's right-handed, z-up frame. highway-env's (x, y) maps to (x, -y) and its
  heading to ``yaw = -heading`` (docs/design.md §3).
* Camera frame: OpenCV convention, x right, y down, z forward; ``camera_to_world`` maps camera
  coordinates [m] to world coordinates [m].
* Pixels: continuous coordinates, pixel (col i, row j) covers [i, i+1) x [j, j+1). Boxes are
  ``[x0, y0, x1, y1]`` in that frame (COCO's mask-to-box convention: x1 = last column + 1).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from enum import Enum

import numpy as np

BoxXYXY = tuple[float, float, float, float]

SKIPPED = "skipped"  # the action of a frame the ``latest`` scheduler did not process


class Regime(str, Enum):
    """Ego motion regime of a frame (docs/design.md §4.3)."""

    STOPPED = "stopped"
    MOVING = "moving"
    TRANSITION = "transition"


@dataclass(frozen=True, kw_only=True)
class CameraModel:
    """Pinhole camera: intrinsics [px] and pose.

    ``camera_to_world`` is a 4x4 homogeneous matrix (OpenCV camera axes), ``near``/``far`` are the
    clip distances [m] along the optical axis.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float
    far: float
    camera_to_world: np.ndarray

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsic matrix [px]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def world_to_camera(self) -> np.ndarray:
        """4x4 world-to-camera transform, the inverse of ``camera_to_world``."""
        return np.linalg.inv(self.camera_to_world)

    def to_record(self) -> dict:
        """The camera as a record of plain numbers (the pose rounded to 6 decimals)."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "cx": self.cx,
            "cy": self.cy,
            "near": self.near,
            "far": self.far,
            "camera_to_world": np.asarray(self.camera_to_world).round(6).tolist(),
        }


@dataclass(frozen=True, kw_only=True)
class EgoState:
    """Ego vehicle state in world coordinates: position [m], speed [m/s], yaw [rad]."""

    x: float
    y: float
    speed: float
    yaw: float

    def to_record(self) -> dict:
        """Exact floats: a recorded clip gives back the same state (and the same regime and frame records)."""
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Box3D:
    """Oriented 3-D box in world coordinates.

    ``center`` (x, y, z) [m] is the box centre (z = height / 2 for a vehicle on flat ground),
    ``size`` (length, width, height) [m], ``yaw`` [rad] about +z.
    """

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float

    def to_record(self) -> dict:
        """The box as a record of plain floats (centre and size to 4 decimals, yaw to 6)."""
        return {
            "center": [round(float(c), 4) for c in self.center],
            "size": [round(float(s), 4) for s in self.size],
            "yaw": round(float(self.yaw), 6),
        }


@dataclass(frozen=True, kw_only=True)
class GroundTruthObject:
    """One vehicle inside the camera frustum.

    ``visible_box`` comes from the segmentation mask (``None`` when fully occluded);
    ``amodal_box`` is the projection of the vehicle's full geometry, clipped to the image.
    ``truncation`` is the fraction of the unclipped amodal box area outside the image;
    ``visible_fraction`` is visible mask pixels over (visible + occluded), occluded being pixels of
    the vehicle's projected silhouette where another vehicle is drawn (occlusion only; truncation
    is separate). ``distance`` [m] from the camera centre to the box centre, ``range_rate``
    [m/s] its time derivative (negative = closing), ``relative_velocity`` [m/s] the object's
    velocity minus the ego's, in the ego frame (x forward, y left).
    """

    track_id: int
    category: str
    visible_box: BoxXYXY | None
    amodal_box: BoxXYXY
    visible_pixels: int
    truncation: float
    visible_fraction: float
    distance: float
    range_rate: float
    relative_velocity: tuple[float, float]
    ignore: bool
    box3d: Box3D

    def to_record(self) -> dict:
        """JSON-ready record of the object, rounded (boxes [px] to 3 decimals), with its 3-D box."""
        rnd = lambda box: None if box is None else [round(float(v), 3) for v in box]  # noqa: E731
        return {
            "track_id": self.track_id,
            "category": self.category,
            "visible_box": rnd(self.visible_box),
            "amodal_box": rnd(self.amodal_box),
            "visible_pixels": int(self.visible_pixels),
            "truncation": round(float(self.truncation), 4),
            "visible_fraction": round(float(self.visible_fraction), 4),
            "distance": round(float(self.distance), 3),
            "range_rate": round(float(self.range_rate), 3),
            "relative_velocity": [round(float(v), 3) for v in self.relative_velocity],
            "ignore": bool(self.ignore),
            "box3d": self.box3d.to_record(),
        }


@dataclass(kw_only=True)
class Frame:
    """One ego-camera frame with its ground truth, from whatever source (docs/design.md §1).

    Perception needs only ``index``, ``t`` [s] and ``rgb`` (HxWx3 uint8, after sensor effects). The
    rest is ground truth, None where the source has none: ``depth`` HxW float32 z-depth [m] along the
    optical axis (``inf`` for sky), ``instance_ids`` HxW int32 stable vehicle id per pixel (-1
    background), ``flow`` HxWx2 float32 forward flow t -> t+1 [px] (NaN where undefined), the
    ``camera`` model, the ``ego`` state, the ``objects`` (None: not known, so nothing is scored; an
    empty list: none there) and the ego's ``regime``.
    """

    index: int
    t: float
    scenario: str
    seed: int | None
    rgb: np.ndarray
    depth: np.ndarray | None
    instance_ids: np.ndarray | None
    camera: CameraModel | None
    ego: EgoState | None
    objects: list[GroundTruthObject] | None
    regime: Regime | None = Regime.TRANSITION
    flow: np.ndarray | None = None
    extras: dict = field(default_factory=dict)

    def to_record(self) -> dict:
        """JSON-ready ground-truth record (no pixel arrays); ``t`` exact, as timely scoring compares times."""
        return {
            "index": self.index,
            "t": self.t,
            "scenario": self.scenario,
            "seed": self.seed,
            "regime": self.regime.value,
            "ego": self.ego.to_record(),
            "camera": self.camera.to_record(),
            "objects": [o.to_record() for o in self.objects],
            **self.extras,
        }


# --- simulator state handed from scenarios/ to renderers/ (read-only snapshots) -------------


@dataclass(frozen=True, kw_only=True)
class VehicleState:
    """A traffic vehicle at one tick, in world coordinates.

    ``x, y`` centre on the ground [m], ``yaw`` [rad], ``speed`` [m/s] along the heading,
    ``velocity`` (vx, vy) [m/s]; ``length, width, height`` [m] of its model.
    """

    track_id: int
    category: str
    model: str
    colour: tuple[float, float, float]
    x: float
    y: float
    yaw: float
    speed: float
    velocity: tuple[float, float]
    length: float
    width: float
    height: float

    def box3d(self) -> Box3D:
        """The vehicle's oriented 3-D box, centred at half its height above the ground."""
        return Box3D((self.x, self.y, self.height / 2), (self.length, self.width, self.height), self.yaw)

    def pose_matrix(self) -> np.ndarray:
        """4x4 vehicle-to-world transform (vehicle frame: x forward, y left, z up, origin on ground)."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        m = np.eye(4)
        m[:2, :2] = [[c, -s], [s, c]]
        m[0, 3], m[1, 3] = self.x, self.y
        return m


@dataclass(frozen=True)
class LaneLine:
    """A painted line: ``points`` Nx2 world polyline [m], ``dashed`` or solid."""

    points: np.ndarray
    dashed: bool


@dataclass(frozen=True)
class RoadGeometry:
    """Static road surface from the simulator's lane network.

    ``lane_strips``: per lane, (left_edge Nx2, right_edge Nx2) world polylines [m] sampled at the
    same arc lengths; ``lines``: lane markings; ``extent``: (xmin, ymin, xmax, ymax) [m].
    """

    lane_strips: tuple[tuple[np.ndarray, np.ndarray], ...]
    lines: tuple[LaneLine, ...]
    extent: tuple[float, float, float, float]


@dataclass(frozen=True, kw_only=True)
class SimSnapshot:
    """Everything a renderer needs from one simulator tick: time [s], ego and traffic."""

    tick: int
    t: float
    ego: EgoState
    vehicles: tuple[VehicleState, ...]


# --- perception outputs ---------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Detections:
    """Detector output for one image, after thresholding and NMS.

    ``boxes`` Nx4 float32 ``[x0, y0, x1, y1]`` [px] in the image the detector was given;
    ``scores`` N float32 confidences in [0, 1]; ``class_ids`` N int64 indices into ``class_names``;
    ``grid`` N int64 index of the output grid each came from, ``cells`` Nx2 int64 its (row, col)
    in that grid and ``anchors`` N int64 its anchor slot (0 for anchor-free layouts).

    These are the *operating* detections, cut at the operating threshold (scalar or Hybrid's per-cell
    map): what a consumer sees. ``scored``, where the detector gives it, is the ranked list they were
    cut from, COCO's convention for AP: every candidate above a low floor through NMS, at most 100
    (``detectors/dense.py``). AP and sAP score ``ranked``: the list if given, else these.
    """

    boxes: np.ndarray
    scores: np.ndarray
    class_ids: np.ndarray
    grid: np.ndarray
    cells: np.ndarray
    anchors: np.ndarray
    class_names: tuple[str, ...]
    scored: Detections | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.scored is not None and self.scored.scored is not None:
            raise ValueError("Detections.scored: a ranked list has no list of its own")
        n = len(self.scores)
        shapes = {"boxes": (n, 4), "scores": (n,), "class_ids": (n,), "grid": (n,), "cells": (n, 2), "anchors": (n,)}
        for name, shape in shapes.items():
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.shape != shape:
                got = getattr(value, "shape", type(value).__name__)
                raise ValueError(f"Detections.{name}: expected an array of shape {shape}, got {got}")
        if n and not np.isfinite(self.boxes).all():
            raise ValueError("Detections.boxes: non-finite coordinates")
        if n and ((self.scores < 0) | (self.scores > 1)).any():
            raise ValueError("Detections.scores: confidences must lie in [0, 1]")
        if n and ((self.class_ids < 0) | (self.class_ids >= len(self.class_names))).any():
            raise ValueError(f"Detections.class_ids: must index class_names {self.class_names}")

    @classmethod
    def empty(cls, class_names: tuple[str, ...]) -> Detections:
        """No detections, for these class names."""
        z = np.zeros(0, np.int64)
        return cls(
            boxes=np.zeros((0, 4), np.float32),
            scores=np.zeros(0, np.float32),
            class_ids=z,
            grid=z.copy(),
            cells=np.zeros((0, 2), np.int64),
            anchors=z.copy(),
            class_names=tuple(class_names),
        )

    def __len__(self) -> int:
        return len(self.scores)

    @property
    def ranked(self) -> Detections:
        """What AP scores: the ranked list the detections were cut from, or the detections themselves."""
        return self if self.scored is None else self.scored

    def with_scored(self, scored: Detections | None) -> Detections:
        """These detections with ``scored`` as their ranked list."""
        return replace(self, scored=scored)

    def to_records(self) -> list[dict]:
        """JSON-ready list, one dict per detection."""
        return [
            {
                "box": [round(float(v), 2) for v in box],
                "score": round(float(score), 5),
                "category": self.class_names[int(cid)],
                "grid": int(g),
                "cell": [int(c) for c in cell],
                "anchor": int(a),
            }
            for box, score, cid, g, cell, a in zip(
                self.boxes, self.scores, self.class_ids, self.grid, self.cells, self.anchors
            )
        ]


@dataclass(frozen=True, kw_only=True)
class Decision:
    """One frame's selection: what was known, what was chosen, what it cost.

    A frame the scheduler skipped (``latest``: overtaken by a newer frame) has ``action`` SKIPPED,
    no cost and no result (``available_t`` None).
    """

    t: float  # capture time of the frame [s]
    frame: int
    backlog_before: float  # Q[t] [frames]
    backlog_after: float  # Q[t+1] [frames]
    arrivals: float  # a[t] [frames]
    service: float  # b(a[t]) [frames]
    performance_estimates: dict[str, float]  # P_hat per action
    arrival_estimates: dict[str, float]  # a_hat per action [frames]
    action: str
    latency_ms: float  # the cycle time the queue was charged [ms]
    candidates: int  # candidates that passed the thresholds (before NMS)
    detections: int
    used_flow: bool
    available_t: float | None  # when its result is available [s] (``selection/schedulers.py``)

    @property
    def skipped(self) -> bool:
        """Whether the scheduler skipped this frame (``action`` is SKIPPED)."""
        return self.action == SKIPPED

    def to_record(self) -> dict:
        """The decision as a plain dict of its fields."""
        return asdict(self)
