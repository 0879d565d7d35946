"""Procedural textures: coarse on purpose (TinyRenderer has no filtering; fine detail aliases)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

ASPHALT_TILE = 4.0  # [m] world size of one asphalt texture tile
GRASS_TILE = 8.0  # [m]


def _blobs(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth, tileable noise in [-1, 1]: ``cells`` x ``cells`` random values, upsampled."""
    coarse = rng.uniform(-1.0, 1.0, (cells, cells)).astype(np.float32)
    tiled = np.tile(coarse, (3, 3))
    big = cv2.resize(tiled, (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    return np.clip(big[size : 2 * size, size : 2 * size], -1.0, 1.0)


def asphalt_texture(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """Grey asphalt with mottling at ~25-50 cm scale (trackable by optical flow), RGB uint8."""
    value = 92 + 26 * _blobs(rng, size, 16) + 12 * _blobs(rng, size, 8)
    return np.repeat(np.clip(value, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def grass_texture(rng: np.random.Generator, size: int = 128) -> np.ndarray:
    """Green verge with patches, RGB uint8."""
    n = 0.6 * _blobs(rng, size, 8) + 0.4 * _blobs(rng, size, 16)
    rgb = np.stack([70 + 22 * n, 112 + 30 * n, 52 + 14 * n], axis=-1)
    return np.clip(rgb, 0, 255).astype(np.uint8)


def scene_textures() -> dict[str, np.ndarray]:
    """The scene's textures (RGB uint8), deterministic."""
    rng = np.random.default_rng(7)
    return {"asphalt": asphalt_texture(rng), "grass": grass_texture(rng)}


def write_texture(folder: Path, name: str, image: np.ndarray) -> Path:
    """Write ``image`` as ``folder/name.png`` (pybullet loads textures from files)."""
    path = folder / f"{name}.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return path


def sky_image(width: int, height: int, fy: float, *, cy: float, pitch_deg: float) -> np.ndarray:
    """Sky gradient (haze at the horizon to blue overhead) for each image row, HxWx3 uint8."""
    rows = np.arange(height) + 0.5
    elevation = np.degrees(np.arctan((cy - rows) / fy)) + pitch_deg  # [deg] above the horizon
    w = np.clip(elevation / 25.0, 0.0, 1.0)[:, None]
    haze, zenith = np.array([206.0, 214.0, 222.0]), np.array([96.0, 140.0, 200.0])
    colours = (1 - w) * haze + w * zenith
    return np.repeat(colours[:, None, :], width, axis=1).astype(np.uint8)
