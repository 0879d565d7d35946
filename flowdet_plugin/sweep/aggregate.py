"""Across seeds: mean and 95% confidence interval of each metric, per configuration and regime.

The interval is Student t's, clipped to the range the metric can take (``metric_range``: recall,
precision, AP, shares and the mean threshold in [0, 1]; queue and switch counts >= 0), so it never
claims values the metric cannot have. A pass or collision rate (one 0/1 outcome per seed) is a
proportion: its interval is Wilson's score interval, which stays in [0, 1] and is not of zero width
when every seed agrees.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

from flowdet_plugin.closedloop.criteria import outcome
from flowdet_plugin.selection.config import default_V
from flowdet_plugin.selection.registry import reads_V

# two-sided 95% Student-t quantiles for 1..30 degrees of freedom (above: the normal 1.96)
_T95 = [
    12.706,
    4.303,
    3.182,
    2.776,
    2.571,
    2.447,
    2.365,
    2.306,
    2.262,
    2.228,
    2.201,
    2.179,
    2.160,
    2.145,
    2.131,
    2.120,
    2.110,
    2.101,
    2.093,
    2.086,
    2.080,
    2.074,
    2.069,
    2.064,
    2.060,
    2.056,
    2.052,
    2.048,
    2.045,
    2.042,
]
GROUP_KEYS = (
    "kind",
    "scenario",
    "policy",
    "actions",
    "scheduler",
    "platform",
    "V",
    "platform_scale",
    "frames",
    "size",
    "fps",
)


UNIT_METRICS = ("capture_recall", "capture_precision", "timely_recall", "timely_precision", "sAP50", "hybrid_share")
RATES = ("passed", "collision")  # one 0/1 outcome per seed
COUNTS = ("queue_mean", "queue_max", "switches")
Z95 = 1.96


def V_shown(policy: str, V: float | None) -> str:
    """A run's V as the tables show it: as given, the policy's default where none was, '–' where V changes
    nothing of the policy (an action alone)."""
    if V is not None:
        return f"{V:g}"
    return f"{default_V(policy):g} (default)" if reads_V(policy) else "–"


def metric_range(name: str) -> tuple[float, float]:
    """The values metric ``name`` (e.g. 'timely_recall[moving]') can take: its interval is clipped to them."""
    base = name.split("[")[0]
    if base in (*UNIT_METRICS, *RATES, "mean_threshold"):
        return (0.0, 1.0)
    return (0.0, math.inf) if base in COUNTS else (-math.inf, math.inf)


def mean_ci(values: list[float], bounds: tuple[float, float] = (-math.inf, math.inf)) -> dict:
    """Mean, 95% interval [low, high] (None for one value) and n of the finite values.

    Student t's interval, clipped to ``bounds`` (the values the metric can take)."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"mean": None, "low": None, "high": None, "n": 0}
    mean, low, high = float(v.mean()), None, None
    if v.size > 1:
        t = _T95[v.size - 2] if v.size - 1 <= len(_T95) else Z95
        half = t * v.std(ddof=1) / math.sqrt(v.size)
        low, high = round(float(max(mean - half, bounds[0])), 4), round(float(min(mean + half, bounds[1])), 4)
    return {"mean": round(mean, 4), "low": low, "high": high, "n": int(v.size)}


def rate_ci(values: list[float]) -> dict:
    """Share of 1s among the 0/1 ``values`` with its 95% Wilson score interval [low, high], and n."""
    v = [x for x in values if x is not None and math.isfinite(x)]
    if not v:
        return {"mean": None, "low": None, "high": None, "n": 0}
    n, p = len(v), sum(v) / len(v)
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / (1 + Z95**2 / n)
    low, high = round(max(centre - half, 0.0), 4), round(min(centre + half, 1.0), 4)
    return {"mean": round(p, 4), "low": low, "high": high, "n": n}


def metric_ci(name: str, values: list[float]) -> dict:
    """The mean and 95% interval of metric ``name`` across seeds, by the method that fits it."""
    return rate_ci(values) if name.split("[")[0] in RATES else mean_ci(values, metric_range(name))


INTERVALS = (
    "Mean [95% interval] across seeds: Student t, clipped to the metric's range (recall, precision, AP and "
    "shares in [0, 1], queue >= 0); pass and collision rates: Wilson; a single seed has no t interval."
)


def format_interval(metric: dict) -> str:
    """'mean [low, high]', or the mean alone when there is no interval; '–' for no value."""
    if metric.get("mean") is None:
        return "–"
    if metric.get("low") is None:
        return f"{metric['mean']:.3f}"
    return f"{metric['mean']:.3f} [{metric['low']:.3f}, {metric['high']:.3f}]"


def run_metrics(result: dict) -> dict[str, float | None]:
    """The per-run numbers that are averaged: scores per regime (capture and timely), queue, shares."""
    m = {
        "queue_mean": result["queue"]["time_average"],
        "queue_max": result["queue"]["max"],
        "switches": result["switches"],
        "hybrid_share": result["action_share"].get("hybrid", 0.0),
    }
    for regime, scores in [("overall", result["overall"]), *result["per_regime"].items()]:
        for when in ("capture", "timely"):
            for k in ("recall", "precision"):
                m[f"{when}_{k}[{regime}]"] = scores[when][k]
    if "mean_threshold" in result:
        m["mean_threshold"] = result["mean_threshold"]
    for regime, stream in result.get("streaming", {}).items():
        if isinstance(stream, dict) and "sAP50" in stream and "frames" in stream:
            m[f"sAP50[{regime}]"] = stream["sAP50"]
    if "measured" in result:
        # a case that was not measured (skipped) has neither passed nor failed: not in the pass rate
        m["passed"] = None if outcome(result["criteria"]) == "skipped" else float(result["passed"])
        m["collision"] = float(result["measured"]["collision"])
        m["min_ttc_s"] = result["measured"]["min_ttc_s"]
        m["min_gap_m"] = result["measured"]["min_gap_m"]
    return m


def aggregate(records: list[dict]) -> list[dict]:
    """One row per configuration (all parameters but the seed) with mean / CI of every metric."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for rec in records:
        if rec.get("status") == "ok":
            groups[tuple(rec["params"].get(k) for k in GROUP_KEYS)].append(rec)
    rows = []
    for key, recs in groups.items():
        per_run = [run_metrics(r["result"]) for r in recs]
        names = sorted({n for m in per_run for n in m})
        rows.append(
            {
                **dict(zip(GROUP_KEYS, key)),
                "seeds": sorted(r["params"]["seed"] for r in recs),
                "metrics": {n: metric_ci(n, [m.get(n) for m in per_run]) for n in names},
            }
        )
    return rows
