"""``flowdet experiment streaming``: every policy under both schedulers at several frame rates, scored as a
real-time stack is (timely and sAP), beside the timely ceiling.

Per clip and frame rate: one recording (every action on every frame, ``compare.record_clip``), then
each policy replayed under ``fifo`` and ``latest`` (``compare.score_policies``: capture, timely and
streaming scores overall and per regime, the queue, the timely ceiling), and ``lyapunov`` replayed
over a range of V (sAP against V). The clips run in parallel, one process per core.

Writes streaming.json (every number per clip), streaming.md (per scheduler and fps: each policy's
mean over the clips; the ceiling's sum), streaming_regimes.png (sAP per regime per policy) and
streaming_v.png (sAP against V).
"""

from __future__ import annotations

import functools

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.experiments.config import ClipRef
from flowdet_plugin.experiments.parallel import run_tasks
from flowdet_plugin.export.report import fmt, markdown_table
from flowdet_plugin.replays.recording import record_clip
from flowdet_plugin.replays.scoring import score_policies
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.selection.controls import UNIFORM_C_TH, odn_at
from flowdet_plugin.selection.operating_point import Platform, operating_setup
from flowdet_plugin.selection.replay import with_actions
from flowdet_plugin.selection.schedulers import SchedulerName
from flowdet_plugin.types import Regime
from scenarios.catalogue import load_scenario

REGIMES = tuple(r.value for r in Regime)
TASK = "flowdet_plugin.experiments.streaming:clip_task"
CONTROL = "odn_uniform"  # ODN alone at c_th / (1 + e): does a lower threshold alone explain a gain?


def default_clips() -> list[ClipRef]:
    """The held-out clips of the streaming and forecasting tables."""
    return [
        ClipRef(scenario="stop_and_go", seed=1),
        ClipRef(scenario="stop_and_go", seed=2),
        ClipRef(scenario="stop_and_go", seed=3),
        ClipRef(scenario="cruise", seed=2),
        ClipRef(scenario="jam", seed=1),
    ]


class StreamingConfig(BaseModel):
    """What ``flowdet experiment streaming`` records and replays (held-out seeds only)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clips: list[ClipRef] = Field(default_factory=default_clips, min_length=1)
    fps: list[float] = Field(default_factory=lambda: [10.0, 15.0, 30.0], min_length=1)
    schedulers: list[SchedulerName] = Field(default_factory=lambda: ["fifo", "latest"], min_length=1)
    policies: list[str] = Field(
        default_factory=lambda: ["odn", "hybrid", "lyapunov", "literal", "reinforce"], min_length=1
    )
    V_values: list[float] = Field(default_factory=lambda: [0.0, 0.03, 0.1, 0.3, 1.0, 3.0], min_length=1)
    V_fps: float = Field(default=15.0, gt=0.0, description="the frame rate at which sAP is taken against V")
    frames: int | None = Field(default=None, gt=1, description="frames per clip (default: the whole scenario)")
    platform: Platform = "measured-here"
    queue_capacity: float | None = Field(default=300.0, gt=0.0)
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)
    workers: int = Field(default=2, ge=1)


def _metrics(summary: dict, records: list[dict]) -> dict:
    """The numbers of one policy on one clip: overall and per regime."""
    out = {}
    for name in ("overall", *REGIMES):
        chosen = records if name == "overall" else [r for r in records if r["regime"] == name]
        if not chosen:
            continue
        scores = summary["overall"] if name == "overall" else summary["per_regime"][name]
        stream = summary["streaming"][name]
        q = np.array([r["decision"]["backlog_after"] for r in chosen])
        out[name] = {
            "recall": scores["capture"]["recall"],
            "precision": scores["capture"]["precision"],
            "timely_recall": scores["timely"]["recall"],
            "timely_precision": scores["timely"]["precision"],
            "sAP50": stream["sAP50"],
            "miss": stream["miss"],
            "mean_lag_frames": stream["mean_lag_frames"],
            "Q_mean": round(float(q.mean()), 3),
            "Q_max": round(float(q.max()), 3),
        }
    out["timely_found"] = summary["overall"]["timely"]["found"]
    out["skipped_frames"] = summary["queue"]["skipped_frames"]
    out["hybrid_share"] = summary["action_share"].get("hybrid", 0.0)
    return out


def with_control(selection: SelectionConfig) -> tuple[SelectionConfig, SelectionConfig]:
    """The control (ODN alone at c_th / (1 + e), costed as ODN) and what to record: the selection's actions
    then the control's (left unvalidated: both are named ``odn``, which only the replay of a view tells apart)."""
    control = odn_at(selection, UNIFORM_C_TH)
    return control, selection.model_copy(update={"actions": [*selection.actions, *control.actions]})


