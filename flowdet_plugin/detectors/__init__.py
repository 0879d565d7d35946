"""ODN: dense-grid detectors trained on flowdet's own renders (``tiny``, ``complex``), their decoding
(scalar or per-cell thresholds + class-aware NMS) and the ONNX adapter for a user's own model.

    from flowdet_plugin.detectors import open_detector
    det = open_detector("tiny")            # shipped weights; or a .safetensors / .onnx path
    grids = det.dense(frame.rgb)           # every cell's candidates, before any threshold
    dets = det.decode(grids, 0.5)          # or one (rows, cols) threshold map per grid
"""

from flowdet_plugin.detectors.registry import open_detector

__all__ = ["open_detector"]
