"""Per-frame ground truth from the render: boxes, visibility, truncation, distance, motion.

The amodal box and the unoccluded silhouette come from projecting the very parts the renderer
draws (renderers.vehicle_geometry), clipped at the near plane; the visible box and pixel count come
from the rendered segmentation. The two are independent measurements of the same vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from itertools import product

import cv2
import numpy as np

from flowdet_plugin.types import CameraModel, EgoState, GroundTruthObject, VehicleState
from renderers.vehicle_geometry import vehicle_parts

SUBPIXEL_BITS = 4


@dataclass(frozen=True)
class IgnoreFloors:
    """Objects with a visible box lower than ``min_box_height_px`` [px] or a visible fraction below
    ``min_visible_fraction`` are flagged ``ignore`` (COCO iscrowd)."""

    min_box_height_px: float = 6.0
    min_visible_fraction: float = 0.1


def _clip_near(points_cam: np.ndarray, near: float) -> np.ndarray:
    """Camera-frame vertices of a convex part clipped to z >= near (adds edge crossings)."""
    front = points_cam[:, 2] >= near
    if front.all() or not front.any():
        return points_cam[front]
    a, b = points_cam[front], points_cam[~front]
    ia, ib = np.array(list(product(range(len(a)), range(len(b))))).T
    pa, pb = a[ia], b[ib]
    s = (near - pa[:, 2]) / (pb[:, 2] - pa[:, 2])
    return np.concatenate([a, pa + s[:, None] * (pb - pa)])


def _bounds(lengths) -> list[tuple[int, int]]:
    """(start, stop) rows of consecutive blocks of ``lengths`` rows (slicing: cheaper than np.split)."""
    stops = np.cumsum(lengths).tolist()
    return list(zip([0, *stops[:-1]], stops))


@lru_cache(maxsize=None)
def _stacked_vertices(
    category: str, length: float, width: float, height: float
) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """All part vertices of a model stacked (Nx3, vehicle frame) and each part's (start, stop) rows."""
    verts = [part.vertices() for part in vehicle_parts(category, length, width, height=height)]
    return np.concatenate(verts), _bounds([len(v) for v in verts])


def project_parts(
    camera: CameraModel, vehicle: VehicleState, world_to_camera: np.ndarray | None = None
) -> list[np.ndarray]:
    """Pixel polygons (Nx2, continuous coordinates) of each part of ``vehicle`` in front of the camera."""
    w2c = camera.world_to_camera if world_to_camera is None else world_to_camera
    to_cam = w2c @ vehicle.pose_matrix()
    verts, bounds = _stacked_vertices(vehicle.category, vehicle.length, vehicle.width, vehicle.height)
    pts = verts @ to_cam[:3, :3].T + to_cam[:3, 3]
    if pts[:, 2].min() < camera.near:
        parts = [p for p in (_clip_near(pts[a:b], camera.near) for a, b in bounds) if len(p)]
        if not parts:
            return []
        bounds = _bounds([len(p) for p in parts])
        pts = np.concatenate(parts)
    uv = pts[:, :2] / pts[:, 2:3] * (camera.fx, camera.fy) + (camera.cx, camera.cy)
    return [uv[a:b] for a, b in bounds]


def _silhouette_mask(polygons: list[np.ndarray], box: tuple[int, int, int, int]) -> np.ndarray:
    """Mask of pixels (centres) inside the union of the parts' convex hulls, within integer ``box``."""
    x0, y0, x1, y1 = box
    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    scale = 1 << SUBPIXEL_BITS
    # Pixel (i, j) has its centre at (i + 0.5, j + 0.5); OpenCV samples integer coordinates.
    pts = np.concatenate(polygons) - (x0 + 0.5, y0 + 0.5)
    pts = np.clip(np.round(pts * scale), -(1 << 20), 1 << 20).astype(np.int32)
    for a, b in _bounds([len(p) for p in polygons]):
        cv2.fillConvexPoly(mask, cv2.convexHull(pts[a:b]), 1, lineType=cv2.LINE_8, shift=SUBPIXEL_BITS)
    return mask.astype(bool)


def _relative_motion(
    camera: CameraModel, ego: EgoState, vehicle: VehicleState
) -> tuple[float, float, tuple[float, float]]:
    centre = np.array([vehicle.x, vehicle.y, vehicle.height / 2])
    offset = centre - camera.camera_to_world[:3, 3]
    distance = float(np.linalg.norm(offset))
    ego_velocity = ego.speed * np.array([np.cos(ego.yaw), np.sin(ego.yaw)])
    rel = np.array(vehicle.velocity) - ego_velocity
    range_rate = float(offset[:2] @ rel / max(distance, 1e-9))
    c, s = np.cos(ego.yaw), np.sin(ego.yaw)
    rel_ego = (float(c * rel[0] + s * rel[1]), float(-s * rel[0] + c * rel[1]))
    return distance, range_rate, rel_ego


