"""A run's plots: queue.png (backlog, frames run with flow, ego speed, regimes; recall where scored) and
latency_cdf.png."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.types import SKIPPED

REGIME_COLOURS = {"stopped": "#f4cccc", "transition": "#fff2cc", "moving": "#d9ead3"}


def regime_runs(regimes: list[str]) -> list[tuple[int, int, str]]:
    """(first, last, regime) of each run of consecutive frames in the same regime."""
    runs = []
    for i, regime in enumerate(regimes):
        if runs and runs[-1][2] == regime:
            runs[-1] = (runs[-1][0], i, regime)
        else:
            runs.append((i, i, regime))
    return runs


QUEUE_LEGEND = {
    "fifo": "Q [frames]: the paper's queue backlog",
    "latest": "Q [frames]: the processor's lag (latest)",
}


def plot_run(records: list[dict], out: Path, fps: float, *, scheduler: str) -> None:
    """queue.png (backlog, frames run with flow, ego speed and regimes; recall where scored), latency_cdf.png;
    the backlog's legend says what Q is under ``scheduler``."""
    scored = "scores" in records[0]
    t = np.array([x["t"] for x in records])
    q = np.array([x["decision"]["backlog_after"] for x in records])
    processed = np.array([x["decision"]["action"] != SKIPPED for x in records])
    fig, axes = plt.subplots(2 if scored else 1, 1, figsize=(10, 6 if scored else 3.5), sharex=True, squeeze=False)
    ax_q = axes[0, 0]
    for ax in axes[:, 0]:
        for first, last, regime in regime_runs([x["regime"] for x in records]):  # one patch per run of frames
            if regime is not None:
                ax.axvspan(t[first] - 0.5 / fps, t[last] + 0.5 / fps, color=REGIME_COLOURS[regime], lw=0)
    ax_q.plot(t, q, color="k", label=QUEUE_LEGEND[scheduler])
    flow = np.array([x["decision"]["used_flow"] for x in records])
    ax_q.scatter(t[flow], q[flow], s=4, color="tab:orange", label="frames run with flow")
    skipped = ~processed
    if skipped.any():
        ax_q.scatter(t[skipped], q[skipped], s=4, color="tab:grey", marker="x", label="frames skipped (latest)")
    ax_q.set_ylabel("Q [frames]")
    ax_q.legend(loc="upper left", fontsize=8)
    if not scored:
        ax_q.set_xlabel("time [s] (index / fps; no ground truth: no recall, ego speed or regimes)")
    else:
        speed_ax = ax_q.twinx()
        speed_ax.plot(t, [x["ego_speed"] for x in records], color="tab:blue", alpha=0.6)
        speed_ax.set_ylabel("ego speed [m/s]", color="tab:blue")
        found = np.array([x["scores"]["found"] for x in records], float) * processed
        objects = np.array([x["scores"]["objects"] for x in records], float) * processed
        k = min(15, len(records))  # rolling window [frames]
        recall = np.convolve(found, np.ones(k), "same") / np.maximum(np.convolve(objects, np.ones(k), "same"), 1)
        ax_r = axes[1, 0]
        ax_r.plot(t, recall, color="tab:green")
        ax_r.set_ylabel(f"recall ({k}-frame window, processed frames)")
        ax_r.set_xlabel("sim time [s]  (shading: red stopped, yellow transition, green moving)")
    fig.savefig(out / "queue.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    by_action = defaultdict(list)
    for x in records:
        if x["decision"]["action"] != SKIPPED:
            by_action[x["decision"]["action"]].append(x["decision"]["latency_ms"])
    for name, values in by_action.items():
        v = np.sort(values)
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=f"{name} ({v.size} frames)")
    ax.set_xlabel("latency charged to the queue [ms]")
    ax.set_ylabel("CDF")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(out / "latency_cdf.png", dpi=100, bbox_inches="tight")
    plt.close(fig)
