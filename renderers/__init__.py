"""Renderer backends, chosen by name from a small registry (``RENDERERS``).

- ``pybullet_renderer``: offscreen pybullet (TinyRenderer on CPU, EGL on GPU); ``quiet_pybullet``:
  pybullet imported without its banner; ``camera``: the ego camera rig;
- ``vehicle_geometry``, ``road_scene``, ``ground_plane``, ``textures``, ``obj_files``: the scene;
  ``sensor_effects``: blur, exposure, noise;
- ``ground_truth``: boxes, visibility, truncation, distance, motion; ``flow``: exact optical flow.
"""

from __future__ import annotations

from collections.abc import Callable

from flowdet_plugin.types import RoadGeometry
from renderers.camera import CameraRig
from renderers.pybullet_renderer import Lighting, PybulletRenderer, RendererUnavailable, RenderOutput

RendererFactory = Callable[[RoadGeometry, CameraRig, Lighting], PybulletRenderer]

RENDERERS: dict[str, RendererFactory] = {
    "tiny": lambda road, rig, lighting: PybulletRenderer(road, rig, lighting, backend="tiny"),
    "egl": lambda road, rig, lighting: PybulletRenderer(road, rig, lighting, backend="egl"),
}


def make_renderer(
    name: str, road: RoadGeometry, rig: CameraRig, *, lighting: Lighting = Lighting()
) -> PybulletRenderer:
    """Build the renderer registered as ``name`` ('tiny' = CPU TinyRenderer, 'egl' = GPU)."""
    if name not in RENDERERS:
        raise RendererUnavailable(f"unknown renderer {name!r}; choose one of: {', '.join(sorted(RENDERERS))}")
    return RENDERERS[name](road, rig, lighting)


__all__ = [
    "CameraRig",
    "Lighting",
    "PybulletRenderer",
    "RENDERERS",
    "RenderOutput",
    "RendererUnavailable",
    "make_renderer",
]
