"""Camera sensor effects applied to a rendered image: motion blur, exposure, noise.

Ground truth (boxes, depth, flow) is computed on the clean geometry and is not affected.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, kw_only=True)
class SensorEffects:
    """``noise_sigma`` [8-bit levels]; motion blur over ``blur_shutter`` of the frame interval,
    sampled ``blur_samples`` times along each pixel's image motion; exposure gain
    ``base * (1 + amplitude * sin(2 pi t / period))`` with ``period`` [s]."""

    noise_sigma: float = 0.0
    blur_shutter: float = 0.0
    blur_samples: int = 5
    exposure_base: float = 1.0
    exposure_amplitude: float = 0.0
    exposure_period: float = 10.0

    @property
    def needs_motion(self) -> bool:
        """Whether ``apply`` needs the backward flow (motion blur is on)."""
        return self.blur_shutter > 0.0

    def exposure_gain(self, t: float) -> float:
        """The exposure gain at time ``t`` [s]."""
        return self.exposure_base * (1.0 + self.exposure_amplitude * np.sin(2 * np.pi * t / self.exposure_period))

    def apply(
        self, rgb: np.ndarray, t: float, rng: np.random.Generator, *, backward_flow: np.ndarray | None = None
    ) -> np.ndarray:
        """Return the image as the sensor records it at time ``t`` [s].

        ``backward_flow`` (HxWx2 [px], this frame -> previous frame) drives motion blur: each pixel
        averages the image along the path its scene point travelled during the exposure.
        """
        image = rgb.astype(np.float32)
        if self.blur_shutter > 0.0 and backward_flow is not None:
            image = self._blur(image, backward_flow)
        gain = self.exposure_gain(t)
        if gain != 1.0:
            image *= gain
        if self.noise_sigma > 0.0:
            # the draws of rng.normal(0, sigma) (0 + sigma z), rounded to float32 as before, without a float64 copy
            noise = np.empty(image.shape, dtype=np.float32)
            np.multiply(rng.standard_normal(image.shape), self.noise_sigma, out=noise, casting="same_kind")
            image += noise
        image += 0.5
        np.clip(image, 0, 255, out=image)
        return image.astype(np.uint8)

    def _blur(self, image: np.ndarray, backward_flow: np.ndarray) -> np.ndarray:
        """Mean of ``blur_samples`` samples along each pixel's motion; the sample at offset 0 is the image itself
        (a remap at integer coordinates returns each pixel unchanged, so it is not redone)."""
        flow = np.nan_to_num(backward_flow, nan=0.0)
        h, w = image.shape[:2]
        gx = np.arange(w, dtype=np.float32)[None, :]
        gy = np.arange(h, dtype=np.float32)[:, None]
        acc = np.zeros_like(image)
        for s in np.linspace(0.0, self.blur_shutter, self.blur_samples, dtype=np.float32):
            if s == 0.0:
                acc += image
                continue
            mx, my = gx + s * flow[..., 0], gy + s * flow[..., 1]
            acc += cv2.remap(image, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return acc / self.blur_samples
