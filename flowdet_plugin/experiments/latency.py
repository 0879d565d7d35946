"""Table 4 and Fig. 3: per-frame latency and detected objects of Hybrid, real-time ODN and complex ODN.

The frames are rendered first (rendering is not timed); then every frame goes through each
pipeline in turn, the order rotating frame by frame so that no pipeline always runs on a warm or a
cold cache. A pipeline's time is image in -> Detections out: resize, network, decode and NMS, and
for Hybrid also the flow (previous -> current frame) and the flow-map processing.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.common.plotting import plt
from flowdet_plugin.common.progress import progress
from flowdet_plugin.detectors.model import load_detector
from flowdet_plugin.experiments.config import ClipRef
from flowdet_plugin.export.report import markdown_table
from flowdet_plugin.flow.estimators import make_estimator
from flowdet_plugin.hybrid.detector import HybridDetector
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.types import Detections, Frame
from scenarios.catalogue import load_scenario

WARMUP_FRAMES = 5
PAPER_CPU_MS = {"Hybrid": 133.0, "ODN": 67.0}  # the paper's Table 4, CPU


class LatencyConfig(BaseModel):
    """Frames and models of the latency experiment."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    clip: ClipRef = Field(default_factory=lambda: ClipRef(scenario="stop_and_go", seed=1))
    frames: int = Field(default=200, gt=WARMUP_FRAMES + 1, description="consecutive frames from the clip's start")
    realtime_model: str = "tiny"
    complex_model: str = "complex"
    ofens: list[str] = Field(
        default_factory=lambda: ["dis_ultrafast", "dis_ultrafast_x0.5"],
        min_length=1,
        description="one Hybrid pipeline per OFEN",
    )
    variant: str = "paper"
    c_th: float = Field(default=0.5, gt=0.0, le=1.0)


def _pipelines(cfg: LatencyConfig, device: str) -> dict[str, Callable[[Frame], tuple[Detections, dict]]]:
    tiny, complex_ = (load_detector(m, device, numerics="native") for m in (cfg.realtime_model, cfg.complex_model))

    def odn(model):
        def run(frame: Frame) -> tuple[Detections, dict]:
            t0 = time.perf_counter()
            grids = model.dense(frame.rgb)
            t1 = time.perf_counter()
            dets = model.decode(grids, cfg.c_th)
            return dets, {"odn_ms": (t1 - t0) * 1e3, "decode_ms": (time.perf_counter() - t1) * 1e3}

        return run

    def hybrid(ofen: str):
        detector = HybridDetector(tiny, make_estimator(ofen), cfg.c_th, variant=cfg.variant)

        def run(frame: Frame) -> tuple[Detections, dict]:
            result = detector(frame)
            return result.detections, result.timings_ms

        return run

    return {
        **{f"Hybrid {ofen}": hybrid(ofen) for ofen in cfg.ofens},
        "ODN (real-time)": odn(tiny),
        "ODN (complex)": odn(complex_),
    }


def measure(cfg: LatencyConfig, device: str = "cpu") -> dict:
    """Per-frame total time [ms], stage times and detection counts of each pipeline on ``device``."""
    frames = list(
        progress(
            SimulatedClip(load_scenario(cfg.clip.scenario), seed=cfg.clip.seed, frames=cfg.frames),
            total=cfg.frames,
            desc="render frames for timing",
            unit="frame",
        )
    )
    pipelines = _pipelines(cfg, device)
    names = list(pipelines)
    totals: dict[str, list[float]] = {n: [] for n in names}
    stages: dict[str, dict[str, list[float]]] = {n: {} for n in names}
    counts: dict[str, list[int]] = {n: [] for n in names}
    steal = StealMeter()
    for i, frame in enumerate(progress(frames, desc=f"time pipelines on {device}", unit="frame")):
        order = names[i % len(names) :] + names[: i % len(names)]
        for name in order:
            t0 = time.perf_counter()
            dets, timing = pipelines[name](frame)
            elapsed = (time.perf_counter() - t0) * 1e3
            if i < WARMUP_FRAMES:
                continue
            totals[name].append(elapsed)
            counts[name].append(len(dets))
            for stage, ms in timing.items():
                stages[name].setdefault(stage, []).append(ms)
    return {
        "device": device,
        "frames_timed": len(frames) - WARMUP_FRAMES,
        "cpu_stolen_fraction": steal.fraction(),
        "totals_ms": totals,
        "stages_ms": stages,
        "detections": counts,
    }


def _stats(values: list[float]) -> dict:
    v = np.asarray(values, float)
    return {
        "median": round(float(np.median(v)), 2),
        "p95": round(float(np.percentile(v, 95)), 2),
        "mean": round(float(v.mean()), 2),
    }


