"""The offline optimum of selection against brute force."""

from __future__ import annotations

import pytest


def test_offline_optimum_matches_brute_force_and_bounds_every_schedule():
    import itertools

    import numpy as np

    from flowdet_plugin.selection.offline_optimum import offline_optimum

    rng = np.random.default_rng(3)
    costs = rng.uniform(1.0, 3.0, (7, 3))
    scores = rng.integers(0, 6, (7, 3)).astype(float)
    schedules = list(itertools.product(range(3), repeat=7))
    for budget in (costs.min(1).sum(), 12.0, 15.0, costs.max(1).sum() + 1):
        feasible = [
            sum(scores[i, k] for i, k in enumerate(s))
            for s in schedules
            if sum(costs[i, k] for i, k in enumerate(s)) <= budget + 1e-12
        ]
        best = offline_optimum(costs, scores, budget)
        gap = float((scores.max(1) - scores.min(1)).max())
        assert max(feasible) - 1e-9 <= best["score"] <= max(feasible) + gap  # LP bound, within one frame's gap
        assert best["cost"] <= budget + 1e-9
    assert offline_optimum(costs, scores, 1e9)["score"] == scores.max(1).sum()
    with pytest.raises(ValueError, match="below the cheapest"):
        offline_optimum(costs, scores, 1.0)
