"""Detectors as the perception step sees them: image in, dense grids or Detections out.

``GridModel`` owns what every dense-grid detector shares (preprocessing to the declared input
size, decoding of raw grids, thresholding + NMS); a backend only supplies ``raw_outputs``.
``TorchDetector`` runs our trained networks; the ONNX adapter (``onnx_adapter.py``) runs any model
that declares the same layout.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
from pydantic import ValidationError
from torch import nn

from flowdet_plugin.common.processes import native_threads
from flowdet_plugin.detectors.dense import NMS_IOU, DenseGrid, Thresholds, decode, decode_raw
from flowdet_plugin.detectors.integer import integer_network
from flowdet_plugin.detectors.layout import DenseLayout
from flowdet_plugin.detectors.network import GridDetector
from flowdet_plugin.detectors.weights import WeightsError, load_network
from flowdet_plugin.types import Detections

WEIGHTS_DIR = Path(__file__).parent / "weights"
SHIPPED = ("tiny", "complex")
Numerics = Literal["exact", "native"]
NUMERICS = ("exact", "native")
INFERENCE_THREADS = 1  # torch / OpenCV threads inside every forward pass, whatever the caller's pools hold


def resize_to_input(rgb: np.ndarray, input_size: tuple[int, int]) -> np.ndarray:
    """Resize an HxWx3 uint8 image to the network input (w, h) with area averaging (as at inference)."""
    if (rgb.shape[1], rgb.shape[0]) == tuple(input_size):
        return rgb
    return cv2.resize(rgb, tuple(input_size), interpolation=cv2.INTER_AREA)


class GridModel(ABC):
    """A detector with a dense-grid output of a declared ``layout``."""

    name: str
    layout: DenseLayout

    @abstractmethod
    def raw_outputs(self, batch: np.ndarray) -> list[np.ndarray]:
        """(B, h, w, 3) uint8 RGB at the layout's input size -> raw grids (B, K*(5+C), rows, cols)."""

    def prepare(self, rgb: np.ndarray) -> np.ndarray:
        """An HxWx3 uint8 RGB image resized to the layout's input size (an error for any other array)."""
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise ValueError(f"image: expected an HxWx3 uint8 RGB array, got {rgb.dtype} {rgb.shape}")
        return resize_to_input(rgb, (self.layout.input_width, self.layout.input_height))

    def dense_batch(self, images: Sequence[np.ndarray]) -> list[list[DenseGrid]]:
        """Dense grids of each image (boxes in that image's pixels)."""
        if not len(images):
            return []
        batch = np.stack([self.prepare(im) for im in images])
        raw = self.raw_outputs(batch)
        return [decode_raw([r[i] for r in raw], self.layout, (im.shape[1], im.shape[0])) for i, im in enumerate(images)]

    def dense(self, rgb: np.ndarray) -> list[DenseGrid]:
        """Every candidate of every output grid, before any threshold (the paper's B_{M,N,K})."""
        return self.dense_batch([rgb])[0]

    def decode(self, grids: Sequence[DenseGrid], thresholds: Thresholds = 0.5, nms_iou: float = NMS_IOU) -> Detections:
        """Detections from dense grids at a scalar or per-cell confidence threshold, then NMS at ``nms_iou``."""
        return decode(grids, thresholds, self.layout.class_names, nms_iou=nms_iou)

    def detect(self, rgb: np.ndarray, thresholds: Thresholds = 0.5, nms_iou: float = NMS_IOU) -> Detections:
        """Detections of one image at a scalar or per-cell confidence threshold."""
        return self.decode(self.dense(rgb), thresholds, nms_iou)

    def at_input_size(self, size: tuple[int, int] | None) -> GridModel:
        """This detector reading its input at ``size`` (w, h) [px]: the same weights (the network is fully
        convolutional, anchors stay in input pixels), a finer or coarser view. None: as trained."""
        if size is None or tuple(size) == (self.layout.input_width, self.layout.input_height):
            return self
        w, h = size
        try:
            layout = DenseLayout.model_validate({**self.layout.model_dump(), "input_width": w, "input_height": h})
        except ValidationError as exc:
            raise ValueError(f"input size {w}x{h}: {exc.errors()[0]['msg']}") from None
        resized = copy.copy(self)
        resized.layout, resized.name = layout, f"{self.name}@{w}x{h}"
        return resized


