"""Benchmark of sweep scaling: the same 40 short runs with 1 and 2 local workers (target: 2 workers <= 0.6x).

40 runs = stop_and_go x 20 held-out seeds x {odn, lyapunov}, ``--frames`` frames each at 320x192.
Each configuration starts from an empty results folder; the per-run results of the two are
checked identical. Writes DIR/sweep.json and DIR/sweep.md with the CPU share the hypervisor stole.

    python benchmarks/bench_sweep.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from flowdet_plugin.machine import StealMeter, machine_info
from flowdet_plugin.sweep.runner import run_sweep
from flowdet_plugin.sweep.spec import SweepSpec
from timing import write_results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--backend", default="local", choices=["local", "ray"])
    args = parser.parse_args()
    spec = SweepSpec(name="bench", scenarios=["stop_and_go"], seeds=list(range(100, 120)), policies=["odn", "lyapunov"], frames=args.frames, size="320x192")
    steal = StealMeter()
    walls, results = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            out = Path(tmp) / f"w{workers}"
            walls[workers] = run_sweep(spec, out, args.backend, workers)["counts"]["wall_s"]
            results[workers] = {p.name: json.loads(p.read_text())["result"] for p in (out / "runs").glob("*.json")}
    identical = results[1].keys() == results[2].keys() and all(results[1][k] == results[2][k] for k in results[1])
    data = {"machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()}, "runs": len(spec.tasks()), "frames": args.frames, "backend": args.backend,
            "wall_s": walls, "ratio_2_over_1": round(walls[2] / walls[1], 3), "identical_results": identical}
    md = (f"Sweep of {data['runs']} runs ({args.frames} frames each, 320x192, {args.backend} backend); CPU stolen by the hypervisor: "
          f"{100 * (data['machine']['cpu_stolen_fraction'] or 0):.0f}%.\n\n| workers | wall s |\n|---|---|\n| 1 | {walls[1]} |\n| 2 | {walls[2]} |\n\n"
          f"2 workers / 1 worker: **{data['ratio_2_over_1']}** (target <= 0.6); per-run results identical: {identical}.\n")
    write_results(args.out, "sweep", data, md.rstrip("\n").split("\n"))


if __name__ == "__main__":
    main()
