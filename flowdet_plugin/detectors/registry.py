"""Open a detector by name or file: 'tiny' / 'complex' (shipped weights), a ``.safetensors`` file
of ours, or a ``.onnx`` model with its ``.layout.json`` declaration."""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.detectors.model import GridModel, Numerics, load_detector


def open_detector(name_or_path: str | Path, device: str | None = None, *, numerics: Numerics = "exact") -> GridModel:
    """A detector by name or file; ``numerics`` (exact / native) as in ``TorchDetector`` (ONNX: float32)."""
    if Path(str(name_or_path)).suffix == ".onnx":
        from flowdet_plugin.detectors.onnx_adapter import OnnxDetector

        return OnnxDetector(Path(name_or_path))
    return load_detector(name_or_path, device, numerics=numerics)
