"""Optical flow estimators (OFEN) behind one interface, chosen by name.

Each estimator maps (previous Frame, current Frame) to the forward flow previous -> current,
an HxWx2 float32 array [px] (x, y displacement of each pixel of the previous frame).

- ``estimators``: OpenCV DIS and Farneback, and the renderer's exact flow as an oracle;
- ``errors``: end-point error of an estimate against the renderer's ground truth.
"""

from flowdet_plugin.flow.estimators import ESTIMATORS, FlowEstimator, make_estimator

__all__ = ["ESTIMATORS", "FlowEstimator", "make_estimator"]
