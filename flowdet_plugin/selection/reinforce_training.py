"""Training of the REINFORCE baseline (Comp3, Table 6) on replays of recorded outcomes.

Reward r_t = V * P(a[t]) + Q[t] * b(a[t]); return-to-go normalised per episode; Adam, lr 2e-4;
every episode replays the same recorded frames (``replay.py``) with actions sampled from the policy.
"""

from __future__ import annotations

import numpy as np
import torch

from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.loop import SelectionLoop
from flowdet_plugin.selection.reinforce import PolicyNet, ReinforceSelector
from flowdet_plugin.selection.replay import FrameOutcomes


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
    for episode in range(episodes):
        selector = ReinforceSelector(config.actions, config.weights, net, sample=True, seed=seed * 100003 + episode)
        loop = SelectionLoop(config, selector, "model", profile=profile, queue_capacity=queue_capacity)
        rewards = []
        for f in recorded:
            backlog = loop.scheduler.backlog
            choice = loop.decide(f.t)
            dets, candidates, used_flow = f.outcomes[choice.index]
            loop.charge(
                choice,
                f.t,
                f.index,
                candidates=candidates,
                detections=len(dets),
                used_flow=used_flow,
                wall_s=None,
                boxes=dets.boxes,
            )
            action = config.actions[choice.index]
            rewards.append(
                config.weights.V * action.performance_weight * len(dets) + backlog * action.service
            )  # Table 6's reward
        g = np.cumsum(np.asarray(rewards, np.float64)[::-1])[::-1].copy()  # return-to-go
        g = (g - g.mean()) / (g.std() + 1e-8)
        loss = -(torch.stack(selector.log_probs) * torch.from_numpy(g).float()).sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        returns.append(float(np.sum(rewards)))
    return net.eval(), returns
