"""Comp3: the paper's REINFORCE policy (Table 6), trained on recorded traces, weights in safetensors.

State (10-d, Table 6): Q[t], a[t-1], b(a[t-1]), b(a_hat[t]), P_hat(a_hat[t]), w1, w2, w_fps, w_p, V,
where a_hat[t] is the action with the highest run-time P_hat (the paper leaves alpha[t] in a
state that must be known before alpha[t] is chosen). Q and V enter as log(1 + x) so that the net
sees them on a unit scale. Network: 10x128 + ReLU, 128x128 + ReLU, 128x2 (+ ReLU, as printed),
softmax; Adam, lr 2e-4; reward r_t = V * P(a[t]) + Q[t] * b(a[t]). Training replays recorded
outcomes (``training/reinforce.py``), so every episode sees the same frames; evaluation is greedy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import load_file, save_file
from torch import nn

from flowdet_plugin.common.tensor_digest import DIGEST_KEY, check_digest, tensor_digest
from flowdet_plugin.selection.config import Action, DppWeights
from flowdet_plugin.selection.estimates import ActionEstimate
from flowdet_plugin.selection.selectors import Choice, Selector

STATE_SIZE, HIDDEN = 10, 128
POLICY_WEIGHTS = Path(__file__).parent / "weights" / "reinforce.safetensors"


class PolicyNet(nn.Module):
    """Table 6's MLP: 10 -> 128 -> 128 -> |A| with ReLU after every layer."""

    def __init__(self, actions: int = 2) -> None:
        super().__init__()
        self.layers = nn.Sequential(
            nn.Linear(STATE_SIZE, HIDDEN),
            nn.ReLU(),
            nn.Linear(HIDDEN, HIDDEN),
            nn.ReLU(),
            nn.Linear(HIDDEN, actions),
            nn.ReLU(),
        )

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        """The per-action outputs for ``state`` (after the last ReLU, before the softmax)."""
        return self.layers(state)

    def flops(self) -> int:
        """Multiply-adds x 2 plus bias adds of one forward pass."""
        return sum(2 * m.in_features * m.out_features + m.out_features for m in self.layers if isinstance(m, nn.Linear))


def state_vector(
    backlog: float, last: int | None, actions: Sequence[Action], *, perf: Sequence[float], weights: DppWeights
) -> np.ndarray:
    """Table 6's 10-d state (see the module docstring for a_hat[t] and the log scaling)."""
    best = int(np.argmax(perf))
    last_service = actions[last].service if last is not None else 0.0
    service = {a.name: a.service for a in actions}
    w_p = max(a.performance_weight for a in actions)
    return np.array(
        [
            math.log1p(backlog),
            -1.0 if last is None else float(last),
            last_service,
            actions[best].service,
            perf[best],
            service.get("hybrid", actions[-1].service),
            service.get("odn", actions[0].service),
            weights.w_fps / 30.0,
            w_p,
            math.log1p(weights.V),
        ],
        np.float32,
    )


class ReinforceSelector(Selector):
    """Greedy action of a trained PolicyNet (``sample=True`` draws from it, for training)."""

    name = "reinforce"

    def __init__(
        self, actions: Sequence[Action], weights: DppWeights, net: PolicyNet, *, sample: bool = False, seed: int = 0
    ) -> None:
        super().__init__(actions, weights)
        if net.layers[-2].out_features != len(self.actions):
            raise ValueError(
                f"reinforce: the policy has {net.layers[-2].out_features} outputs for {len(self.actions)} actions"
            )
        self.net, self.sample = net, sample
        self.generator = torch.Generator().manual_seed(seed)
        self.last: int | None = None
        self.log_probs: list[torch.Tensor] = []

    def reset(self) -> None:
        """Forgets the previous action (``Selector.reset``)."""
        self.last = None

    def choose(self, backlog: float, estimates: Sequence[ActionEstimate]) -> Choice:
        """The policy's action for this backlog, greedy or drawn when ``sample``; the scores are its probabilities
        (``Selector.choose``)."""
        perf, arrivals = self.estimates_of(estimates)
        state = torch.from_numpy(state_vector(backlog, self.last, self.actions, perf=perf, weights=self.weights))
        with torch.set_grad_enabled(self.sample):
            probs = torch.softmax(self.net(state), dim=-1)
        if self.sample:
            index = int(torch.multinomial(probs, 1, generator=self.generator))
            self.log_probs.append(torch.log(probs[index] + 1e-9))
        else:
            index = int(torch.argmax(probs))
        self.last = index
        return Choice(
            index=index,
            performance=tuple(perf),
            arrivals=tuple(arrivals),
            scores=tuple(float(p) for p in probs.detach()),
        )

    @property
    def decision_flops(self) -> int:
        """One forward pass of the policy net (``Selector.decision_flops``)."""
        return self.net.flops()


POLICY_METADATA = "reinforce-policy"  # the "flowdet" metadata entry that marks a policy file flowdet wrote


def save_policy(net: PolicyNet, path: Path, record: dict) -> None:
    """Write ``net`` to ``path`` (an existing folder), marked as flowdet's with ``POLICY_METADATA``."""
    state = {k: v.contiguous() for k, v in net.state_dict().items()}
    save_file(
        state,
        str(path),
        metadata={"flowdet": POLICY_METADATA, "record": str(record), DIGEST_KEY: tensor_digest(state)},
    )


def is_policy_file(path: Path) -> bool:
    """``path`` is a policy file flowdet wrote (its safetensors metadata says so)."""
    try:
        with safe_open(str(path), framework="pt") as f:
            return (f.metadata() or {}).get("flowdet") == POLICY_METADATA
    except (SafetensorError, OSError, ValueError):
        return False


def load_policy(path: Path = POLICY_WEIGHTS, actions: int = 2) -> PolicyNet:
    """The ``actions``-action policy net in the safetensors file ``path`` (digest checked), in eval mode."""
    if not Path(path).exists():
        raise ValueError(f"reinforce: no policy weights at {path} (train one with `flowdet train-policy`)")
    net = PolicyNet(actions)
    try:
        state = load_file(str(path))
        with safe_open(str(path), framework="pt") as f:
            damaged = check_digest(state, f.metadata() or {}, path)
        if damaged:
            raise ValueError(f"reinforce: {damaged}")
        net.load_state_dict(state)
    except (RuntimeError, OSError, SafetensorError) as exc:
        first = str(exc).strip().splitlines()[0].rstrip(":")  # torch lists every tensor that does not fit
        raise ValueError(f"reinforce: {path} does not hold a {actions}-action policy ({first})") from None
    return net.eval()
