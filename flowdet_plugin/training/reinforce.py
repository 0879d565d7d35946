"""Training of the REINFORCE baseline (Comp3, Table 6) on replays of recorded outcomes.

Reward r_t = V * P(a[t]) + Q[t] * b(a[t]); return-to-go normalised per episode; Adam, lr 2e-4;
every episode replays the same recorded frames (``replay.py``) with actions sampled from the policy.
"""

from __future__ import annotations

import numpy as np
import torch

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.reinforce import PolicyNet, ReinforceSelector
from flowdet_plugin.selection.replay import FrameOutcomes, replay


def train_policy(
    recorded: list[FrameOutcomes],
    config: SelectionConfig,
    profile: LatencyProfile,
    *,
    episodes: int = 150,
    seed: int = 0,
    queue_capacity: float | None = 300.0,
) -> tuple[PolicyNet, list[float]]:
    """REINFORCE on replays of ``recorded``; the net and the return of each episode."""
    torch.manual_seed(seed)
    net = PolicyNet(len(config.actions))
    optimiser = torch.optim.Adam(net.parameters(), lr=2e-4)
    returns = []
    actions = {a.name: a for a in config.actions}
    for episode in range(episodes):
        selector = ReinforceSelector(config.actions, config.weights, net, sample=True, seed=seed * 100003 + episode)
        _, steps = replay(recorded, config, selector, profile=profile, queue_capacity=queue_capacity)
        rewards = [
            config.weights.V * actions[d.action].performance_weight * len(dets)
            + d.backlog_before * actions[d.action].service
            for d, dets in steps
        ]  # Table 6's reward
        g = np.cumsum(np.asarray(rewards, np.float64)[::-1])[::-1].copy()  # return-to-go
        g = (g - g.mean()) / (g.std() + 1e-8)
        loss = -(torch.stack(selector.log_probs) * torch.from_numpy(g).float()).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        returns.append(float(np.sum(rewards)))
    return net.eval(), returns
