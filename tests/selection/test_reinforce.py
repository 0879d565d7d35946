"""The REINFORCE baseline (Comp3): network, shipped weights, training seeds."""

from __future__ import annotations

import pytest

from flowdet_plugin.selection.config import DppWeights, paper_actions
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.registry import make_selector


def test_reinforce_network_shapes_flops_and_shipped_weights(tmp_path):
    import torch

    from flowdet_plugin.selection.reinforce import PolicyNet, load_policy, save_policy, state_vector

    net = PolicyNet(2)
    shapes = [tuple(p.shape) for name, p in net.named_parameters() if name.endswith("weight")]
    assert shapes == [(128, 10), (128, 128), (2, 128)]  # Table 6: 10x128, 128x128, 128x2
    assert net.flops() == 2 * (10 * 128 + 128 * 128 + 128 * 2) + 128 + 128 + 2  # paper: 35,582
    state = state_vector(12.0, 1, paper_actions(), perf=[5.0, 8.0], weights=DppWeights())
    assert state.shape == (10,) and net(torch.from_numpy(state)).shape == (2,)
    sel = make_selector("reinforce", paper_actions(), DppWeights())  # the shipped policy
    assert (
        sel.choose(0.0, [ActionEstimate(0.067), ActionEstimate(0.133)]).index in (0, 1)
        and sel.decision_flops == net.flops()
    )
    save_policy(net, tmp_path / "p.safetensors", {"test": True})
    reloaded = load_policy(tmp_path / "p.safetensors")
    assert torch.equal(reloaded(torch.from_numpy(state)), net.eval()(torch.from_numpy(state)))
    with pytest.raises(ValueError, match="does not hold a 3-action policy"):
        load_policy(tmp_path / "p.safetensors", actions=3)
    with pytest.raises(ValueError, match="no policy weights"):
        load_policy(tmp_path / "missing.safetensors")
