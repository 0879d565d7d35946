"""OpenCV DIS (ultrafast / fast / medium, optionally on downscaled frames), Farneback, and the
renderer's exact flow as an oracle, behind one interface.

``estimator(previous, current)`` is the forward flow previous -> current at the frame's size,
HxWx2 float32 [px]. ``working_flow`` is the same flow at the resolution the estimator works at
(vectors still in frame pixels); Hybrid feeds that to the flow-map processing, which resizes to
the detector grids anyway, and so skips the upsampling.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import cv2
import numpy as np

from flowdet_plugin.types import Frame


def to_frame_size(flow: np.ndarray, frame: Frame) -> np.ndarray:
    """A working-resolution flow [frame px] resampled (bilinear) to the frame's size."""
    h, w = frame.rgb.shape[:2]
    if flow.shape[:2] == (h, w):
        return flow
    return cv2.resize(flow, (w, h), interpolation=cv2.INTER_LINEAR)


class FlowEstimator(ABC):
    """A dense optical-flow estimator: ``estimator(previous, current)`` is the forward flow [px];
    a subclass gives ``working_flow``."""

    name: str

    @abstractmethod
    def working_flow(self, previous: Frame, current: Frame) -> np.ndarray:
        """Forward flow previous -> current at the estimator's resolution, (h, w, 2) float32 [frame px]."""

    def __call__(self, previous: Frame, current: Frame) -> np.ndarray:
        """Forward flow previous -> current at the frame's size, HxWx2 float32 [px]."""
        return to_frame_size(self.working_flow(previous, current), current)


class GrayFrames:
    """Grayscale (optionally downscaled) images of frames, remembering the latest one.

    Consecutive calls (t-1, t) then (t, t+1) convert each frame once.
    """

    def __init__(self, scale: float) -> None:
        self.scale = scale
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # (rgb it came from, gray)

    def __call__(self, frame: Frame) -> np.ndarray:
        if self._last is not None and self._last[0] is frame.rgb:
            return self._last[1]
        gray = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)
        if self.scale != 1.0:
            h, w = gray.shape
            gray = cv2.resize(
                gray, (max(1, round(w * self.scale)), max(1, round(h * self.scale))), interpolation=cv2.INTER_AREA
            )
        self._last = (frame.rgb, gray)
        return gray


class DisFlow(FlowEstimator):
    """OpenCV's Dense Inverse Search at one of its presets, optionally on downscaled frames.

    With ``scale`` < 1 the frames are shrunk (area interpolation) before DIS and the vectors are
    divided by ``scale``, so they stay in frame pixels.
    """

    PRESETS = {
        "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
        "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
        "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
    }

    def __init__(self, preset: str, scale: float = 1.0) -> None:
        if preset not in self.PRESETS:
            raise ValueError(f"DIS preset: expected one of {sorted(self.PRESETS)}, got {preset!r}")
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"DIS scale: expected a factor in (0, 1], got {scale}")
        self.name = f"dis_{preset}" + ("" if scale == 1.0 else f"_x{scale:g}")
        self._gray = GrayFrames(scale)
        self._dis = cv2.DISOpticalFlow_create(self.PRESETS[preset])

    def working_flow(self, previous: Frame, current: Frame) -> np.ndarray:
        """DIS flow at the working scale, vectors rescaled to frame pixels (``FlowEstimator.working_flow``)."""
        flow = self._dis.calc(self._gray(previous), self._gray(current), None)
        h, w = current.rgb.shape[:2]
        if flow.shape[:2] != (h, w):
            flow *= np.array([w / flow.shape[1], h / flow.shape[0]], np.float32)  # vectors in frame pixels
        return flow


class FarnebackFlow(FlowEstimator):
    """OpenCV's Farneback polynomial-expansion flow (pyramid 0.5 x 3 levels, 15 px window)."""

    name = "farneback"

    def __init__(self) -> None:
        self._gray = GrayFrames(1.0)

    def working_flow(self, previous: Frame, current: Frame) -> np.ndarray:
        """Farneback flow at the frame's size (``FlowEstimator.working_flow``)."""
        return cv2.calcOpticalFlowFarneback(self._gray(previous), self._gray(current), None, 0.5, 3, 15, 3, 5, 1.2, 0)


class GroundTruthFlow(FlowEstimator):
    """The renderer's exact rigid flow of the previous frame (oracle OFEN, an upper bound)."""

    name = "ground_truth"

    def working_flow(self, previous: Frame, current: Frame) -> np.ndarray:
        """The previous frame's rendered flow; frames must be consecutive (``FlowEstimator.working_flow``)."""
        if previous.flow is None:
            raise ValueError(
                "ground_truth flow: the previous frame carries no flow (render the clip with with_flow=True)"
            )
        if current.index != previous.index + 1:
            raise ValueError(f"ground_truth flow: frames {previous.index} and {current.index} are not consecutive")
        return previous.flow


ESTIMATORS: dict[str, Callable[[], FlowEstimator]] = {
    "dis_ultrafast": lambda: DisFlow("ultrafast"),
    "dis_ultrafast_x0.5": lambda: DisFlow("ultrafast", 0.5),
    "dis_fast": lambda: DisFlow("fast"),
    "dis_medium": lambda: DisFlow("medium"),
    "farneback": FarnebackFlow,
    "ground_truth": GroundTruthFlow,
}


def make_estimator(name: str) -> FlowEstimator:
    """A fresh flow estimator by name (a key of ``ESTIMATORS``)."""
    if name not in ESTIMATORS:
        raise ValueError(f"flow estimator: unknown {name!r}; choose from {', '.join(ESTIMATORS)}")
    return ESTIMATORS[name]()
