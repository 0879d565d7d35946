"""The offline optimum of selection (docs/design.md §4.2): the most ground-truth score reachable with a compute budget.

Knowing every action's outcome on every frame (a recording, ``replay.record_outcomes``), choose one
action per frame to maximise the summed score subject to the summed cycle time staying within a
budget: a multiple-choice knapsack. Its LP relaxation is solved exactly by the greedy on each
frame's upper convex hull of (cost, score) options, taking the steepest upgrades first; at most one
frame ends up split between two actions, so the bound is tight to within one frame's score gap.
No causal policy can beat it with the same compute.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _hull_upgrades(costs: np.ndarray, scores: np.ndarray) -> tuple[int, list[tuple[float, float, float]]]:
    """The cheapest option's index and the (slope, d_cost, d_score) upgrades along the upper hull."""
    order = np.lexsort((-scores, costs))
    hull = [int(order[0])]
    for i in order[1:]:
        if scores[i] <= scores[hull[-1]]:
            continue  # costs at least as much and scores no more
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            if (scores[b] - scores[a]) * (costs[i] - costs[a]) <= (scores[i] - scores[a]) * (costs[b] - costs[a]):
                hull.pop()  # b lies under the segment a -> i
            else:
                break
        hull.append(int(i))
    ups = []
    for a, b in zip(hull, hull[1:]):
        dc, ds = float(costs[b] - costs[a]), float(scores[b] - scores[a])
        ups.append((ds / dc if dc > 0 else np.inf, dc, ds))
    return hull[0], ups


def offline_optimum(costs: Sequence[Sequence[float]], scores: Sequence[Sequence[float]], budget: float) -> dict:
    """Max sum of scores with sum of costs <= ``budget``, one action per frame (LP relaxation).

    ``costs[i][k]`` and ``scores[i][k]``: action k on frame i (any units; costs >= 0). Returns the
    optimum score, the cost it spends and the fraction of frames upgraded above their cheapest option.
    """
    c, s = np.asarray(costs, float), np.asarray(scores, float)
    if c.shape != s.shape or c.ndim != 2 or c.shape[0] == 0:
        raise ValueError(
            f"offline optimum: costs {c.shape} and scores {s.shape} must be the same non-empty frames x actions"
        )
    total_score, spent, upgrades = 0.0, 0.0, []
    for i in range(c.shape[0]):
        base, ups = _hull_upgrades(c[i], s[i])
        total_score, spent = total_score + s[i, base], spent + c[i, base]
        upgrades += [(slope, dc, ds, i) for slope, dc, ds in ups]
    if spent > budget + 1e-9:
        raise ValueError(f"offline optimum: budget {budget:.4g} is below the cheapest schedule's cost {spent:.4g}")
    upgraded = set()
    for slope, dc, ds, i in sorted(upgrades, key=lambda u: -u[0]):
        if slope <= 0:
            break
        room = budget - spent
        if room <= 0:
            break
        take = min(1.0, room / dc) if dc > 0 else 1.0
        total_score, spent = total_score + take * ds, spent + take * dc
        upgraded.add(i)
    return {
        "score": round(total_score, 4),
        "cost": round(spent, 6),
        "upgraded_fraction": round(len(upgraded) / c.shape[0], 4),
    }
