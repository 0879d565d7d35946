"""Wavefront OBJ files for pybullet meshes.

pybullet's EGL plugin cannot draw meshes passed as in-memory vertices (it looks for a mesh file
and crashes), and draws multi-shape bodies in one colour; so both backends load every mesh from an
OBJ file, one colour per body.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_obj(path: Path, vertices: np.ndarray, triangles: np.ndarray, *, uvs: np.ndarray | None = None) -> Path:
    """Write triangles (Mx3 indices, counter-clockwise seen from outside) with flat face normals
    and optional per-vertex UVs."""
    tris = np.asarray(triangles).reshape(-1, 3)
    a, b, c = vertices[tris[:, 0]], vertices[tris[:, 1]], vertices[tris[:, 2]]
    normals = np.cross(b - a, c - a)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    # Python floats and ints (.tolist()) format as numpy's do, ~5x faster
    lines = [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in np.asarray(vertices).tolist()]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in normals.tolist()]
    if uvs is not None:
        lines += [f"vt {u:.5f} {v:.5f}" for u, v in np.asarray(uvs).tolist()]
        lines += [
            f"f {i + 1}/{i + 1}/{n} {j + 1}/{j + 1}/{n} {k + 1}/{k + 1}/{n}"
            for n, (i, j, k) in enumerate(tris.tolist(), start=1)
        ]
    else:
        lines += [f"f {i + 1}//{n} {j + 1}//{n} {k + 1}//{n}" for n, (i, j, k) in enumerate(tris.tolist(), start=1)]
    path.write_text("\n".join(lines) + "\n", encoding="ascii")
    return path
