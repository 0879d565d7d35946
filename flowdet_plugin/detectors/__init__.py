"""ODN: dense-grid detectors trained on flowdet's own renders (``tiny``, ``complex``), their decoding
(scalar or per-cell thresholds + class-aware NMS) and the adapters for a user's own model (ONNX, Python).

    from flowdet_plugin.detectors import open_detector
    det = open_detector("tiny")            # shipped weights; a .safetensors / .onnx path; "det.py:Class"
    grids = det.dense(frame.rgb)           # every cell's candidates, before any threshold
    dets = det.decode(grids, 0.5)          # or one (rows, cols) threshold map per grid

- ``registry``: ``open_detector`` by name or file; ``model``: image in, grids or Detections out;
- ``integer``: the integer network of exact numerics (every sum exact in float32: the same bytes on any CPU);
- ``architectures``: the two registered designs; ``network``: their torch networks; ``weights``:
  safetensors with architecture, layout and training record;
- ``layout``: the declared output layout; ``dense``: decoding (threshold, then NMS);
- ``onnx_adapter``: any ONNX model with a declared dense-grid layout; ``python_adapter``: a user's Python
  class and its contract;
- ``user``: a user's detector named by one string (``.onnx`` or ``FILE.py:Class``): parsed, digested, opened.
"""

from flowdet_plugin.detectors.registry import open_detector

__all__ = ["open_detector"]
