"""Training augmentation: random scale/translate onto the network input, horizontal flip, photometric jitter.

The stored image (the camera's size) is warped onto an ``out_size`` canvas (the network input) at
``out_size / image size`` times a random scale, so one image set trains networks of any input size.
The scale range is wide (0.5-1.6): the same weights serve inputs from 320x192 to 800x480, where a
vehicle has 0.5-1.25 times its pixels at 640x384.
Boxes are ``[class, x0, y0, x1, y1]`` and ignore regions ``[x0, y0, x1, y1]`` in pixels.
A box that leaves the image for the most part is dropped; one that becomes smaller than
``MIN_BOX_PX`` becomes an ignore region (the detector is not asked to find it, nor punished for it).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MIN_BOX_PX = 4.0  # smallest box side [px] kept as a target
MIN_KEPT_AREA = 0.4  # fraction of a box that must stay inside the image
FILL = 114  # grey for areas the warp uncovers


@dataclass(frozen=True, kw_only=True)
class AugmentConfig:
    """Augmentation ranges: random ``scale`` factor (min, max), ``flip`` probability, and the relative jitter of
    brightness, contrast and saturation (each drawn from 1 +/- the value)."""

    scale: tuple[float, float] = (0.5, 1.6)
    flip: float = 0.5
    brightness: float = 0.25
    contrast: float = 0.2
    saturation: float = 0.3


def _affine_boxes(xyxy: np.ndarray, s: float, tx: float, ty: float, flip: bool, w: int) -> np.ndarray:
    out = xyxy * s + np.array([tx, ty, tx, ty])
    if flip:
        out = np.stack([w - out[:, 2], out[:, 1], w - out[:, 0], out[:, 3]], axis=1)
    return out


def augment(
    image: np.ndarray,
    boxes: np.ndarray,
    ignore: np.ndarray,
    *,
    rng: np.random.Generator,
    out_size: tuple[int, int] | None = None,
    cfg: AugmentConfig = AugmentConfig(),
):
    """One random view of (image HxWx3 uint8, boxes Nx5, ignore Mx4) -> the same triple, the view
    ``out_size`` (w, h) [px] (default: the image's size; the aspect ratio must be the image's)."""
    w, h = out_size or (image.shape[1], image.shape[0])
    base = w / image.shape[1]
    if abs(h / image.shape[0] - base) > 0.01:
        raise ValueError(f"out_size {w}x{h} does not keep the image's aspect {image.shape[1]}x{image.shape[0]}")
    s = base * float(np.exp(rng.uniform(np.log(cfg.scale[0]), np.log(cfg.scale[1]))))
    span_x, span_y = w - s * image.shape[1], h - s * image.shape[0]
    tx = rng.uniform(min(0.0, span_x), max(0.0, span_x))
    ty = rng.uniform(min(0.0, span_y), max(0.0, span_y))
    flip = rng.random() < cfg.flip
    m = np.array([[s, 0.0, tx], [0.0, s, ty]])
    if flip:
        m = np.array([[-1.0, 0.0, w], [0.0, 1.0, 0.0]]) @ np.vstack([m, [0.0, 0.0, 1.0]])
    out = cv2.warpAffine(
        image, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=(FILL, FILL, FILL)
    )

    img = out.astype(np.float32)
    gray = img.mean(axis=2, keepdims=True)
    img = gray + (img - gray) * rng.uniform(1 - cfg.saturation, 1 + cfg.saturation)
    img = (img - img.mean()) * rng.uniform(1 - cfg.contrast, 1 + cfg.contrast) + img.mean()
    img = img * rng.uniform(1 - cfg.brightness, 1 + cfg.brightness)
    out = np.clip(img, 0, 255).astype(np.uint8)

    new_ignore = [_affine_boxes(ignore.reshape(-1, 4), s, tx, ty, flip, w)] if len(ignore) else []
    kept = np.zeros((0, 5), np.float32)
    if len(boxes):
        moved = _affine_boxes(boxes[:, 1:5], s, tx, ty, flip, w)
        clipped = np.clip(moved, 0, [w, h, w, h])
        area = (moved[:, 2] - moved[:, 0]) * (moved[:, 3] - moved[:, 1])
        cw, ch = clipped[:, 2] - clipped[:, 0], clipped[:, 3] - clipped[:, 1]
        inside = (cw > 0) & (ch > 0) & (cw * ch >= MIN_KEPT_AREA * area)
        big = (cw >= MIN_BOX_PX) & (ch >= MIN_BOX_PX)
        kept = np.concatenate([boxes[inside & big, :1], clipped[inside & big]], axis=1).astype(np.float32)
        new_ignore.append(clipped[inside & ~big])
    ignore_out = np.concatenate(new_ignore).astype(np.float32) if new_ignore else np.zeros((0, 4), np.float32)
    return out, kept, np.clip(ignore_out, 0, [w, h, w, h]).reshape(-1, 4)
