"""Across seeds: mean and 95% confidence interval (Student t) of each metric, per configuration and regime."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np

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


def mean_ci(values: list[float]) -> dict:
    """Mean, 95% CI half-width (None for one value) and n of the finite values."""
    v = np.array([x for x in values if x is not None and math.isfinite(x)], float)
    if v.size == 0:
        return {"mean": None, "ci95": None, "n": 0}
    half = None
    if v.size > 1:
        t = _T95[v.size - 2] if v.size - 1 <= len(_T95) else 1.96
        half = round(float(t * v.std(ddof=1) / math.sqrt(v.size)), 4)
    return {"mean": round(float(v.mean()), 4), "ci95": half, "n": int(v.size)}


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
        m["passed"] = float(result["passed"])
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
                "metrics": {n: mean_ci([m.get(n) for m in per_run]) for n in names},
            }
        )
    return rows