def _clipped_projection(polygons: list[np.ndarray], w: int, h: int):
    """The projected parts' box clipped to the image [px] and the share of it cut off (truncation); None
    when nothing of it is inside."""
    allpts = np.concatenate(polygons)
    ux0, uy0 = allpts.min(axis=0)
    ux1, uy1 = allpts.max(axis=0)
    ax0, ay0, ax1, ay1 = max(ux0, 0.0), max(uy0, 0.0), min(ux1, float(w)), min(uy1, float(h))
    if ax1 <= ax0 or ay1 <= ay0:
        return None
    unclipped_area = (ux1 - ux0) * (uy1 - uy0)
    return (ax0, ay0, ax1, ay1), 1.0 - (ax1 - ax0) * (ay1 - ay0) / max(unclipped_area, 1e-9)


def _visible_box(instance_ids: np.ndarray, track_id: int, ibox: tuple[int, int, int, int], *, visible: int, size):
    """The box [px] of a vehicle's ``visible`` mask pixels, searched near its projected box ``ibox`` first
    (``size``: the image's (w, h) [px])."""
    w, h = size
    x0, y0, x1, y1 = max(ibox[0] - 2, 0), max(ibox[1] - 2, 0), min(ibox[2] + 2, w), min(ibox[3] + 2, h)
    rows, cols = np.nonzero(instance_ids[y0:y1, x0:x1] == track_id)
    if len(rows) == visible:
        return (float(x0 + cols.min()), float(y0 + rows.min()), float(x0 + cols.max() + 1), float(y0 + rows.max() + 1))
    rows, cols = np.nonzero(instance_ids == track_id)  # mask pixels outside the projected box: trust the mask
    return (float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1))


def extract_ground_truth(
    camera: CameraModel,
    ego: EgoState,
    vehicles: tuple[VehicleState, ...],
    *,
    instance_ids: np.ndarray,
    floors: IgnoreFloors = IgnoreFloors(),
) -> list[GroundTruthObject]:
    """Ground-truth objects for every vehicle inside the camera frustum, nearest first."""
    w, h = camera.width, camera.height
    ids = instance_ids.ravel()
    counts = np.bincount(ids[ids >= 0]) if np.any(ids >= 0) else np.zeros(0, dtype=np.int64)
    objects = []
    world_to_camera = camera.world_to_camera
    for vehicle in vehicles:
        distance, range_rate, rel_velocity = _relative_motion(camera, ego, vehicle)
        if distance > camera.far:
            continue
        polygons = project_parts(camera, vehicle, world_to_camera)
        if not polygons:
            continue
        clipped = _clipped_projection(polygons, w, h)
        if clipped is None:
            continue  # outside the frustum
        (ax0, ay0, ax1, ay1), truncation = clipped
        ibox = (int(np.floor(ax0)), int(np.floor(ay0)), int(np.ceil(ax1)), int(np.ceil(ay1)))
        ids_in_box = instance_ids[ibox[1] : ibox[3], ibox[0] : ibox[2]]
        others = (ids_in_box >= 0) & (ids_in_box != vehicle.track_id)
        occluded = int(np.count_nonzero(_silhouette_mask(polygons, ibox) & others)) if others.any() else 0
        visible = int(counts[vehicle.track_id]) if vehicle.track_id < len(counts) else 0
        visible_box = (
            _visible_box(instance_ids, vehicle.track_id, ibox, visible=visible, size=(w, h)) if visible else None
        )
        # Silhouette pixels covered by another vehicle are occluded; comparing against the
        # silhouette's own area would mistake TinyRenderer's ~0.5 px edge imprecision for occlusion.
        visible_fraction = visible / (visible + occluded) if visible + occluded else 0.0
        ignore = (
            visible_box is None
            or (visible_box[3] - visible_box[1]) < floors.min_box_height_px
            or visible_fraction < floors.min_visible_fraction
        )
        objects.append(
            GroundTruthObject(
                track_id=vehicle.track_id,
                category=vehicle.category,
                visible_box=visible_box,
                amodal_box=(float(ax0), float(ay0), float(ax1), float(ay1)),
                visible_pixels=visible,
                truncation=float(max(0.0, truncation)),
                visible_fraction=float(visible_fraction),
                distance=distance,
                range_rate=range_rate,
                relative_velocity=rel_velocity,
                ignore=bool(ignore),
                box3d=vehicle.box3d(),
            )
        )
    objects.sort(key=lambda o: o.distance)
    return objects
