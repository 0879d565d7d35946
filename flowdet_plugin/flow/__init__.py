"""Optical flow estimators (OFEN) behind one interface, chosen by name.

Each estimator maps (previous Frame, current Frame) to the forward flow previous -> current,
an HxWx2 float32 array [px] (x, y displacement of each pixel of the previous frame).
"""

from flowdet_plugin.flow.estimators import ESTIMATORS, FlowEstimator, make_estimator

__all__ = ["ESTIMATORS", "FlowEstimator", "make_estimator"]
