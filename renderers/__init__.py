"""Renderer backends, chosen by name from a small registry."""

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
