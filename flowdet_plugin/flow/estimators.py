"""OpenCV DIS (ultrafast / fast / medium), Farneback, and the renderer's exact flow as an oracle."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import cv2
import numpy as np

from flowdet_plugin.types import Frame


class FlowEstimator(Protocol):
    name: str

    def __call__(self, previous: Frame, current: Frame) -> np.ndarray:
        """Forward flow previous -> current, HxWx2 float32 [px]."""


def _gray(frame: Frame) -> np.ndarray:
    return cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2GRAY)


class DisFlow:
    """OpenCV's Dense Inverse Search at one of its presets."""

    PRESETS = {"ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST, "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST, "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}

    def __init__(self, preset: str) -> None:
        if preset not in self.PRESETS:
            raise ValueError(f"DIS preset: expected one of {sorted(self.PRESETS)}, got {preset!r}")
        self.name = f"dis_{preset}"
        self._dis = cv2.DISOpticalFlow_create(self.PRESETS[preset])

    def __call__(self, previous: Frame, current: Frame) -> np.ndarray:
        return self._dis.calc(_gray(previous), _gray(current), None)


class FarnebackFlow:
    """OpenCV's Farneback polynomial-expansion flow (pyramid 0.5 x 3 levels, 15 px window)."""

    name = "farneback"

    def __call__(self, previous: Frame, current: Frame) -> np.ndarray:
        return cv2.calcOpticalFlowFarneback(_gray(previous), _gray(current), None, 0.5, 3, 15, 3, 5, 1.2, 0)


class GroundTruthFlow:
    """The renderer's exact rigid flow of the previous frame (oracle OFEN, an upper bound)."""

    name = "ground_truth"

    def __call__(self, previous: Frame, current: Frame) -> np.ndarray:
        if previous.flow is None:
            raise ValueError("ground_truth flow: the previous frame carries no flow (render the clip with with_flow=True)")
        if current.index != previous.index + 1:
            raise ValueError(f"ground_truth flow: frames {previous.index} and {current.index} are not consecutive")
        return previous.flow


ESTIMATORS: dict[str, Callable[[], FlowEstimator]] = {
    "dis_ultrafast": lambda: DisFlow("ultrafast"),
    "dis_fast": lambda: DisFlow("fast"),
    "dis_medium": lambda: DisFlow("medium"),
    "farneback": FarnebackFlow,
    "ground_truth": GroundTruthFlow,
}


def make_estimator(name: str) -> FlowEstimator:
    if name not in ESTIMATORS:
        raise ValueError(f"flow estimator: unknown {name!r}; choose from {', '.join(ESTIMATORS)}")
    return ESTIMATORS[name]()
