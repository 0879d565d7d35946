"""Camera sensor effects applied to a rendered image: motion blur, exposure, noise.

Ground truth (boxes, depth, flow) is computed on the clean geometry and is not affected. The noise is
independent per pixel, channel and frame: each value is one of ``NOISE_LEVELS`` equally likely Gaussian
quantiles (the inverse CDF at (i + 0.5) / NOISE_LEVELS, so |z| <= 4.3), picked by a uniform 16-bit draw, a
third of the cost of a Gaussian draw per value.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
from scipy.special import ndtri

NOISE_LEVELS = 65536  # Gaussian quantiles a noise value is drawn from (one uniform uint16 each)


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
        if self.blur_shutter > 0.0 and backward_flow is not None:
            image = self._blur(rgb, backward_flow)
        else:
            image = rgb.astype(np.float32)
        gain = self.exposure_gain(t)
        if gain != 1.0:
            image *= gain
        if self.noise_sigma > 0.0:
            image += self._noise_levels[rng.integers(0, NOISE_LEVELS, image.shape, dtype=np.uint16)]
        image += 0.5
        np.clip(image, 0, 255, out=image)
        return image.astype(np.uint8)

    @cached_property
    def _noise_levels(self) -> np.ndarray:
        """The ``NOISE_LEVELS`` Gaussian quantiles times ``noise_sigma`` [8-bit levels], float32."""
        quantiles = ndtri((np.arange(NOISE_LEVELS, dtype=np.float64) + 0.5) / NOISE_LEVELS)
        return (quantiles * self.noise_sigma).astype(np.float32)

    def _blur(self, rgb: np.ndarray, backward_flow: np.ndarray) -> np.ndarray:
        """Mean of ``blur_samples`` samples of the uint8 ``rgb`` along each pixel's motion, float32; the sample at
        offset 0 is the image itself. Each sample is OpenCV's fixed-point bilinear remap of 8-bit pixels at
        positions rounded to 1/32 px (``convertMaps``: an exact scaling, then one rounding to even): integer
        arithmetic, the same bytes with any vector unit (a remap of float pixels, or from float maps, is not)."""
        flow = np.nan_to_num(backward_flow, nan=0.0)
        h, w = rgb.shape[:2]
        gx = np.arange(w, dtype=np.float32)[None, :]
        gy = np.arange(h, dtype=np.float32)[:, None]
        fx, fy = np.ascontiguousarray(flow[..., 0]), np.ascontiguousarray(flow[..., 1])
        acc = rgb.astype(np.uint16)
        for s in np.linspace(0.0, self.blur_shutter, self.blur_samples, dtype=np.float32)[1:]:
            positions, fractions = cv2.convertMaps(gx + s * fx, gy + s * fy, cv2.CV_16SC2)  # rounded to 1/32 px
            acc += cv2.remap(rgb, positions, fractions, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return acc.astype(np.float32) / np.float32(self.blur_samples)
