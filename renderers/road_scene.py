"""Static scene meshes: textured asphalt from the lane strips and the lane markings."""

from __future__ import annotations

import numpy as np

from flowdet_plugin.types import LaneLine, RoadGeometry
from renderers.textures import ASPHALT_TILE

MAX_MESH_VERTICES = 4000  # vertices per pybullet mesh body
LINE_WIDTH = 0.15  # [m]
DASH_ON, DASH_OFF = 3.0, 9.0  # [m] dashed line pattern
MARKING_Z, ROAD_Z = 0.03, 0.0  # [m]


class MeshBuilder:
    """Accumulates triangle strips at height ``z`` [m] into meshes of at most MAX_MESH_VERTICES.

    UVs are planar world coordinates divided by ``uv_scale`` [m] so textures tile (docs/design.md §3).
    """

    def __init__(self, z: float, uv_scale: float | None) -> None:
        self.z = z
        self.uv_scale = uv_scale
        self.meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._strips: list[np.ndarray] = []
        self._count = 0

    def add_strip(self, left: np.ndarray, right: np.ndarray) -> None:
        """Quads between two Nx2 polylines sampled at matching stations (left of travel first)."""
        step = MAX_MESH_VERTICES // 2 - 1
        for start in range(0, len(left) - 1, step):
            pairs = np.stack([left[start : start + step + 1], right[start : start + step + 1]], axis=1)
            if self._count + 2 * len(pairs) > MAX_MESH_VERTICES:
                self.flush()
            self._strips.append(pairs.reshape(-1, 2))
            self._count += 2 * len(pairs)

    def flush(self) -> None:
        """Turns the strips gathered so far into one mesh (vertices, triangle indices, UVs) appended to ``meshes``."""
        if not self._strips:
            return
        indices, base = [], 0
        for strip in self._strips:
            for i in range(len(strip) // 2 - 1):
                a, b, c, d = base + 2 * i, base + 2 * i + 1, base + 2 * i + 2, base + 2 * i + 3
                indices += [a, b, c, b, d, c]  # counter-clockwise seen from above
            base += len(strip)
        xy = np.concatenate(self._strips)
        xyz = np.column_stack([xy, np.full(len(xy), self.z)])
        uvs = xy / self.uv_scale if self.uv_scale else np.zeros_like(xy)
        self.meshes.append((xyz, np.asarray(indices, dtype=np.int64), uvs))
        self._strips, self._count = [], 0


def _offset(points: np.ndarray, distance: float) -> np.ndarray:
    """Polyline shifted ``distance`` [m] to its left."""
    d = np.gradient(points, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    normal = np.column_stack([-d[:, 1], d[:, 0]])
    return points + distance * normal


def _resample(points: np.ndarray, stations: np.ndarray) -> np.ndarray:
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return np.column_stack([np.interp(stations, s, points[:, 0]), np.interp(stations, s, points[:, 1])])


def _line_pieces(line: LaneLine) -> list[np.ndarray]:
    """Polyline pieces to paint: the whole line (already sampled at lane stations), or one piece per dash."""
    if not line.dashed:
        return [line.points]
    total = float(np.linalg.norm(np.diff(line.points, axis=0), axis=1).sum())
    pieces = []
    for start in np.arange(0.0, total - DASH_ON, DASH_ON + DASH_OFF):
        pieces.append(_resample(line.points, np.linspace(start, start + DASH_ON, 3)))
    return pieces


def road_meshes(geometry: RoadGeometry) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Asphalt meshes of the lane strips, with tiling UVs."""
    builder = MeshBuilder(ROAD_Z, ASPHALT_TILE)
    for left, right in geometry.lane_strips:
        builder.add_strip(left, right)
    builder.flush()
    return builder.meshes


def marking_meshes(geometry: RoadGeometry) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Meshes of the lane markings, ``LINE_WIDTH`` wide, solid or dashed, just above the road."""
    builder = MeshBuilder(MARKING_Z, None)
    for line in geometry.lines:
        for piece in _line_pieces(line):
            builder.add_strip(_offset(piece, LINE_WIDTH / 2), _offset(piece, -LINE_WIDTH / 2))
    builder.flush()
    return builder.meshes