def fuse_batchnorm(net: nn.Module) -> nn.Module:
    """A copy of ``net`` (eval mode) with every Conv2d + BatchNorm2d pair folded into the convolution."""
    fused = copy.deepcopy(net).eval()
    for module in fused.modules():
        if (
            isinstance(module, nn.Sequential)
            and len(module) >= 2
            and isinstance(module[0], nn.Conv2d)
            and isinstance(module[1], nn.BatchNorm2d)
        ):
            module[0] = torch.nn.utils.fusion.fuse_conv_bn_eval(module[0], module[1])
            module[1] = nn.Identity()
    return fused


class TorchDetector(GridModel):
    """One of our trained networks (``GridDetector``), on CPU or CUDA.

    ``numerics``: ``exact`` (the default on the CPU) runs the integer network of ``integer.py``: weights of
    at least 8 bits, inputs quantized to the levels of each layer's calibrated range (``record["integer_ranges"]``),
    every convolution's sum an integer below 2^24 and so exact in float32, the same bytes on any CPU at any
    thread count. ``native`` is the float32 network as deployed: what a latency measurement should time; its
    outputs belong to the CPU and thread count that made them (float32 sums in an order set by both). On CUDA
    the network runs in float32 either way. Every forward pass runs with ``INFERENCE_THREADS`` torch and OpenCV
    threads, restored after. ``net`` is the float32 network (BatchNorm folded) whatever the numerics;
    ``computed`` the module a forward pass runs (the integer network under exact numerics, else ``net``).
    """

    def __init__(
        self,
        net: GridDetector,
        name: str,
        record: dict | None = None,
        *,
        device: str | torch.device = "cpu",
        numerics: Numerics = "exact",
    ) -> None:
        if numerics not in NUMERICS:
            raise ValueError(f"numerics: expected one of {', '.join(NUMERICS)}, got {numerics!r}")
        self.name = name
        self.layout = net.layout
        self.record = record or {}
        self.device = torch.device(device)
        self.numerics: Numerics = "exact" if numerics == "exact" and self.device.type == "cpu" else "native"
        self.net = fuse_batchnorm(net).to(self.device, torch.float32).to(memory_format=torch.channels_last)
        self.computed = self.net
        if self.numerics == "exact":
            if "integer_ranges" not in self.record:
                raise WeightsError(
                    f"{name}: its weights carry no integer ranges, which exact numerics need; add them with "
                    "`flowdet calibrate-detector --model FILE --out FILE2`, or run it with native numerics"
                )
            self.computed = integer_network(self.net, self.record["integer_ranges"], source=name)

    def to_tensor(self, batch: np.ndarray) -> torch.Tensor:
        """A (B, h, w, 3) uint8 batch as a (B, 3, h, w) tensor in [0, 1] on the device, channels-last."""
        x = torch.from_numpy(np.ascontiguousarray(batch)).to(self.device).permute(0, 3, 1, 2).float().div_(255.0)
        return x.contiguous(memory_format=torch.channels_last)

    def raw_outputs(self, batch: np.ndarray) -> list[np.ndarray]:
        """The network's raw grids as float32 arrays (``GridModel.raw_outputs``)."""
        with native_threads(INFERENCE_THREADS), torch.inference_mode():
            return [o.float().cpu().numpy() for o in self.computed(self.to_tensor(batch))]


def weights_path(name_or_path: str | Path) -> Path:
    """Shipped weights for a registered name ('tiny', 'complex'), else the path itself."""
    if str(name_or_path) in SHIPPED:
        return WEIGHTS_DIR / f"{name_or_path}.safetensors"
    return Path(name_or_path)


def default_device() -> str:
    """``cuda`` where torch sees a GPU, else ``cpu``."""
    return "cuda" if torch.cuda.is_available() else "cpu"


def load_detector(
    name_or_path: str | Path, device: str | None = None, *, numerics: Numerics = "exact"
) -> TorchDetector:
    """Load a shipped detector by name or a weights file by path (clear ``WeightsError`` otherwise);
    ``numerics`` as in ``TorchDetector``."""
    path = weights_path(name_or_path)
    if not path.exists() and str(name_or_path) not in SHIPPED and path.suffix != ".safetensors":
        raise WeightsError(f"{name_or_path}: not a shipped detector ({', '.join(SHIPPED)}) nor a weights file")
    net, record = load_network(path)
    name = str(name_or_path) if str(name_or_path) in SHIPPED else path.stem
    return TorchDetector(net, name, record, device=device or default_device(), numerics=numerics)
