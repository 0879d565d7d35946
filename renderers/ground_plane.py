"""Ground and sky for pixels no mesh covers, ray-cast exactly (deferred shading).

Rasterising a textured ground plane under the whole road costs TinyRenderer ~30 ms a frame at
640x384 (measured); intersecting each background pixel's ray with the plane z = GROUND_Z is a few
ms of numpy and gives the same geometry: correct perspective texture, depth and so optical flow.
Rays that miss the ground within the far plane see the sky.
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import CameraModel
from renderers.textures import GRASS_TILE

GROUND_Z = -0.02  # [m] ground plane height (just below the asphalt)


class GroundAndSky:
    """Fills background pixels with textured ground (with depth) or the sky gradient."""

    def __init__(self, camera: CameraModel, grass: np.ndarray, sky: np.ndarray, *, shade: float) -> None:
        h, w = camera.height, camera.width
        # Each pixel's ray in the camera frame is (rx[col], ry[row], 1): two 1-D arrays broadcast over the image.
        self._rx = (np.arange(w) + 0.5 - camera.cx) / camera.fx
        self._ry = ((np.arange(h) + 0.5 - camera.cy) / camera.fy)[:, None]
        # each texel as the fill writes it (shaded, rounded to float32, clipped, truncated): one gather a pixel
        self._grass = np.clip((grass * shade).astype(np.float32), 0, 255).astype(np.uint8)
        self._sky = sky

    def _ray_component(self, axis: np.ndarray, rows=None, cols=None) -> np.ndarray:
        """World-frame component (unit camera z) of the rays of every pixel, or of ``rows``/``cols`` only."""
        rx, ry = (self._rx, self._ry) if rows is None else (self._rx[cols], self._ry[rows, 0])
        return rx * axis[0] + ry * axis[1] + axis[2]

    def fill(self, rgb: np.ndarray, depth: np.ndarray, background: np.ndarray, *, camera: CameraModel) -> None:
        """Write ground/sky colour into ``rgb`` and z-depth [m] (inf for sky) into ``depth`` in place."""
        rot, origin = camera.camera_to_world[:3, :3], camera.camera_to_world[:3, 3]
        dir_z = self._ray_component(rot[2])
        with np.errstate(divide="ignore", invalid="ignore"):
            z_depth = (GROUND_Z - origin[2]) / dir_z  # ray parameter = z-depth since ray z = 1
        hit = background & (dir_z < 0) & (z_depth < camera.far)
        sky = background & ~hit
        np.copyto(rgb, self._sky, where=sky[..., None])
        np.copyto(depth, np.inf, where=sky)
        rows, cols = np.nonzero(hit)
        if len(rows):
            hz = z_depth[rows, cols]
            world = [origin[k] + self._ray_component(rot[k], rows, cols) * hz for k in (0, 1)]
            size = self._grass.shape[0]
            tex = [np.floor(c / GRASS_TILE * size).astype(np.int64) % size for c in world]
            rgb[rows, cols] = self._grass[tex[1], tex[0]]
            depth[rows, cols] = hz
