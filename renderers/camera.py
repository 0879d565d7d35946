"""Ego camera rig: intrinsics, pose (OpenCV axes) and the OpenGL matrices pybullet wants."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flowdet_plugin.types import CameraModel, EgoState

# OpenCV camera (x right, y down, z forward) -> OpenGL camera (x right, y up, z backward).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True, kw_only=True)
class CameraRig:
    """Camera fixed to the ego: image size [px], horizontal FOV [deg], mount (x fwd, y left, z up)
    [m] relative to the ego centre on the ground, downward pitch [deg], clip range [m]."""

    width: int
    height: int
    hfov_deg: float
    mount: tuple[float, float, float]
    pitch_deg: float
    near: float
    far: float

    @property
    def focal(self) -> float:
        """Focal length [px] (square pixels: fx = fy)."""
        return self.width / (2.0 * np.tan(np.radians(self.hfov_deg) / 2.0))

    def camera_to_ego(self) -> np.ndarray:
        """4x4 camera-to-ego transform: OpenCV camera axes, pitched down by ``pitch_deg``, at the mount [m]."""
        p = np.radians(self.pitch_deg)
        z_axis = np.array([np.cos(p), 0.0, -np.sin(p)])  # forward, pitched down
        x_axis = np.array([0.0, -1.0, 0.0])  # right of the vehicle
        y_axis = np.cross(z_axis, x_axis)  # down
        m = np.eye(4)
        m[:3, 0], m[:3, 1], m[:3, 2] = x_axis, y_axis, z_axis
        m[:3, 3] = self.mount
        return m

    def camera_model(self, ego: EgoState) -> CameraModel:
        """Camera with pose for the ego at ``ego`` (world frame)."""
        c, s = np.cos(ego.yaw), np.sin(ego.yaw)
        ego_to_world = np.array([[c, -s, 0, ego.x], [s, c, 0, ego.y], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)
        f = self.focal
        return CameraModel(
            width=self.width,
            height=self.height,
            fx=f,
            fy=f,
            cx=self.width / 2.0,
            cy=self.height / 2.0,
            near=self.near,
            far=self.far,
            camera_to_world=ego_to_world @ self.camera_to_ego(),
        )


def gl_view_matrix(camera: CameraModel) -> list[float]:
    """pybullet view matrix (column-major 16 floats) for ``camera``."""
    view = _CV_TO_GL @ np.linalg.inv(camera.camera_to_world)
    return view.T.reshape(-1).tolist()


def gl_projection_matrix(camera: CameraModel) -> list[float]:
    """pybullet projection matrix (column-major) matching the camera's intrinsics exactly."""
    w, h, n, f = camera.width, camera.height, camera.near, camera.far
    proj = np.array(
        [
            [2 * camera.fx / w, 0.0, 1.0 - 2 * camera.cx / w, 0.0],
            [0.0, 2 * camera.fy / h, 2 * camera.cy / h - 1.0, 0.0],
            [0.0, 0.0, -(f + n) / (f - n), -2 * f * n / (f - n)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return proj.T.reshape(-1).tolist()


def depth_from_buffer(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth buffer in [0, 1] -> z-depth [m]; the far plane (sky) becomes inf."""
    buffer = np.asarray(buffer, dtype=np.float64)
    depth = far * near / (far - (far - near) * buffer)
    depth[buffer >= 1.0 - 1e-7] = np.inf
    return depth.astype(np.float32)
