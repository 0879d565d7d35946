"""Calibrate the ``model`` latency profile: per action, cycle [ms] = base + per_candidate x candidates.

Every action runs on every frame of a rendered clip, in rotating order (so no action always runs
on a cold cache), and the wall time of each call is recorded with the number of candidates that
passed its thresholds. The line is fitted by least squares and refitted twice without the calls
whose residual lies over 3 robust standard deviations from the median residual (hypervisor steal
and scheduler spikes; the fraction dropped is reported); a negative slope falls back to the mean.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from flowdet_plugin.perception.step import action_runners
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.selection.config import Action
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.replay import FrameOutcomes
from flowdet_plugin.types import Frame


def fit_line(candidates: np.ndarray, ms: np.ndarray) -> dict:
    """Robust fit of ms = base + slope * candidates; base, slope, R^2 and the outlier fraction."""
    x, y = np.asarray(candidates, float), np.asarray(ms, float)
    if x.size < 3:
        raise ValueError(f"latency calibration: need >= 3 timed calls, got {x.size}")
    keep = np.ones(x.size, bool)
    for _ in range(3):
        design = np.column_stack([np.ones(keep.sum()), x[keep]]) if np.ptp(x[keep]) > 0 else np.ones((keep.sum(), 1))
        coef = np.linalg.lstsq(design, y[keep], rcond=None)[0]
        base, slope = float(coef[0]), float(coef[1]) if coef.size > 1 else 0.0
        residual = y - (base + slope * x)
        centre = float(np.median(residual[keep]))
        scale = max(1.4826 * float(np.median(np.abs(residual[keep] - centre))), 1e-3)  # >= 1 us: finer is noise
        keep = np.abs(residual - centre) <= 3.0 * scale
    if slope < 0:  # more candidates never make a frame cheaper: fall back to the mean
        base, slope = float(np.mean(y[keep])), 0.0
    fitted = base + slope * x[keep]
    total = float(np.sum((y[keep] - y[keep].mean()) ** 2))
    r2 = 1.0 - float(np.sum((y[keep] - fitted) ** 2)) / total if total > 0 else 1.0
    return {
        "base_ms": round(base, 3),
        "per_candidate_ms": round(slope, 5),
        "r2": round(r2, 3),
        "outlier_fraction": round(1.0 - float(keep.mean()), 3),
        "median_ms": round(float(np.median(y)), 3),
        "median_candidates": float(np.median(x)),
        "calls": int(x.size),
    }


def time_actions(
    actions: Sequence[Action], frames: Sequence[Frame], c_th: float = 0.5, *, warmup: int = 3, device: str | None = None
) -> dict[str, dict[str, list]]:
    """Wall time [ms] and candidates of every action on every frame (the first ``warmup`` frames untimed)."""
    runners = action_runners(actions, c_th, device, numerics="native")  # the network as deployed is what is timed
    timed: dict[str, dict[str, list]] = {a.name: {"ms": [], "candidates": []} for a in actions}
    for i, frame in enumerate(frames):
        order = [(i + k) % len(runners) for k in range(len(runners))]
        for j in order:
            t0 = time.perf_counter()
            _, candidates, _ = runners[j].run(frame)
            ms = (time.perf_counter() - t0) * 1e3
            if i >= warmup:
                timed[actions[j].name]["ms"].append(ms)
                timed[actions[j].name]["candidates"].append(candidates)
    return timed


def calibrate(
    actions: Sequence[Action], frames: Sequence[Frame], c_th: float = 0.5, *, device: str | None = None
) -> tuple[LatencyProfile, dict[str, dict]]:
    """The fitted profile (platform_scale 1) and each action's fit statistics."""
    timed = time_actions(actions, frames, c_th, device=device)
    fits = {name: fit_line(np.array(t["candidates"]), np.array(t["ms"])) for name, t in timed.items()}
    profile = LatencyProfile(
        base_ms={n: f["base_ms"] for n, f in fits.items()},
        per_candidate_ms={n: f["per_candidate_ms"] for n, f in fits.items()},
    )
    return profile, fits


def match_yields(recorded: Sequence[FrameOutcomes], names: Sequence[str], reference: str = "odn") -> dict[str, dict]:
    """Per action over recorded frames (``perception/recording.py``, training seeds only): detections and
    ground-truth matches per frame, precision, and the match yield, its matches over ``reference``'s on the
    same frames (what ``lyapunov_timely`` expects of an action it has not run lately)."""
    if reference not in names:
        raise ValueError(f"match yields: the reference action {reference!r} is not among {list(names)}")
    totals = {n: {"detections": 0, "correct": 0} for n in names}
    for f in recorded:
        for name, (dets, _, _) in zip(names, f.outcomes):
            counts = match_frame(dets.boxes, dets.scores, f.required, ignore=f.ignore).counts()
            totals[name]["detections"] += counts["detections"] - counts["ignored"]
            totals[name]["correct"] += counts["correct"]
    ref = max(totals[reference]["correct"], 1)
    frames = max(len(recorded), 1)
    return {
        n: {
            "detections_per_frame": round(t["detections"] / frames, 3),
            "matches_per_frame": round(t["correct"] / frames, 3),
            "precision": round(t["correct"] / t["detections"], 4) if t["detections"] else 1.0,
            "match_yield": round(t["correct"] / ref, 4),
        }
        for n, t in totals.items()
    }
