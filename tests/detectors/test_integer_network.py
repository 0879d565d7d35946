"""The integer network of exact numerics: its sums are exact in float32 at their largest, whatever the threads."""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torch.nn import functional as F

from flowdet_plugin.detectors.integer import EXACT_INTEGER, IntegerConv2d, IntegerRangeError, integer_network


def _wide_conv(seed: int = 0) -> nn.Conv2d:
    """A 3x3 convolution over 256 channels (2304 products per output): sums far beyond 2^24 unless bounded."""
    torch.manual_seed(seed)
    conv = nn.Conv2d(256, 8, 3, padding=1)
    nn.init.normal_(conv.weight)
    return conv


def _worst_input(layer: IntegerConv2d, input_range: float) -> torch.Tensor:
    """An input whose centre patch saturates every tap with the sign of output channel 0's weight: its sum
    reaches levels * sum |w_q| there, the largest any input can give."""
    x = torch.zeros(1, 256, 5, 5)
    x[0, :, 1:4, 1:4] = torch.sign(layer.weight[0]) * input_range * 2.0  # beyond the range: saturates at L
    return x


def test_an_integer_convolution_is_exact_at_its_largest_sum():
    conv = _wide_conv()
    layer = IntegerConv2d(conv, input_range=3.0)
    bound = layer.weight.abs().sum(dim=(1, 2, 3)).max().item()
    assert layer.levels * bound <= EXACT_INTEGER < (layer.levels + 1) * bound  # the most levels the bound allows
    assert layer.weight_levels >= 127
    x = _worst_input(layer, 3.0)
    q = torch.mul(x, layer.inverse_scale).clamp_(-layer.levels, layer.levels).round_()
    exact = F.conv2d(q.double(), layer.weight.double(), None, 1, 1)  # float64 holds every sum here exactly
    assert exact.abs().max().item() == layer.levels * layer.weight[0].abs().sum().item()
    expected = exact.float().mul_(layer.output_scale).add_(layer.bias)
    for threads in (1, 4):
        torch.set_num_threads(threads)
        assert torch.equal(layer(x), expected), threads
    # the float network it stands for, to within 8-bit weights and the input levels
    assert torch.allclose(layer(x * 0.3), conv(x * 0.3), rtol=0.02, atol=0.05 * conv(x * 0.3).abs().max().item())


def test_unbounded_levels_would_round_the_same_sum():
    """The guard the test above relies on: with the levels the bound forbids, float32 loses the sum."""
    layer = IntegerConv2d(_wide_conv(), input_range=3.0)
    layer.levels *= 64
    x = _worst_input(layer, 3.0)
    q = torch.mul(x, layer.inverse_scale).clamp_(-layer.levels, layer.levels).round_()
    q[0, :, 2, 2] += 1.0  # odd terms: a sum beyond 2^24 float32 cannot hold
    exact = F.conv2d(q.double(), layer.weight.double(), None, 1, 1)
    assert not torch.equal(F.conv2d(q, layer.weight, None, 1, 1).double(), exact)


def test_ranges_that_do_not_fit_the_network_are_refused_by_name():
    net = nn.Sequential(nn.Conv2d(3, 4, 3), nn.LeakyReLU(0.1), nn.Conv2d(4, 2, 1))
    refused = r"my\.safetensors: integer ranges do not fit its layers \(missing \['2'\]"
    with pytest.raises(IntegerRangeError, match=refused):
        integer_network(net, {"0": 1.0}, source="my.safetensors")
    exact = integer_network(net, {"0": 1.0, "2": 4.0})
    assert [type(m).__name__ for m in exact] == ["IntegerConv2d", "LeakyReLU", "IntegerConv2d"]
