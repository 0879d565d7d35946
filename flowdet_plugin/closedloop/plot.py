"""closed_loop.png: speeds, accelerations, true vs estimated gap, and the queue (when a detector ran), over sim time."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flowdet_plugin.common.atomic import atomic_write
from flowdet_plugin.common.plotting import plt


def plot_closed_loop(trace: list[dict], path: Path) -> None:
    """Draws a closed-loop trace into the PNG ``path``: speeds, the function's request and the applied
    acceleration, true and estimated gap, and the queue when a detector ran; a collision marked in red."""
    t = np.array([r["t"] for r in trace])
    cl = [r["closed_loop"] for r in trace]
    nan = float("nan")
    queued = "decision" in trace[0]  # a run that fed ground truth or nothing has no queue
    fig, axes = plt.subplots(4 if queued else 3, 1, figsize=(10, 10 if queued else 7.5), sharex=True)
    ax_v, ax_a, ax_g = axes[:3]
    ax_v.plot(t, [r["ego_speed"] for r in trace], label="ego speed")
    ax_v.plot(
        t,
        [c["truth"]["lead_speed"] if c["truth"]["lead_speed"] is not None else nan for c in cl],
        label="true lead speed",
    )
    ax_v.plot(t, [c["set_speed"] for c in cl], lw=0.8, alpha=0.7, ls="--", label="set speed")
    ax_v.set_ylabel("[m/s]")
    ax_a.plot(t, [nan if c["command"] is None else c["command"] for c in cl], lw=0.8, label="function's request")
    ax_a.plot(t, [c["applied"] for c in cl], label="applied (actuator)")
    ax_a.set_ylabel("[m/s^2]")
    ax_g.plot(t, [c["truth"]["gap_m"] if c["truth"]["gap_m"] is not None else nan for c in cl], label="true gap")
    ax_g.plot(
        t,
        [c["estimate"]["gap_m"] if c["estimate"] else nan for c in cl],
        label="estimated gap (from delayed detections)",
    )
    ax_g.set_ylabel("gap to lead [m]")
    gaps = [c["truth"]["gap_m"] for c in cl if c["truth"]["gap_m"] is not None]
    ax_g.set_ylim(0, max(80.0, min(250.0, max(gaps, default=0.0) * 1.05)))
    if queued:
        ax_q = axes[3]
        q = np.array([r["decision"]["backlog_after"] for r in trace])
        hybrid = np.array([r["decision"]["action"] != "odn" for r in trace])
        ax_q.plot(t, q, color="k", label="queue backlog Q [frames]")
        ax_q.scatter(t[hybrid], q[hybrid], s=4, color="tab:orange", label="frames run with flow")
        ax_q.set_ylabel("Q [frames]")
    axes[-1].set_xlabel("sim time [s]")
    crashed = [x for x, c in zip(t, cl) if c["crashed"]]
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
        if crashed:
            ax.axvline(crashed[0], color="red", lw=2)
    atomic_write(path, lambda p: fig.savefig(p, dpi=100, bbox_inches="tight", format="png"))
    plt.close(fig)
