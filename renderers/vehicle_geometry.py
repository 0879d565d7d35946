"""Car-like vehicle geometry, shared by the pybullet bodies and the ground-truth projection.

A vehicle is a set of convex parts (boxes and wheel cylinders) in the vehicle frame (x forward,
y left, z up, origin at the centre of the footprint on the ground). Because the renderer draws
exactly these parts, the union of their projections *is* the vehicle's silhouette.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

WHEEL_SEGMENTS = 16  # polygon approximation of a wheel rim for projection
GLASS = (0.10, 0.12, 0.16)
TYRE = (0.05, 0.05, 0.05)
CARGO = (0.86, 0.86, 0.84)


@dataclass(frozen=True, kw_only=True)
class Part:
    """A convex part: ``kind`` 'box' (half extents) or 'wheel' (radius, half width along y).

    ``role`` picks its colour: 'paint' (the vehicle's colour), 'glass', 'tyre' or 'cargo'.
    """

    kind: str
    center: tuple[float, float, float]
    half: tuple[float, float, float]
    role: str

    def vertices(self) -> np.ndarray:
        """Vertices of the part (vehicle frame) [m], Nx3."""
        cx, cy, cz = self.center
        if self.kind == "box":
            hx, hy, hz = self.half
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
            return corners * (hx, hy, hz) + (cx, cy, cz)
        radius, half_width = self.half[0], self.half[1]
        a = np.linspace(0, 2 * np.pi, WHEEL_SEGMENTS, endpoint=False)
        ring = np.column_stack([radius * np.cos(a), np.zeros_like(a), radius * np.sin(a)])
        return np.concatenate([ring + (cx, cy - half_width, cz), ring + (cx, cy + half_width, cz)])

    def triangles(self) -> np.ndarray:
        """Triangles (Mx3 vertex indices into ``vertices()``), wound counter-clockwise outwards."""
        if self.kind == "box":
            # corner index = 4 * ix + 2 * iy + iz; each face's corners in cyclic order
            quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        else:
            n = WHEEL_SEGMENTS
            quads = [(i, (i + 1) % n, n + (i + 1) % n, n + i) for i in range(n)]
        tris = [(q[0], q[k], q[k + 1]) for q in quads for k in range(1, len(q) - 1)]
        if self.kind == "wheel":
            n = WHEEL_SEGMENTS
            tris += [(0, k + 1, k) for k in range(1, n - 1)] + [(n, n + k, n + k + 1) for k in range(1, n - 1)]
        tris = np.array(tris)
        verts = self.vertices()
        a, b, c = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        inward = np.einsum("ij,ij->i", np.cross(b - a, c - a), (a + b + c) / 3 - np.array(self.center)) < 0
        tris[inward] = tris[inward][:, ::-1]
        return tris


def role_meshes(
    category: str, length: float, width: float, *, height: float
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per colour role: (vertices Nx3, triangles Mx3) of all parts with that role, vehicle frame [m]."""
    meshes: dict[str, tuple[list, list]] = {}
    for part in vehicle_parts(category, length, width, height=height):
        verts, tris = meshes.setdefault(part.role, ([], []))
        offset = sum(len(v) for v in verts)
        verts.append(part.vertices())
        tris.append(part.triangles() + offset)
    return {role: (np.concatenate(v), np.concatenate(t)) for role, (v, t) in meshes.items()}


def _wheels(xs, width: float, radius: float) -> list[Part]:
    half_w = 0.13
    y = width / 2 - half_w - 0.02
    return [
        Part(kind="wheel", center=(x, side * y, radius), half=(radius, half_w, radius), role="tyre")
        for x in xs
        for side in (-1, 1)
    ]


@lru_cache(maxsize=None)
def vehicle_parts(category: str, length: float, width: float, *, height: float) -> tuple[Part, ...]:
    """Parts for a vehicle of ``category`` with outer size ``length x width x height`` [m]."""
    L, W, H = length, width, height
    if category == "car":
        r = 0.33
        body_top = 0.55 * H
        body = Part(
            kind="box",
            center=(0.0, 0.0, (r * 0.6 + body_top) / 2),
            half=(L / 2, W / 2, (body_top - r * 0.6) / 2),
            role="paint",
        )
        cabin_len = 0.52 * L
        cabin = Part(
            kind="box",
            center=(-0.06 * L, 0.0, (body_top + H) / 2),
            half=(cabin_len / 2, 0.42 * W, (H - body_top) / 2),
            role="glass",
        )
        return (body, cabin, *_wheels((0.32 * L, -0.32 * L), W, r))
    if category == "truck":
        r = 0.5
        cab_len = 2.3
        cab_x = L / 2 - cab_len / 2
        cab_top = 0.8 * H
        cab = Part(
            kind="box",
            center=(cab_x, 0.0, (r + cab_top) / 2),
            half=(cab_len / 2, W / 2 - 0.05, (cab_top - r) / 2),
            role="paint",
        )
        screen = Part(
            kind="box",
            center=(L / 2 - 0.35, 0.0, 0.75 * cab_top),
            half=(0.35, W / 2 - 0.1, 0.2 * cab_top),
            role="glass",
        )
        cargo_len = L - cab_len - 0.2
        cargo = Part(
            kind="box",
            center=(-L / 2 + cargo_len / 2, 0.0, (1.2 * r + H) / 2),
            half=(cargo_len / 2, W / 2, (H - 1.2 * r) / 2),
            role="cargo",
        )
        axles = (L / 2 - 1.3, -L / 2 + 1.5, -L / 2 + 2.8) if L > 10 else (L / 2 - 1.3, -L / 2 + 1.6)
        return (cab, screen, cargo, *_wheels(axles, W, r))
    if category == "bus":
        r = 0.5
        body = Part(
            kind="box",
            center=(0.0, 0.0, (0.8 * r + H) / 2),
            half=(L / 2, W / 2 - 0.03, (H - 0.8 * r) / 2),
            role="paint",
        )
        band = Part(kind="box", center=(0.0, 0.0, 0.7 * H), half=(L / 2 - 0.3, W / 2, 0.14 * H), role="glass")
        return (body, band, *_wheels((L / 2 - 2.6, -L / 2 + 3.0), W, r))
    raise ValueError(f"unknown vehicle category {category!r} (expected car, truck or bus)")


def part_colour(role: str, paint: tuple[float, float, float]) -> tuple[float, float, float]:
    """RGB colour of a vehicle part by its role: the vehicle's ``paint``, or the fixed glass, tyre or cargo colour."""
    return {"paint": paint, "glass": GLASS, "tyre": TYRE, "cargo": CARGO}[role]
