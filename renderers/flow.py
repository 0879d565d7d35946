"""Ground-truth optical flow from depth, the two camera poses and each object's rigid motion.

For a pixel of frame A with z-depth Z, its 3-D point is moved with whatever it belongs to (static
world, or the rigid motion of vehicle k between the two instants) and projected into camera B.
Sky pixels (Z = inf) are points at infinity: only the camera rotation moves them.
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import CameraModel


def _project(m: np.ndarray, rx: np.ndarray, ry: np.ndarray, z: np.ndarray, finite: np.ndarray) -> list:
    """Camera-B coordinates (x, y, z) of the points (rx z, ry z, z) of camera A moved by the 4x4 ``m`` (A camera
    -> B camera); where not ``finite`` the point is at infinity (a direction: translation does not apply).
    Elementwise over any broadcastable shapes; in place where it can (the same values as written out)."""
    cam = []
    for i in range(3):
        c = m[i, 0] * rx + m[i, 1] * ry
        c += m[i, 2]
        c *= z
        np.add(c, m[i, 3], out=c, where=finite)
        cam.append(c)
    return cam


def rigid_flow(
    depth: np.ndarray,
    instance_ids: np.ndarray,
    camera_a: CameraModel,
    *,
    camera_b: CameraModel,
    poses_a: dict[int, np.ndarray],
    poses_b: dict[int, np.ndarray],
    step: int = 1,
) -> np.ndarray:
    """Flow A -> B [px], HxWx2 float32 (u, v). NaN where undefined: the point's vehicle no longer
    exists in B, or the point ends behind camera B. ``step`` > 1: the flow of every ``step``-th pixel in each
    direction only (pixels (step i, step j)), ceil(H / step) x ceil(W / step).

    Each pixel's point goes from camera A to camera B in one 4x4 transform: the static world's
    (B's world-to-camera after A's camera-to-world), or that composed with its vehicle's motion.
    """
    full_h, full_w = depth.shape
    depth, instance_ids = depth[::step, ::step], instance_ids[::step, ::step]
    h, w = depth.shape
    u = np.arange(0, full_w, step, dtype=np.float64) + 0.5
    v = (np.arange(0, full_h, step, dtype=np.float64) + 0.5)[:, None]
    rx, ry = (u - camera_a.cx) / camera_a.fx, (v - camera_a.cy) / camera_a.fy
    finite = np.isfinite(depth)
    z = np.where(finite, depth, 1.0).astype(np.float64)
    static = camera_b.world_to_camera @ camera_a.camera_to_world
    xb, yb, zb = _project(static, rx, ry, z, finite)
    valid = np.ones((h, w), dtype=bool)
    rows, cols = np.nonzero(instance_ids >= 0)
    if len(rows):
        ids = instance_ids[rows, cols]
        present, slot = np.unique(ids, return_inverse=True)
        moved = np.full((len(present), 4, 4), np.nan)
        for k, track_id in enumerate(present):
            if track_id in poses_a and track_id in poses_b:
                motion = poses_b[track_id] @ np.linalg.inv(poses_a[track_id])
                moved[k] = camera_b.world_to_camera @ motion @ camera_a.camera_to_world
        m = moved[slot].transpose(1, 2, 0)  # 4 x 4 x n: one transform per vehicle pixel
        xb[rows, cols], yb[rows, cols], zb[rows, cols] = _project(
            m, rx[cols], ry[rows, 0], z[rows, cols], finite[rows, cols]
        )
        valid[rows, cols] = np.isfinite(m[0, 0])
    valid &= zb > 0.0
    flow = np.empty((h, w, 2), dtype=np.float32)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (coord, f, c, pixel) in enumerate(
            ((xb, camera_b.fx, camera_b.cx, u), (yb, camera_b.fy, camera_b.cy, v))
        ):
            coord *= f  # f x / z + c - pixel, in place, rounded to float32 once at the end
            coord /= zb
            coord += c
            np.subtract(coord, pixel, out=flow[..., k], casting="same_kind")
    flow[~valid] = np.nan
    return flow


def vehicle_poses(vehicles) -> dict[int, np.ndarray]:
    """track id -> 4x4 vehicle-to-world pose for a collection of VehicleState."""
    return {v.track_id: v.pose_matrix() for v in vehicles}
