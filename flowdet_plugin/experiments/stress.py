"""``flowdet experiment stress`` and ``soak``: dense traffic, and a long run for leaks.

**stress** ramps the number of vehicles of ``dense_traffic`` (one held-out seed, the same frames
for every policy at a level): per level the wall time of simulation + rendering + ground truth and
of each action, candidates per frame, then every policy replayed twice, with the ``model`` latency
(the calibrated profile x platform scale) and with each action's *measured* time on that frame x
the same scale (timed on the deployed float32 network, ``measured_as_deployed``). Per policy: queue
time-average / max and its growth rate over the second half (> 0.02 frames per frame = unstable),
switch rate, Hybrid share, timely recall per regime.
Memory: RSS and pybullet bodies after each level.

**soak** runs the live loop (render -> perception step) for ``frames`` frames and samples RSS and
the pybullet body count every ``sample_every`` frames; growth is counted from the first sample
after ``warmup`` frames.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.common.camera_size import CameraSize, parse_camera_size
from flowdet_plugin.common.plotting import plt
from flowdet_plugin.common.progress import progress
from flowdet_plugin.export.report import markdown_table
from flowdet_plugin.perception.calibrate import time_actions
from flowdet_plugin.perception.recording import record_outcomes
from flowdet_plugin.perception.step import PerceptionStep
from flowdet_plugin.replays.scoring import replay_records
from flowdet_plugin.scoring.run_summary import summarise
from flowdet_plugin.selection.config import DEFAULT_RUN_V
from flowdet_plugin.selection.operating_point import operating_setup
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario

UNSTABLE_SLOPE = 0.02  # [frames of backlog per frame] over the second half of a run
WARMUP_FRAMES = 5  # recorded but left out of the replays (first calls allocate and are 10-100x slower)


def rss_mb() -> float:
    """Resident memory of this process [MB] (Linux /proc)."""
    with open("/proc/self/statm") as fh:
        pages = int(fh.read().split()[1])
    import resource

    return pages * resource.getpagesize() / 2**20


class StressConfig(BaseModel):
    """What ``flowdet experiment stress`` runs: the scenario, the vehicle counts, the frames per level and the
    policies replayed."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = "dense_traffic"
    seed: int = Field(default=7, ge=0, lt=10000)
    levels: list[int] = Field(default_factory=lambda: [20, 50, 100, 200], min_length=1)
    frames: int = Field(default=120, gt=10, description="frames per level (the first 5 are warm-up)")
    policies: list[str] = Field(default_factory=lambda: ["odn", "hybrid", "lyapunov", "reinforce"], min_length=1)
    platform_scale: float | None = Field(default=None, gt=0.0, description="default: follows the camera fps")
    V: float = Field(default=DEFAULT_RUN_V, ge=0.0)


def measured_as_deployed(recorded: list, frames: list, selection) -> list:
    """``recorded`` with each action's measured time on each frame taken from the deployed float32
    network (``time_actions``, as ``--latency measured`` runs it), not from the recording's exact
    (float64) pass, which keeps the outcomes the same on every CPU but runs several times slower."""
    timed = time_actions(selection.actions, frames, warmup=0)
    names = [a.name for a in selection.actions]
    return [replace(f, wall_s=tuple(timed[name]["ms"][k] / 1e3 for name in names)) for k, f in enumerate(recorded)]


