"""``flowdet experiment vsweep``: time-average utility against time-average backlog over a range of V.

Drift-plus-penalty theory: the utility gap to the optimum shrinks as O(1/V) while the backlog grows
as O(V). One recording of the clip (every action on every frame), then ``lyapunov`` replayed for
each V (``selection/replay.py``), with ``odn`` and ``hybrid`` as the two ends.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.experiments.config import ClipRef
from flowdet_plugin.export.report import markdown_table
from flowdet_plugin.perception.recording import record_outcomes
from flowdet_plugin.replays.scoring import replay_records
from flowdet_plugin.scoring.run_summary import summarise
from flowdet_plugin.selection.config import SelectionConfig, camera_selection
from flowdet_plugin.selection.latency import LatencyProfile
from flowdet_plugin.selection.operating_point import operating_setup
from flowdet_plugin.selection.replay import FrameOutcomes
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario


class VSweepConfig(BaseModel):
    """What ``flowdet experiment vsweep`` records and replays: the clip, the V values and the platform scale."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clip: ClipRef = Field(default_factory=lambda: ClipRef(scenario="stop_and_go", seed=3))
    frames: int | None = Field(default=None, gt=1)
    platform_scale: float | None = Field(
        default=None,
        gt=0.0,
        description="default: follows the camera fps, so that Hybrid alone overflows and ODN alone does not "
        "(docs/selection.md)",
    )
    values: list[float] = Field(default_factory=lambda: [0.0, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 90.0], min_length=1)
    queue_capacity: float | None = Field(default=None, gt=0.0)


def _point(
    recorded: list[FrameOutcomes],
    selection: SelectionConfig,
    policy: str,
    profile: LatencyProfile,
    capacity: float | None,
    fps: float,
) -> dict:
    loop, records, _ = replay_records(recorded, selection, policy, profile=profile, capacity=capacity, fps=fps)
    perf = {a.name: a.performance_weight for a in selection.actions}
    utility = np.mean(
        [perf[r["decision"]["action"]] * r["decision"]["detections"] for r in records]
    )  # P(a[t]) of Eq. 9
    s = summarise(records, loop.record())
    capture, timely = s["overall"]["capture"], s["overall"]["timely"]
    return {
        "utility": round(float(utility), 4),
        "recall": capture["recall"],
        "precision": capture["precision"],
        "timely_recall": timely["recall"],
        "timely_precision": timely["precision"],
        "backlog_mean": s["queue"]["time_average"],
        "backlog_max": s["queue"]["max"],
        "hybrid_share": s["action_share"].get("hybrid", 0.0),
    }


def vsweep(cfg: VSweepConfig) -> tuple[dict, str, dict]:
    """Record the clip once, replay ``lyapunov`` at each V and ``odn`` / ``hybrid`` as the ends; JSON, Markdown
    and the trade-off figure."""
    spec = load_scenario(cfg.clip.scenario)
    clip = SimulatedClip(spec, seed=cfg.clip.seed, frames=cfg.frames)
    setup = operating_setup(spec.camera.fps, platform_scale=cfg.platform_scale)
    selection, profile, point = setup.selection, setup.profile, setup.point
    recorded = record_outcomes(clip, selection, total=clip.rendered_count)
    points = []
    for v in cfg.values:
        points.append(
            {
                "V": v,
                **_point(
                    recorded,
                    camera_selection(spec.camera.fps, v),
                    "lyapunov",
                    profile,
                    cfg.queue_capacity,
                    spec.camera.fps,
                ),
            }
        )
    ends = {p: _point(recorded, selection, p, profile, cfg.queue_capacity, spec.camera.fps) for p in ("odn", "hybrid")}
    return (
        {"config": cfg.model_dump(), "operating_point": point.model_dump(), "points": points, "ends": ends},
        _vsweep_md(points, ends),
        {"tradeoff": _tradeoff_figure(cfg, points, ends, point.platform_scale)},
    )


def _tradeoff_figure(cfg: VSweepConfig, points: list[dict], ends: dict[str, dict], platform_scale: float):
    """Utility against backlog over V (the fixed actions as the ends) and the share of frames run with flow."""
    fig, (ax_u, ax_v) = plt.subplots(1, 2, figsize=(11, 4))
    ax_u.plot([p["backlog_mean"] for p in points], [p["utility"] for p in points], "o-", label="lyapunov, V swept")
    for v, p in zip(cfg.values, points):
        ax_u.annotate(
            f"V={v:g}", (p["backlog_mean"], p["utility"]), fontsize=7, xytext=(3, 3), textcoords="offset points"
        )
    for name, p in ends.items():
        ax_u.scatter(p["backlog_mean"], p["utility"], marker="s", s=60, label=name)
    ax_u.set_xlabel("time-average backlog Q [frames]")
    ax_u.set_ylabel("time-average utility P (Eq. 9)")
    ax_u.legend()
    ax_u.grid(alpha=0.3)
    ax_v.semilogx([max(p["V"], 1e-2) for p in points], [p["hybrid_share"] for p in points], "o-")
    ax_v.set_xlabel("V (0 plotted at 0.01)")
    ax_v.set_ylabel("share of frames run with flow")
    ax_v.grid(alpha=0.3)
    fig.suptitle(
        f"V sweep: {cfg.clip.scenario} seed {cfg.clip.seed}, platform scale {platform_scale:g} (model latency)"
    )
    return fig


def _vsweep_md(points: list[dict], ends: dict[str, dict]) -> str:
    """vsweep.md: a row per V, then the fixed actions."""
    keys = [
        "utility",
        "recall",
        "precision",
        "timely_recall",
        "timely_precision",
        "backlog_mean",
        "backlog_max",
        "hybrid_share",
    ]
    rows = [[p["V"], *(p[k] for k in keys)] for p in points] + [
        [name, *(p[k] for k in keys)] for name, p in ends.items()
    ]
    md = "# V sweep (drift-plus-penalty trade-off)\n\n" + markdown_table(
        [
            "V / policy",
            "utility P",
            "recall",
            "precision",
            "timely recall",
            "timely precision",
            "Q time-average",
            "Q max",
            "Hybrid share",
        ],
        rows,
    )
    return md