def summarise(m: dict) -> dict:
    """Medians / p95 per pipeline and stage, and Hybrid's added time over the real-time ODN."""
    pipelines = {
        name: {
            "total_ms": _stats(t),
            "stages_ms": {s: _stats(v) for s, v in m["stages_ms"][name].items()},
            "detections_per_frame": _stats(m["detections"][name]),
        }
        for name, t in m["totals_ms"].items()
    }
    odn, cpx = (pipelines[n]["total_ms"]["median"] for n in ("ODN (real-time)", "ODN (complex)"))
    hybrids = {}
    for name, p in pipelines.items():
        if name.startswith("Hybrid"):
            hyb = p["total_ms"]["median"]
            hybrids[name] = {
                "over_odn": round(hyb / odn, 3),
                "added_ms": round(hyb - odn, 2),
                "added_pct_of_odn": round(100.0 * (hyb - odn) / odn, 1),
            }
    return {
        "device": m["device"],
        "frames_timed": m["frames_timed"],
        "cpu_stolen_fraction": m["cpu_stolen_fraction"],
        "pipelines": pipelines,
        "hybrid_vs_odn": hybrids,
        "complex_over_odn": round(cpx / odn, 3),
        "paper_cpu_hybrid_over_odn": round(PAPER_CPU_MS["Hybrid"] / PAPER_CPU_MS["ODN"], 3),
    }


def table4(cfg: LatencyConfig, measurements: list[dict]) -> tuple[dict, str, dict]:
    """Table 4 as JSON / Markdown; ``measurements`` holds one ``measure()`` per device."""
    summaries = [summarise(m) for m in measurements]
    md = [
        "# Table 4: latency of Hybrid, real-time ODN and complex ODN",
        "",
        f"{cfg.clip.scenario} seed {cfg.clip.seed}, the first {cfg.frames} frames at the scenario's resolution "
        f"({WARMUP_FRAMES} warm-up frames not counted); "
        f"Hybrid = {cfg.realtime_model} + OFEN + `{cfg.variant}` flow map; c_th = {cfg.c_th}. Image in -> Detections "
        "out, rendering excluded.",
        "",
    ]
    for s in summaries:
        md += [
            f"## {s['device']} (CPU stolen by the hypervisor during the run: {fmt_pct(s['cpu_stolen_fraction'])})",
            "",
        ]
        rows = [
            [name, p["total_ms"]["median"], p["total_ms"]["p95"], p["detections_per_frame"]["median"]]
            for name, p in s["pipelines"].items()
        ]
        md += [markdown_table(["pipeline", "median [ms]", "p95 [ms]", "detections / frame (median)"], rows), ""]
        stage_rows = [
            [name, stage, st["median"], st["p95"]]
            for name, p in s["pipelines"].items()
            for stage, st in p["stages_ms"].items()
        ]
        md += [markdown_table(["pipeline", "stage", "median [ms]", "p95 [ms]"], stage_rows), ""]
        for name, h in s["hybrid_vs_odn"].items():
            md += [
                f"- {name}: {h['over_odn']:.2f}x ODN (paper, CPU: {s['paper_cpu_hybrid_over_odn']:.2f}x = 133 / 67 "
                f"ms); adds {h['added_ms']:.2f} ms = {h['added_pct_of_odn']:.0f}% of ODN (target <= 40%)."
            ]
        md += [f"- complex / real-time ODN = {s['complex_over_odn']:.2f}x.", ""]
    data = {"config": cfg.model_dump(), "machine": machine_info(), "results": summaries, "per_frame": measurements}
    return data, "\n".join(md), {}


def fmt_pct(fraction: float | None) -> str:
    """A fraction as a whole percentage, ``unknown`` for None."""
    return "unknown" if fraction is None else f"{100 * fraction:.0f}%"


def fig3(cfg: LatencyConfig, measurements: list[dict]) -> tuple[dict, str, dict]:
    """Fig. 3: CDFs of per-frame inference time and of detected objects per frame (one PNG per device)."""
    figures, md = {}, ["# Fig. 3: CDFs of inference time and detected objects per frame", ""]
    for m in measurements:
        fig, (ax_t, ax_n) = plt.subplots(1, 2, figsize=(11, 4))
        for name in m["totals_ms"]:
            for ax, values in ((ax_t, m["totals_ms"][name]), (ax_n, m["detections"][name])):
                v = np.sort(np.asarray(values, float))
                ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=name)
        ax_t.set_xlabel("inference time per frame [ms]")
        ax_n.set_xlabel("detected objects per frame")
        for ax in (ax_t, ax_n):
            ax.set_ylabel("CDF")
            ax.grid(alpha=0.3)
            ax.legend()
        fig.suptitle(
            f"Fig. 3 on {m['device']}: {cfg.clip.scenario} seed {cfg.clip.seed}, {m['frames_timed']} frames (CPU "
            f"stolen {fmt_pct(m['cpu_stolen_fraction'])})"
        )
        figures[f"cdf_{m['device']}"] = fig
        s = summarise(m)
        rows = [
            [
                name,
                p["total_ms"]["median"],
                p["total_ms"]["p95"],
                p["detections_per_frame"]["median"],
                p["detections_per_frame"]["mean"],
            ]
            for name, p in s["pipelines"].items()
        ]
        md += [
            f"## {m['device']}",
            "",
            markdown_table(
                ["pipeline", "time median [ms]", "time p95 [ms]", "detections median", "detections mean"], rows
            ),
            "",
        ]
    data = {
        "config": cfg.model_dump(),
        "machine": machine_info(),
        "cdf_inputs": [
            {"device": m["device"], "totals_ms": m["totals_ms"], "detections": m["detections"]} for m in measurements
        ],
    }
    return data, "\n".join(md), figures
