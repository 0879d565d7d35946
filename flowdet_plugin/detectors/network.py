"""YOLO-style single-stage detector networks in torch.

Backbone: a stem of stride-2 convolutions, then stages that halve the resolution, each with
``depth`` residual blocks. Neck: a top-down feature pyramid over the stages at the output strides.
Head: one 1x1 convolution per grid producing the raw dense layout of ``layout.py``.
"""

from __future__ import annotations

import math

import torch
from pydantic import BaseModel, ConfigDict, Field, model_validator
from torch import nn
from torch.nn import functional as F

from flowdet_plugin.detectors.layout import BOX_FIELDS, DenseLayout


class ArchSpec(BaseModel):
    """Network shape. ``widths[i]`` channels after the i-th stride-2 step (stride 2**(i+1)),
    ``depths[i]`` residual blocks there, ``neck`` channels of the pyramid."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    widths: tuple[int, ...] = Field(..., min_length=3)
    depths: tuple[int, ...] = Field(..., min_length=3)
    neck: int = Field(..., gt=0)

    @model_validator(mode="after")
    def _check(self) -> ArchSpec:
        if len(self.widths) != len(self.depths):
            raise ValueError("widths and depths must have the same length")
        return self


def conv_bn(c_in: int, c_out: int, k: int = 3, *, stride: int = 1) -> nn.Sequential:
    """Conv2d (``k`` x ``k``, same padding, no bias) + BatchNorm2d + LeakyReLU(0.1)."""
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, k, stride, k // 2, bias=False), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.1, inplace=True)
    )


class Residual(nn.Module):
    """x + conv3x3(conv1x1(x)) with a half-width bottleneck."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.body = nn.Sequential(conv_bn(c, c // 2, 1), conv_bn(c // 2, c, 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` plus the bottleneck's output."""
        return x + self.body(x)


class GridDetector(nn.Module):
    """Backbone + top-down pyramid + per-grid 1x1 heads; ``forward`` returns the raw grids."""

    def __init__(self, arch: ArchSpec, layout: DenseLayout) -> None:
        super().__init__()
        self.arch, self.layout = arch, layout
        strides = [g.stride for g in layout.grids]
        levels = [int(math.log2(s)) - 1 for s in strides]  # stage index producing each stride
        if any(2 ** (lv + 1) != s or not 0 <= lv < len(arch.widths) for lv, s in zip(levels, strides)):
            raise ValueError(f"grid strides {strides} must be powers of two up to {2 ** len(arch.widths)}")
        self.levels = levels
        stages, c_in = [], 3
        for width, depth in zip(arch.widths, arch.depths):
            stages.append(nn.Sequential(conv_bn(c_in, width, 3, stride=2), *(Residual(width) for _ in range(depth))))
            c_in = width
        self.stages = nn.ModuleList(stages)
        self.lateral = nn.ModuleList(conv_bn(arch.widths[lv], arch.neck, 1) for lv in levels)
        self.smooth = nn.ModuleList(conv_bn(arch.neck, arch.neck, 3) for _ in levels)
        self.heads = nn.ModuleList(nn.Conv2d(arch.neck, layout.channels(i), 1) for i in range(len(levels)))
        self._init_head_bias()

    def _init_head_bias(self) -> None:
        """Start objectness near the prior of a vehicle per cell (as YOLOv5 does) for stable early training."""
        c = self.layout.num_classes
        for i, head in enumerate(self.heads):
            bias = head.bias.detach().view(self.layout.grids[i].num_anchors, BOX_FIELDS + c)
            rows, cols = self.layout.grid_shape(i)
            bias[:, 4] = math.log(8.0 / (rows * cols))
            bias[:, BOX_FIELDS:] = math.log(0.6 / (c - 0.99))
            head.bias = nn.Parameter(bias.reshape(-1).clone())

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """``x`` (B, 3, H, W) float in [0, 1] -> one (B, K*(5+C), H/s, W/s) raw tensor per grid."""
        feats = []
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        outs: list[torch.Tensor] = [None] * len(self.levels)  # type: ignore[list-item]
        top = None
        for i in reversed(range(len(self.levels))):
            p = self.lateral[i](feats[self.levels[i]])
            if top is not None:
                p = p + F.interpolate(top, size=p.shape[-2:], mode="nearest")
            top = self.smooth[i](p)
            outs[i] = self.heads[i](top)
        return outs


def count_macs(model: GridDetector) -> int:
    """Multiply-accumulates of one forward pass at the layout's input size (convolutions only)."""
    total = 0

    def hook(module: nn.Conv2d, _inp, out: torch.Tensor) -> None:
        nonlocal total
        k = module.kernel_size[0] * module.kernel_size[1] * module.in_channels // module.groups
        total += k * out.numel() // out.shape[0] * 1

    handles = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    try:
        was_training = model.training
        model.eval()
        with torch.no_grad():
            model(torch.zeros(1, 3, model.layout.input_height, model.layout.input_width))
        model.train(was_training)
    finally:
        for h in handles:
            h.remove()
    return total
