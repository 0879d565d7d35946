"""Ground-truth optical flow from depth, the two camera poses and each object's rigid motion.

For a pixel of frame A with z-depth Z, its 3-D point is moved with whatever it belongs to (static
world, or the rigid motion of vehicle k between the two instants) and projected into camera B.
Sky pixels (Z = inf) are points at infinity: only the camera rotation moves them.
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import CameraModel


def rigid_flow(
    depth: np.ndarray,
    instance_ids: np.ndarray,
    camera_a: CameraModel,
    camera_b: CameraModel,
    poses_a: dict[int, np.ndarray],
    poses_b: dict[int, np.ndarray],
) -> np.ndarray:
    """Flow A -> B [px], HxWx2 float32 (u, v). NaN where undefined: the point's vehicle no longer
    exists in B, or the point ends behind camera B."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64) + 0.5, np.arange(h, dtype=np.float64) + 0.5)
    finite = np.isfinite(depth)
    z = np.where(finite, depth, 1.0)
    pts = np.stack(
        [(u - camera_a.cx) / camera_a.fx * z, (v - camera_a.cy) / camera_a.fy * z, z, finite.astype(np.float64)],
        axis=-1,
    )
    # A camera -> world (w = 0 rows are directions: translation does not apply).
    world = pts.reshape(-1, 4) @ camera_a.camera_to_world.T
    ids = instance_ids.reshape(-1)
    valid = np.ones(len(ids), dtype=bool)
    on_vehicle = np.flatnonzero(ids >= 0)
    if len(on_vehicle):
        present = np.unique(ids[on_vehicle])
        motions = np.full((len(present), 4, 4), np.nan)
        for k, track_id in enumerate(present):
            if track_id in poses_a and track_id in poses_b:
                motions[k] = poses_b[track_id] @ np.linalg.inv(poses_a[track_id])
        slot = np.searchsorted(present, ids[on_vehicle])
        world[on_vehicle] = np.einsum("nij,nj->ni", motions[slot], world[on_vehicle])
        valid[on_vehicle] = np.isfinite(motions[slot, 0, 0])
    cam_b = world @ camera_b.world_to_camera.T
    zb = cam_b[:, 2]
    valid &= zb > 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        ub = camera_b.fx * cam_b[:, 0] / zb + camera_b.cx
        vb = camera_b.fy * cam_b[:, 1] / zb + camera_b.cy
    flow = np.stack([ub - u.reshape(-1), vb - v.reshape(-1)], axis=-1)
    flow[~valid] = np.nan
    return flow.reshape(h, w, 2).astype(np.float32)


def vehicle_poses(vehicles) -> dict[int, np.ndarray]:
    """track id -> 4x4 vehicle-to-world pose for a collection of VehicleState."""
    return {v.track_id: v.pose_matrix() for v in vehicles}