def queue_slope(backlog: list[float]) -> float:
    """Least-squares growth of Q [frames per frame] over the second half."""
    half = np.asarray(backlog[len(backlog) // 2 :], float)
    return float(np.polyfit(np.arange(half.size), half, 1)[0]) if half.size > 2 else 0.0


def _policy_row(loop, records: list[dict]) -> dict:
    s = summarise(records, loop.record())
    q = [r["decision"]["backlog_after"] for r in records]
    slope = queue_slope(q)
    return {
        "queue_mean": s["queue"]["time_average"],
        "queue_max": s["queue"]["max"],
        "queue_slope": round(slope, 4),
        "stable": slope <= UNSTABLE_SLOPE,
        "switch_rate": round(s["switches"] / max(1, s["frames"] - 1), 4),
        "hybrid_share": s["action_share"].get("hybrid", 0.0),
        "timely_recall": {
            "overall": s["overall"]["timely"]["recall"],
            **{k: v["timely"]["recall"] for k, v in s["per_regime"].items()},
        },
    }


def stress(cfg: StressConfig) -> tuple[dict, str, dict]:
    """Per vehicle count: stage times, candidates, memory and every policy replayed with model and measured
    latency; JSON, Markdown and the figure."""
    base = load_scenario(cfg.scenario)
    fps = base.camera.fps
    setup = operating_setup(fps, V=cfg.V, platform_scale=cfg.platform_scale)
    selection, profile, point = setup.selection, setup.profile, setup.point
    names = [a.name for a in selection.actions]
    levels = []
    for n in cfg.levels:
        spec = base.with_overrides(road={"vehicles_count": n})
        clip = SimulatedClip(spec, seed=cfg.seed, frames=cfg.frames)
        frames, sim_ms = [], []
        it = iter(clip)
        while True:
            t0 = time.perf_counter()
            frame = next(it, None)
            if frame is None:
                break
            sim_ms.append((time.perf_counter() - t0) * 1e3)
            frames.append(frame)
        recorded = measured_as_deployed(record_outcomes(frames, selection, total=len(frames)), frames, selection)[
            WARMUP_FRAMES:
        ]  # cold first calls would swamp a measured queue
        visible = [sum(1 for o in f.objects if o.visible_box is not None) for f in frames]
        level = {
            "vehicles": n,
            "visible_per_frame": round(float(np.mean(visible)), 1),
            "stage_ms": {
                "simulate_render_ground_truth": round(float(np.median(sim_ms[WARMUP_FRAMES:])), 2),
                **{a: round(1e3 * float(np.median([f.wall_s[i] for f in recorded])), 2) for i, a in enumerate(names)},
            },
            "candidates_per_frame": {
                a: round(float(np.median([f.outcomes[i][1] for f in recorded])), 1) for i, a in enumerate(names)
            },
            "rss_mb": round(rss_mb(), 1),
            "pybullet_bodies": clip.body_count,
            "policies": {},
        }
        for policy in cfg.policies:
            rows = {}
            for latency, scale in (("model", None), ("measured", point.platform_scale)):
                loop, records, _ = replay_records(
                    recorded, selection, policy, profile=profile, capacity=None, fps=fps, measured_scale=scale
                )
                rows[latency] = _policy_row(loop, records)
            level["policies"][policy] = rows
        levels.append(level)
        del frames, recorded
    return (
        {"config": cfg.model_dump(), "operating_point": point.model_dump(), "levels": levels},
        _stress_md(cfg, point.platform_scale, levels, names),
        {"levels": _stress_fig(cfg, levels)},
    )


def _stress_md(cfg: StressConfig, platform_scale: float, levels: list[dict], names: list[str]) -> str:
    """stress.md: the stages' median costs per traffic density, then each policy's queue at each density."""
    stage = markdown_table(
        [
            "vehicles",
            "visible / frame",
            "sim + render + GT ms",
            *[f"{a} ms" for a in names],
            *[f"{a} candidates" for a in names],
            "RSS MB",
            "pybullet bodies",
        ],
        [
            [
                lv["vehicles"],
                lv["visible_per_frame"],
                lv["stage_ms"]["simulate_render_ground_truth"],
                *[lv["stage_ms"][a] for a in names],
                *[lv["candidates_per_frame"][a] for a in names],
                lv["rss_mb"],
                lv["pybullet_bodies"],
            ]
            for lv in levels
        ],
    )
    return (
        f"# Stress: {cfg.scenario} seed {cfg.seed}, {cfg.frames} frames per level, platform scale {platform_scale:g}, "
        f"V = {cfg.V}\n\n## Stages (medians)\n\n{stage}\n\n"
        "## Policies (latency: model = calibrated profile; measured = this run's time per action x the "
        f"scale)\n\n{_policy_table(levels)}\n"
    )


def _policy_table(levels: list[dict]) -> str:
    """Each policy's queue, switching and timely recall per density and latency source."""
    header = ["vehicles", "policy", "latency", "Q mean", "Q max", "Q growth / frame", "stable", "switch rate"]
    rows = [
        [
            lv["vehicles"],
            policy,
            source,
            r["queue_mean"],
            r["queue_max"],
            r["queue_slope"],
            "yes" if r["stable"] else "**no**",
            r["switch_rate"],
            r["hybrid_share"],
            r["timely_recall"]["overall"],
        ]
        for lv in levels
        for policy, by in lv["policies"].items()
        for source, r in by.items()
    ]
    return markdown_table([*header, "Hybrid share", "timely recall"], rows)


def _stress_fig(cfg: StressConfig, levels: list[dict]):
    fig, (ax_t, ax_q, ax_h) = plt.subplots(1, 3, figsize=(14, 4))
    n = [lv["vehicles"] for lv in levels]
    for key in levels[0]["stage_ms"]:
        ax_t.plot(n, [lv["stage_ms"][key] for lv in levels], "o-", label=key)
    ax_t.set_ylabel("median ms per frame")
    for policy in cfg.policies:
        ax_q.plot(n, [lv["policies"][policy]["measured"]["queue_mean"] for lv in levels], "o-", label=policy)
        ax_h.plot(n, [lv["policies"][policy]["measured"]["hybrid_share"] for lv in levels], "o-", label=policy)
    ax_q.set_ylabel("Q time-average [frames] (measured latency)")
    ax_q.set_yscale("symlog")
    ax_h.set_ylabel("Hybrid share (measured latency)")
    for ax in (ax_t, ax_q, ax_h):
        ax.set_xlabel("vehicles in the scenario")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return fig


class SoakConfig(BaseModel):
    """What ``flowdet experiment soak`` runs: the scenario, the frames, the camera size and how often to sample."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    scenario: str = "dense_traffic"
    seed: int = Field(default=8, ge=0, lt=10000)
    frames: int = Field(default=20000, gt=0)
    size: CameraSize = "320x192"
    sample_every: int = Field(default=500, gt=0)
    warmup: int = Field(default=1000, ge=0)


def soak(cfg: SoakConfig) -> tuple[dict, str, dict]:
    """Run the live loop for ``frames`` frames, sampling RSS, pybullet bodies and backlog; JSON, Markdown and
    the RSS figure."""
    width, height = parse_camera_size(cfg.size)
    spec = load_scenario(cfg.scenario).with_overrides(camera={"width": width, "height": height})
    clip = SimulatedClip(spec, seed=cfg.seed, frames=cfg.frames)
    setup = operating_setup(spec.camera.fps)
    selection, profile = setup.selection, setup.profile
    step = PerceptionStep(selection, "lyapunov", "model", profile=profile)
    samples, start = [], time.perf_counter()
    for i, frame in enumerate(progress(clip, total=cfg.frames, desc="soak", unit="frame")):
        step(frame)
        if i % cfg.sample_every == 0 or i == cfg.frames - 1:
            samples.append(
                {
                    "frame": i,
                    "rss_mb": round(rss_mb(), 1),
                    "pybullet_bodies": clip.body_count,
                    "backlog": round(step.scheduler.backlog, 3),
                }
            )
    after = [s for s in samples if s["frame"] >= cfg.warmup] or samples
    growth = round(after[-1]["rss_mb"] - after[0]["rss_mb"], 1)
    data = {
        "config": cfg.model_dump(),
        "samples": samples,
        "rss_growth_mb": growth,
        "rss_growth_from_frame": after[0]["frame"],
        "bodies_max": max(s["pybullet_bodies"] for s in samples),
        "wall_s": round(time.perf_counter() - start, 1),
    }
    md = (
        f"# Soak: {cfg.frames} frames of {cfg.scenario} at {cfg.size} ({data['wall_s']} s)\n\nRSS growth from frame "
        f"{after[0]['frame']} to the end: **{growth} MB** "
        f"(target < 50); pybullet bodies at most {data['bodies_max']}.\n\n"
        + markdown_table(
            ["frame", "RSS MB", "pybullet bodies", "Q"],
            [[s["frame"], s["rss_mb"], s["pybullet_bodies"], s["backlog"]] for s in samples],
        )
    )
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.plot([s["frame"] for s in samples], [s["rss_mb"] for s in samples], "o-")
    ax.set_xlabel("frame")
    ax.set_ylabel("RSS [MB]")
    ax.grid(alpha=0.3)
    return data, md, {"rss": fig}
