"""Open a detector by name or file: 'tiny' / 'complex' (shipped weights), a ``.safetensors`` file
of ours, or a user's detector (``user.py``): a ``.onnx`` model with its ``.layout.json`` declaration, or a
Python class (``FILE.py:Class``, ``package.module:Class``)."""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.detectors.model import GridModel, Numerics, load_detector
from flowdet_plugin.detectors.user import is_detector_ref, open_user_detector, parse_detector_ref


def open_detector(name_or_path: str | Path, device: str | None = None, *, numerics: Numerics = "exact") -> GridModel:
    """A detector by name or file; ``numerics`` (exact / native) as in ``TorchDetector`` (a user's detector computes
    as it was written: ONNX in float32)."""
    if is_detector_ref(str(name_or_path)):
        return open_user_detector(parse_detector_ref(str(name_or_path)), device)
    return load_detector(name_or_path, device, numerics=numerics)