def clip_task(params: dict, out: str) -> dict:
    """One clip at one frame rate: every scheduler and policy, and lyapunov over V (a pool worker's task)."""
    cfg = StreamingConfig(**params["config"])
    clip, fps = ClipRef(**params["clip"]), params["fps"]
    spec = load_scenario(clip.scenario).with_overrides(camera={"fps": fps})
    setup = operating_setup(fps, platform=cfg.platform)
    selection, profile, point = setup.selection, setup.profile, setup.point
    control, both = with_control(selection)
    recorded, gt = record_clip(spec, clip.seed, cfg.frames, selection=both, c_th=cfg.c_th)
    paper, low = with_actions(recorded, list(range(len(selection.actions)))), with_actions(recorded, [-1])
    result = {"clip": params["clip"], "fps": fps, "operating_point": point.model_dump(), "by": {}}
    for scheduler in cfg.schedulers:
        scored = functools.partial(
            score_policies, gt=gt, profile=profile, scheduler=scheduler, capacity=cfg.queue_capacity, fps=fps
        )
        results, traces, ceiling = scored(paper, selection=selection, policies=cfg.policies)
        metrics = {p: _metrics(results[p], traces[p]) for p in cfg.policies}
        s, t, _ = scored(low, selection=control, policies=["odn"], ceiling=ceiling)
        metrics[CONTROL] = _metrics(s["odn"], t["odn"])
        entry = {"ceiling": ceiling.to_record(), "policies": metrics, "V": {}}
        if fps == cfg.V_fps:
            for V in cfg.V_values:
                by_v = operating_setup(fps, V=V, platform=cfg.platform).selection
                s, t, _ = scored(paper, selection=by_v, policies=["lyapunov"], ceiling=ceiling)
                entry["V"][str(V)] = _metrics(s["lyapunov"], t["lyapunov"])
        result["by"][scheduler] = entry
    return result


def streaming(cfg: StreamingConfig) -> tuple[dict, str, dict]:
    """Run every clip x fps (in parallel) and gather the tables and figures."""
    for clip in cfg.clips:
        load_scenario(clip.scenario)  # a bad name fails before the long pass
    tasks = [
        (
            f"{c.scenario}_s{c.seed}_{fps:g}fps",
            {"task": TASK, "config": cfg.model_dump(), "clip": c.model_dump(), "fps": fps},
            "",
        )
        for c in cfg.clips
        for fps in cfg.fps
    ]
    done = run_tasks("streaming", tasks, cfg.workers)
    runs = [done[key] for key, _, _ in tasks]
    data = {"config": cfg.model_dump(), "runs": runs, "pooled": _pooled(cfg, runs)}
    return data, _markdown(cfg, data["pooled"]), figures_of(data)


def figures_of(data: dict) -> dict:
    """The two figures from a ``streaming.json``'s content (so they can be redrawn without rerunning)."""
    cfg = StreamingConfig(**data["config"])
    return {"regimes": _regime_figure(cfg, data["pooled"]), "v": _v_figure(cfg, data["runs"])}


def mean_over(values: list) -> float | None:
    """The mean of the defined values (None when none is), to 4 decimals."""
    v = [x for x in values if x is not None]
    return round(float(np.mean(v)), 4) if v else None


def _pooled(cfg: StreamingConfig, runs: list[dict]) -> dict:
    """Per scheduler, fps and policy: each metric's mean over the clips; the ceiling summed over them."""
    pooled: dict = {}
    for scheduler in cfg.schedulers:
        pooled[scheduler] = {}
        for fps in cfg.fps:
            mine = [r["by"][scheduler] for r in runs if r["fps"] == fps]
            upper = sum(m["ceiling"]["upper"] for m in mine)
            rows = {}
            for policy in (*cfg.policies, CONTROL):
                per = [m["policies"][policy] for m in mine]
                row = {
                    name: {k: mean_over([p[name][k] for p in per if name in p]) for k in per[0]["overall"]}
                    for name in ("overall", *REGIMES)
                    if any(name in p for p in per)
                }
                found = sum(p["timely_found"] for p in per)
                row["timely_found"], row["of_ceiling"] = found, round(found / upper, 4) if upper else None
                row["skipped_frames"] = sum(p["skipped_frames"] for p in per)
                row["hybrid_share"] = mean_over([p["hybrid_share"] for p in per])
                rows[policy] = row
            pooled[scheduler][str(fps)] = {
                "ceiling": {
                    "upper": round(upper, 1),
                    "achieved": round(sum(m["ceiling"]["achieved"] for m in mine), 1),
                    "clips": len(mine),
                },
                "policies": rows,
            }
    return pooled


HEADER = [
    "fps",
    "policy",
    "recall",
    "precision",
    "timely recall",
    "timely precision",
    "sAP50",
    *(f"sAP50 {r}" for r in REGIMES),
    "miss",
    "mean lag [frames]",
    "Q mean",
    "Q max",
    "Hybrid share",
    "skipped",
    "timely found / ceiling",
]  # streaming.md's columns: one row per frame rate and policy


