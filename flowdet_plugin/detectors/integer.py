"""The exact numerics of a detector: an integer network whose every sum is exact in float32.

Each convolution reads its input quantized to integers, ``q = round(clamp(x / s, -L, L))`` with the
input scale ``s`` of its calibrated range, and holds its weights as integers, per output channel
``w_q = round(w / s_w)`` with ``|w_q| <= L_w``. The convolution of ``q`` with ``w_q`` is then a sum of
integer products, and every partial sum is bounded by ``L * max_c sum_k |w_q[c, k]|``. ``L`` is the
largest count of levels that keeps this bound below 2^24, where float32 holds every integer exactly;
``L_w`` (at least 127) shares the 24 bits evenly with it, ``L_w^2 * max_c (sum |w| / max |w|) <= 2^24``:
the sum is then the same integer whatever the order of its terms, the vector width, fused multiply-add
or the thread count, so the convolution runs in float32 with any backend (oneDNN, MKL, OpenBLAS) at
float32's speed and gives the same bits on every CPU. Everything else is elementwise (the output
scale ``s * s_w`` and the bias, LeakyReLU, the residual and pyramid additions, nearest up-sampling),
and each of those IEEE operations is rounded once and alike on every CPU.

The ranges (per convolution, the largest input magnitude over a calibration set of training images)
are stored in the weights file (``integer_ranges``, written by ``flowdet calibrate-detector`` and at the end
of ``train-detector``). Inputs beyond a range saturate at ``L`` (the sum stays exact).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable

import torch
from torch import nn
from torch.nn import functional as F

EXACT_INTEGER = 2**24 - 1  # the largest count float32 holds exactly with every smaller one
MIN_WEIGHT_LEVELS = 127  # |w_q| up to at least 127: 8-bit weights per output channel, or more
MAX_LEVELS = 32767  # at most 16-bit activations, however small a layer's weight sum


class IntegerRangeError(ValueError):
    """A network without (or with the wrong) calibrated integer ranges."""


class IntegerConv2d(nn.Module):
    """``conv`` (bias folded in, groups 1) on integer inputs and weights, its sum exact in float32.

    ``input_range``: the largest input magnitude it expects [the input's unit]; beyond it inputs saturate.
    """

    def __init__(self, conv: nn.Conv2d, input_range: float) -> None:
        super().__init__()
        if conv.groups != 1 or not input_range > 0.0:
            raise IntegerRangeError(f"integer convolution: groups {conv.groups}, input range {input_range}")
        w = conv.weight.detach().double().cpu()
        peak = w.abs().amax(dim=(1, 2, 3)).clamp_min(1e-30)
        # weight and input levels alike: L_w * L_w * (sum |w| / max |w|) <= 2^24, at least 8-bit weights
        spread = float((w.abs().sum(dim=(1, 2, 3)) / peak).max())
        self.weight_levels = float(max(MIN_WEIGHT_LEVELS, min(MAX_LEVELS, int((EXACT_INTEGER / spread) ** 0.5))))
        weight_scale = peak / self.weight_levels
        w_q = torch.round(w / weight_scale[:, None, None, None])
        bound = float(w_q.abs().sum(dim=(1, 2, 3)).max())
        self.levels = float(min(MAX_LEVELS, EXACT_INTEGER // max(bound, 1.0)))
        if self.levels < 1:
            raise IntegerRangeError(f"integer convolution: {w[0].numel()} products per output, too many for 2^24")
        scale = input_range / self.levels
        self.inverse_scale = float(torch.tensor(1.0 / scale, dtype=torch.float32))
        bias = conv.bias.detach() if conv.bias is not None else torch.zeros(w.shape[0], dtype=torch.float64)
        self.register_buffer("weight", w_q.float().contiguous(memory_format=torch.channels_last))
        self.register_buffer("output_scale", (weight_scale * scale).float().view(1, -1, 1, 1))
        self.register_buffer("bias", bias.float().cpu().view(1, -1, 1, 1))
        self.stride, self.padding, self.dilation = conv.stride, conv.padding, conv.dilation

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The convolution's float32 output of ``x`` (B, C, H, W) float32."""
        q = torch.mul(x, self.inverse_scale).clamp_(-self.levels, self.levels).round_()
        out = F.conv2d(q, self.weight, None, self.stride, self.padding, self.dilation)
        return out.mul_(self.output_scale).add_(self.bias)


def convolutions(net: nn.Module) -> dict[str, nn.Conv2d]:
    """Every Conv2d of ``net`` by its module name."""
    return {name: m for name, m in net.named_modules() if isinstance(m, nn.Conv2d)}


def input_ranges(net: nn.Module, batches: Iterable[torch.Tensor]) -> dict[str, float]:
    """The largest input magnitude of each convolution of ``net`` (BatchNorm folded, eval mode) over ``batches``
    ((B, 3, h, w) float in [0, 1]), computed in float64 so that it is the same on every CPU."""
    net = copy.deepcopy(net).double().eval()
    ranges: dict[str, float] = {}
    handles = []
    for name, conv in convolutions(net).items():

        def hook(_module, inputs, _output, name=name) -> None:
            ranges[name] = max(ranges.get(name, 0.0), float(inputs[0].abs().max()))

        handles.append(conv.register_forward_hook(hook))
    try:
        with torch.inference_mode():
            for batch in batches:
                net(batch.double())
    finally:
        for h in handles:
            h.remove()
    return {name: float(torch.tensor(v, dtype=torch.float32)) for name, v in ranges.items()}


def integer_network(net: nn.Module, ranges: dict[str, float], *, source: str = "network") -> nn.Module:
    """A copy of ``net`` (BatchNorm folded, eval mode, on the CPU) with every Conv2d an ``IntegerConv2d`` of its
    calibrated range; ``source`` names the network in an error (ranges missing or for other layers)."""
    convs = convolutions(net)
    if set(convs) != set(ranges):
        missing = sorted(set(convs) - set(ranges))
        raise IntegerRangeError(
            f"{source}: integer ranges do not fit its layers (missing {missing[:3]}, extra "
            f"{sorted(set(ranges) - set(convs))[:3]})"
        )
    exact = copy.deepcopy(net).float().cpu().eval()
    for name in convs:
        parent_name, _, child = name.rpartition(".")
        parent = exact.get_submodule(parent_name) if parent_name else exact
        setattr(parent, child, IntegerConv2d(getattr(parent, child), ranges[name]))
    return exact.to(memory_format=torch.channels_last)
