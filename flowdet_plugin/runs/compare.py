"""``flowdet compare SCENARIO``: every policy on the *same* rendered frames (the paper's Fig. 4).

Each action runs once per frame; each policy is then replayed on those outcomes with the ``model``
latency source (``selection/replay.py``: the decisions equal a live run's). Writes DIR/compare.json,
DIR/compare.md (a table per policy) and DIR/fig4.png (queue backlog and time-average recall).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.export.policy_table import POLICY_HEADER, policy_notes, policy_rows
from flowdet_plugin.export.report import markdown_table, write_outputs
from flowdet_plugin.forecast.consumer import CONSUMER_FLOW, ForecastSettings
from flowdet_plugin.replays.recording import record_frames
from flowdet_plugin.replays.scoring import score_policies
from flowdet_plugin.runs.config import CompareConfig
from flowdet_plugin.runs.run import announce_compute
from flowdet_plugin.runs.user_detector import detector_setup
from flowdet_plugin.selection.config import DEFAULT_POLICY, default_V
from flowdet_plugin.selection.operating_point import OperatingPoint, announce, describe, in_force
from flowdet_plugin.selection.registry import POLICIES
from flowdet_plugin.selection.replay import replay


def compare_policies(cfg: CompareConfig) -> tuple[dict, str, dict]:
    """Replay every policy on one recording of the clip: JSON data, the Markdown table and Fig. 4."""
    frames, info = cfg.frame_source()
    if not info.scored:
        raise ValueError(
            f"compare: {info.name} has no ground truth, and a comparison scores the policies against it; "
            "`flowdet run --policy NAME` runs one policy on it"
        )
    fps = info.fps
    compute = cfg.compute_for(info)
    setup, detector = detector_setup(
        fps,
        detector=cfg.detector,
        V=cfg.V_for(DEFAULT_POLICY),
        platform_scale=cfg.platform_scale,
        platform=cfg.platform,
        actions=cfg.actions,
    )
    selection, profile, point = setup.selection, setup.profile, setup.point
    announce(point)
    announce_compute(compute)
    policies = cfg.policy_names()
    for policy in policies:  # bad names fail before the expensive pass: each replays no frame
        replay([], selection, policy, profile=profile, scheduler=cfg.scheduler, fps=fps)
    recorded, gt = record_frames(
        frames,
        f"flowdet {info.name} seed {info.identity['seed']}",
        selection,
        c_th=cfg.c_th,
        motion_flow=CONSUMER_FLOW if cfg.forecast == "flow" else None,
    )
    results, traces, ceiling = score_policies(
        recorded,
        gt,
        selection,
        profile=profile,
        policies=policies,
        scheduler=cfg.scheduler,
        capacity=cfg.queue_capacity,
        fps=fps,
        V_of=None if cfg.V is not None else default_V,
        forecast=ForecastSettings(kind=cfg.forecast),
        slowdown=None if compute.steady else compute.slowdown,
    )
    data = {
        "config": cfg.model_dump(),
        "scenario": info.identity,
        "scenario_fps": fps,
        "operating_point": point.model_dump(),
        **({"detector": detector} if detector else {}),
        "profile": profile.model_dump(),
        "compute": compute.model_dump(),
        "in_force": in_force(
            point,
            V=cfg.V if cfg.V is not None else ", ".join(f"{p} {default_V(p):g}" for p in policies if p in POLICIES),
            width=info.width,
            height=info.height,
            frames=len(recorded),
            compute=compute.profile,
        ),
        "scheduler": cfg.scheduler,
        "timely_ceiling": ceiling.to_record(),
        "policies": results,
    }
    return data, _table(results, point, cfg.scheduler), {"fig4": _fig4(traces, cfg, point, info.identity)}


def _table(results: dict, point: OperatingPoint, scheduler: str) -> str:
    stated = (
        describe(point) + f"; scheduler {scheduler}" + (f"\n\n**Warning**: {point.warning}" if point.warning else "")
    )
    return (
        "# Policies on the same frames\n\n"
        + stated
        + "\n\n"
        + markdown_table(POLICY_HEADER, policy_rows(results))
        + "\n\n"
        + policy_notes(results, scheduler)
        + "\n"
    )


def _fig4(traces: dict, cfg: CompareConfig, point: OperatingPoint, scenario: dict):
    fig, (ax_q, ax_a) = plt.subplots(1, 2, figsize=(12, 4))
    styles = ["-", "--", ":", "-."]  # policies that decide alike overlap: keep each one visible
    for i, (policy, records) in enumerate(traces.items()):
        t = np.array([r["t"] for r in records])
        style = {"ls": styles[i % len(styles)], "lw": max(0.8, 3.0 - 0.5 * i), "label": policy}
        ax_q.plot(t, [r["decision"]["backlog_after"] for r in records], **style)
        found = np.cumsum([r["scores"]["found"] for r in records])
        objects = np.maximum(np.cumsum([r["scores"]["objects"] for r in records]), 1)
        ax_a.plot(t, found / objects, **style)
    ax_q.set_xlabel("sim time [s]")
    ax_q.set_yscale("symlog", linthresh=1.0)
    ax_q.set_ylabel("queue backlog Q [frames] (log above 1)")
    ax_a.set_xlabel("sim time [s]")
    ax_a.set_ylabel("time-average recall")
    for ax in (ax_q, ax_a):
        ax.grid(alpha=0.3)
        ax.legend()
    v = "each policy's default" if cfg.V is None else f"{cfg.V:g}"
    fig.suptitle(
        f"Fig. 4: {scenario['name']} seed {scenario['seed']}, V = {v}, platform scale {point.platform_scale:g} "
        "(model latency)"
    )
    return fig


def write_comparison(cfg: CompareConfig, out: Path) -> list[Path]:
    """Run the comparison and write DIR/compare.json, compare.md and compare_fig4.png."""
    data, markdown, figures = compare_policies(cfg)
    return write_outputs(out, "compare", data, markdown=markdown, figures=figures)
