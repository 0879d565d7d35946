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

    def __init__(self, camera: CameraModel, grass: np.ndarray, sky: np.ndarray, shade: float) -> None:
        h, w = camera.height, camera.width
        u, v = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
        self._rays = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], axis=-1)
        self._grass = grass
        self._sky = sky
        self._shade = shade

    def fill(self, rgb: np.ndarray, depth: np.ndarray, background: np.ndarray, camera: CameraModel) -> None:
        """Write ground/sky colour into ``rgb`` and z-depth [m] (inf for sky) into ``depth`` in place."""
        rows, cols = np.nonzero(background)
        rays = self._rays[rows, cols]  # camera frame, z = 1
        rot, origin = camera.camera_to_world[:3, :3], camera.camera_to_world[:3, 3]
        dir_z = rays @ rot[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z_depth = (GROUND_Z - origin[2]) / dir_z  # ray parameter = z-depth since ray z = 1
        hit = (dir_z < 0) & (z_depth < camera.far)
        colour = self._sky[rows, cols].astype(np.float32)
        if np.any(hit):
            hr, hc, hz = rows[hit], cols[hit], z_depth[hit]
            world = origin[:2] + (rays[hit] @ rot[:2].T) * hz[:, None]
            size = self._grass.shape[0]
            tex = np.floor(world / GRASS_TILE * size).astype(np.int64) % size
            colour[hit] = self._grass[tex[:, 1], tex[:, 0]] * self._shade
            depth[hr, hc] = hz
        depth[rows[~hit], cols[~hit]] = np.inf
        rgb[rows, cols] = np.clip(colour, 0, 255).astype(np.uint8)