def _markdown(cfg: StreamingConfig, pooled: dict) -> str:
    """streaming.md: the clips and what the columns count, then a table and the timely ceilings per scheduler."""
    clips = ", ".join(f"{c.scenario} seed {c.seed}" for c in cfg.clips)
    lines = [
        "# Streaming scores per scheduler",
        "",
        f"Held-out clips: {clips}; each at {', '.join(f'{f:g}' for f in cfg.fps)} fps, platform {cfg.platform} "
        "(its scale follows the camera: ODN's queue load 0.90 at every rate). Each cell is the mean over the clips; "
        "timely found / ceiling sums them. Scores at capture and timely count the processed frames; sAP50 counts "
        "every frame (a frame with no result yet is a miss). `odn_uniform`: ODN alone at c_th / (1 + e) = "
        f"{UNIFORM_C_TH:.3f}, the control for Hybrid's lower thresholds (its timely ceiling is not the pair's).",
    ]
    for scheduler, by_fps in pooled.items():
        rows = [
            _row(fps, policy, row, entry["ceiling"])
            for fps, entry in by_fps.items()
            for policy, row in entry["policies"].items()
        ]
        ceilings = "; ".join(
            f"{float(fps):g} fps: bound {e['ceiling']['upper']:.0f}, a real schedule {e['ceiling']['achieved']:.0f}"
            for fps, e in by_fps.items()
        )
        lines += [
            "",
            f"## Scheduler `{scheduler}`",
            "",
            markdown_table(HEADER, rows),
            "",
            f"Timely ceiling: {ceilings}.",
        ]
    return "\n".join(lines) + "\n"


def _row(fps: str, policy: str, row: dict, ceiling: dict) -> list[str]:
    """One policy's cells at one frame rate (``HEADER``'s columns)."""
    o = row["overall"]
    return [
        f"{float(fps):g}",
        policy,
        *(fmt(o[k]) for k in ("recall", "precision", "timely_recall", "timely_precision", "sAP50")),
        *(fmt(row[r]["sAP50"]) if r in row else "–" for r in REGIMES),
        fmt(o["miss"], 1),
        fmt(o["mean_lag_frames"], 2),
        fmt(o["Q_mean"], 2),
        fmt(o["Q_max"], 2),
        fmt(row["hybrid_share"], 2),
        str(row["skipped_frames"]),
        f"{row['timely_found']} / {ceiling['upper']:.0f} = {fmt(row['of_ceiling'])}",
    ]


def _regime_figure(cfg: StreamingConfig, pooled: dict):
    fig, axes = plt.subplots(
        len(cfg.schedulers), len(cfg.fps), figsize=(4.2 * len(cfg.fps), 3.4 * len(cfg.schedulers)), squeeze=False
    )
    width = 0.8 / (len(cfg.policies) + 1)
    for row, scheduler in enumerate(cfg.schedulers):
        for col, fps in enumerate(cfg.fps):
            ax = axes[row][col]
            policies = pooled[scheduler][str(fps)]["policies"]
            for k, policy in enumerate((*cfg.policies, CONTROL)):
                values = [policies[policy].get(r, {}).get("sAP50") or 0.0 for r in ("overall", *REGIMES)]
                ax.bar(np.arange(len(values)) + k * width, values, width, label=policy)
            ax.set_xticks(np.arange(len(REGIMES) + 1) + 0.4 - width / 2, ["overall", *REGIMES], fontsize=8)
            ax.set_title(f"{scheduler}, {fps:g} fps", fontsize=9)
            ax.set_ylabel("sAP50 (mean over clips)")
            ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    return fig


def _v_figure(cfg: StreamingConfig, runs: list[dict]):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    values = cfg.V_values
    for scheduler, colour in zip(cfg.schedulers, ("tab:blue", "tab:orange", "tab:green")):
        mine = [r["by"][scheduler] for r in runs if r["fps"] == cfg.V_fps]
        if not mine:
            continue
        means = [mean_over([m["V"][str(v)]["overall"]["sAP50"] for m in mine]) for v in values]
        ax.plot(values, means, marker="o", color=colour, label=f"lyapunov ({scheduler})")
        for policy, style in (("odn", ":"), ("hybrid", "--"), (CONTROL, "-.")):
            if policy in (*cfg.policies, CONTROL):
                level = mean_over([m["policies"][policy]["overall"]["sAP50"] for m in mine])
                ax.axhline(level, ls=style, color=colour, lw=0.9, label=f"{policy} ({scheduler})")
    ax.set_xscale("symlog", linthresh=0.03)
    ax.set_xlim(0, max(values) * 1.5 if max(values) > 0 else 1.0)
    ax.set_xlabel("V")
    ax.set_ylabel(f"sAP50, mean over clips ({cfg.V_fps:g} fps)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig
