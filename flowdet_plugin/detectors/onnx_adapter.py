"""Bring your own detector: any ONNX model with a dense-grid output of a declared layout.

The model takes ``(B, 3, h, w)`` float32 RGB scaled by ``pixel_scale`` and returns one output per
grid, ``(B, K * (5 + C), rows, cols)``, in the channel order of ``layout.py``. The declaration is a
JSON file beside the model (``model.onnx`` -> ``model.layout.json``) holding the ``DenseLayout``
fields plus ``pixel_scale`` and, optionally, ``output_names`` (grid order; default: model order).
Our own networks export to exactly this with ``export_onnx``.
"""

from __future__ import annotations

import contextlib
import copy
import json
import logging
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flowdet_plugin.detectors.layout import DenseLayout
from flowdet_plugin.detectors.model import GridModel, TorchDetector


class OnnxDeclaration(BaseModel):
    """What an ONNX detector must declare beside its graph."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    layout: DenseLayout
    pixel_scale: float = Field(1.0 / 255.0, gt=0)
    output_names: tuple[str, ...] | None = None


def declaration_path(model_path: Path) -> Path:
    """The layout declaration beside an ONNX model: ``model.onnx`` -> ``model.layout.json``."""
    return Path(model_path).with_suffix(".layout.json")


def read_declaration(path: Path) -> OnnxDeclaration:
    """The declaration in the JSON file ``path``; a ``ValueError`` names the file and field."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: layout declaration not found (expected beside the .onnx model)")
    try:
        return OnnxDeclaration.model_validate(json.loads(path.read_text()))
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ValueError(f"{path}: {'.'.join(str(p) for p in err['loc'])}: {err['msg']}") from None


class OnnxDetector(GridModel):
    """An ONNX dense-grid detector run by onnxruntime, decoded exactly like our own."""

    def __init__(
        self,
        model_path: Path,
        declaration: OnnxDeclaration | None = None,
        providers: list[str] | None = None,
        *,
        threads: int | None = None,
    ) -> None:
        import onnxruntime as ort

        model_path = Path(model_path)
        if not model_path.is_file():
            raise ValueError(f"{model_path}: ONNX model not found")
        self.declaration = declaration or read_declaration(declaration_path(model_path))
        self.layout = self.declaration.layout
        self.name = f"{model_path.name} (ONNX)"  # never mistaken for the shipped network of that name
        options = ort.SessionOptions()
        if threads:
            options.intra_op_num_threads = threads
        try:
            self.session = ort.InferenceSession(
                str(model_path), options, providers=providers or ort.get_available_providers()
            )
        except Exception as exc:  # onnxruntime raises its own exception types for unreadable graphs
            raise ValueError(f"{model_path}: onnxruntime cannot load it ({exc})") from None
        self.input_name = self.session.get_inputs()[0].name
        names = [o.name for o in self.session.get_outputs()]
        self.output_names = list(self.declaration.output_names or names)
        if (
            len(names) != len(self.layout.grids)
            or len(self.output_names) != len(names)
            or not set(self.output_names) <= set(names)
        ):
            raise ValueError(
                f"{model_path}: outputs {names} do not match the {len(self.layout.grids)} declared grids "
                f"{self.output_names}"
            )

    def at_input_size(self, size: tuple[int, int] | None) -> GridModel:
        """An ONNX graph has the input size it was exported with: only that one."""
        if size is None or tuple(size) == (self.layout.input_width, self.layout.input_height):
            return self
        raise ValueError(
            f"{self.name}: an ONNX model reads only its declared input "
            f"{self.layout.input_width}x{self.layout.input_height}, not {size[0]}x{size[1]}"
        )

    def raw_outputs(self, batch: np.ndarray) -> list[np.ndarray]:
        """The graph's raw grids, each checked against the declared layout's shape (``GridModel.raw_outputs``)."""
        x = np.ascontiguousarray(batch.transpose(0, 3, 1, 2), dtype=np.float32) * np.float32(
            self.declaration.pixel_scale
        )
        outputs = self.session.run(self.output_names, {self.input_name: x})
        for g, out in enumerate(outputs):
            expected = (len(batch), self.layout.channels(g), *self.layout.grid_shape(g))
            if out.shape != expected:
                raise ValueError(
                    f"{self.name}: output {self.output_names[g]} has shape {out.shape}, the declared layout needs "
                    f"{expected}"
                )
        return outputs


WRITER_KEY = "written_by"  # a metadata_props entry of every model export_onnx writes, value "flowdet"


def _mark_as_flowdet(path: Path) -> None:
    import onnx

    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = WRITER_KEY, "flowdet"
    onnx.save(model, str(path))


def is_flowdet_export(path: Path) -> bool:
    """``path`` is an ONNX model that ``export_onnx`` wrote (its metadata says so)."""
    import onnx

    try:
        model = onnx.load(str(path), load_external_data=False)
    except Exception:  # noqa: BLE001  (anything onnx cannot read is not ours)
        return False
    return any(p.key == WRITER_KEY and p.value == "flowdet" for p in model.metadata_props)


TORCH_EXPORT_DEPRECATION = r"`isinstance\(treespec, LeafSpec\)` is deprecated"  # raised inside torch.export


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """torch's exporter without its notes about torchvision (not a dependency) and its own deprecation
    warning from inside ``torch.export``; every other warning still shows."""
    registration = logging.getLogger("torch.onnx._internal.exporter._registration")
    level = registration.level
    registration.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=TORCH_EXPORT_DEPRECATION, category=FutureWarning)
            yield
    finally:
        registration.setLevel(level)


def export_onnx(detector: TorchDetector, path: Path, opset: int = 18) -> Path:
    """Export one of our detectors to ``path`` (+ its ``.layout.json``), marked as flowdet's by a
    ``WRITER_KEY`` metadata entry; returns the model path. The graph is the float32 network as deployed, whatever
    the detector's numerics (a runtime's graph optimisations fold constants into convolutions, so an exported
    integer network would not stay exact)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    layout = detector.layout
    net = copy.deepcopy(detector.net).cpu().float().eval()
    dummy = torch.zeros(1, 3, layout.input_height, layout.input_width)
    names = [f"grid_s{g.stride}" for g in layout.grids]
    with _quiet_exporter():
        torch.onnx.export(
            net,
            (dummy,),
            str(path),
            input_names=["images"],
            output_names=names,
            opset_version=opset,
            dynamic_shapes={"x": {0: torch.export.Dim("batch", min=1, max=64)}},
            dynamo=True,
            external_data=False,
            verbose=False,
        )
    _mark_as_flowdet(path)
    declaration = OnnxDeclaration(layout=layout, pixel_scale=1.0 / 255.0, output_names=tuple(names))
    declaration_path(path).write_text(declaration.model_dump_json(indent=2))
    return path
