"""Simulator-half benchmark: render, highway-env step, ground truth, GT flow, long-run memory.

Medians of repeated runs on this machine. Writes RESULTS/simulator.json and simulator.md.
    python benchmarks/bench_simulator.py --out benchmarks/results [--soak-frames 5000]
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import time
from pathlib import Path

from timing import median_ms

from flowdet_plugin.sources.clip import SimulatedClip, camera_rig
from renderers import make_renderer
from renderers.flow import rigid_flow, vehicle_poses
from renderers.ground_truth import extract_ground_truth
from scenarios.catalogue import load_scenario
from scenarios.simulation import ScenarioSimulation


def _snapshots_with(spec, n_vehicles: int, seed: int = 7, ticks: int = 30):
    """Real highway-env traffic (dense_traffic's road) with ``n_vehicles`` around the ego."""
    spec = spec.with_overrides(road={"vehicles_count": n_vehicles})
    sim = ScenarioSimulation(spec, seed)
    snaps = []
    for _ in range(ticks):
        sim.step()
        snaps.append(sim.snapshot())
    return sim, snaps


def bench_render(repeats: int) -> list[dict]:
    rows = []
    base = load_scenario("dense_traffic")
    for width, height in ((320, 192), (640, 384)):
        spec = base.with_overrides(camera={"width": width, "height": height})
        for n in (10, 50, 100):
            sim, snaps = _snapshots_with(spec, n)
            renderer = make_renderer("tiny", sim.road_geometry, camera_rig(spec))
            outs = [renderer.render(s) for s in snaps[:3]]  # warm the pool
            render_ms = median_ms(lambda: renderer.render(snaps[-1]), repeats=repeats, digits=6)
            out = renderer.render(snaps[-1])
            gt_ms = median_ms(
                lambda: extract_ground_truth(out.camera, snaps[-1].ego, out.vehicles, instance_ids=out.instance_ids),
                repeats=repeats,
                digits=6,
            )
            nxt = snaps[-1]
            prev_out, prev = renderer.render(snaps[-2]), snaps[-2]
            flow_ms = median_ms(
                lambda: rigid_flow(
                    prev_out.depth,
                    prev_out.instance_ids,
                    prev_out.camera,
                    camera_b=renderer.rig.camera_model(nxt.ego),
                    poses_a=vehicle_poses(prev.vehicles),
                    poses_b=vehicle_poses(nxt.vehicles),
                ),
                repeats=repeats,
                digits=6,
            )
            rows.append(
                {
                    "resolution": f"{width}x{height}",
                    "vehicles_in_sim": len(snaps[-1].vehicles),
                    "drawn": len(out.vehicles),
                    "render_ms": round(render_ms, 2),
                    "ground_truth_ms": round(gt_ms, 2),
                    "render_plus_gt_ms": round(render_ms + gt_ms, 2),
                    "gt_flow_ms": round(flow_ms, 2),
                }
            )
            renderer.close()
            sim.close()
            del outs
            print(rows[-1], flush=True)
    return rows


def bench_step(repeats: int) -> dict:
    result = {}
    for name in ("stop_and_go", "dense_traffic"):
        sim = ScenarioSimulation(load_scenario(name), 7)
        result[name] = round(median_ms(sim.step, repeats=repeats, digits=6), 2)
        sim.close()
    return result


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_soak(frames: int) -> dict:
    """RSS and pybullet body count along a long stop_and_go run (vehicles keep entering and leaving)."""
    spec = load_scenario("stop_and_go").with_overrides(camera={"width": 320, "height": 192}, duration=frames / 15.0 + 1)
    clip = SimulatedClip(spec, seed=11, frames=frames)
    checkpoints = sorted({min(500, frames - 1), frames // 4, frames // 2, frames - 1})
    marks = {}
    t0 = time.perf_counter()
    for frame in clip:
        if frame.index in checkpoints:
            marks[frame.index] = {"rss_mb": round(_rss_mb(), 1), "bodies": clip.body_count}
    wall = time.perf_counter() - t0
    first, last = marks[checkpoints[0]], marks[checkpoints[-1]]
    return {
        "frames": frames,
        "resolution": "320x192",
        "checkpoints": marks,
        "rss_growth_mb": round(last["rss_mb"] - first["rss_mb"], 1),
        "clip_ms_per_frame": round(1000 * wall / frames, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--soak-frames", type=int, default=5000)
    args = parser.parse_args()
    results = {
        "machine": {"cpu_count": __import__("os").cpu_count(), "python": platform.python_version()},
        "render": bench_render(args.repeats),
        "highway_env_step_ms": bench_step(args.repeats * 4),
    }
    print(results["highway_env_step_ms"], flush=True)
    results["soak"] = bench_soak(args.soak_frames)
    print(results["soak"], flush=True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "simulator.json").write_text(json.dumps(results, indent=2))
    lines = [
        "| resolution | vehicles (sim / drawn) | render ms | ground truth ms | render + GT ms | GT flow ms |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["render"]:
        lines.append(
            f"| {r['resolution']} | {r['vehicles_in_sim']} / {r['drawn']} | {r['render_ms']} | {r['ground_truth_ms']} "
            f"| {r['render_plus_gt_ms']} | {r['gt_flow_ms']} |"
        )
    s = results["soak"]
    lines += [
        "",
        f"highway-env step (ms, median): {results['highway_env_step_ms']}",
        f"soak: {s['frames']} frames at {s['resolution']}, RSS growth from the first checkpoint to the end: "
        f"{s['rss_growth_mb']} MB, "
        f"{s['clip_ms_per_frame']} ms/frame end to end",
        "",
        "| frame | RSS MB | pybullet bodies |",
        "|---|---|---|",
    ]
    lines += [f"| {i} | {m['rss_mb']} | {m['bodies']} |" for i, m in s["checkpoints"].items()]
    (out / "simulator.md").write_text("\n".join(lines) + "\n")
    print((out / "simulator.md").read_text())


if __name__ == "__main__":
    main()
