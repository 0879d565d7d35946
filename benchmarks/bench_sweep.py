"""Benchmark of sweep scaling: the same 40 short runs locally with 1 and 2 workers and on Ray with 2
(target: 2 local workers <= 0.6x of 1).

40 runs = stop_and_go x 20 held-out seeds x {odn, lyapunov}, ``--frames`` frames each at 320x192.
Each configuration starts from an empty results folder; the per-run results of all three are
checked identical. Writes DIR/sweep.json and DIR/sweep.md with the CPU share the hypervisor stole.

    python benchmarks/bench_sweep.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

from timing import write_results

from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.sweep.runner import run_sweep
from flowdet_plugin.sweep.spec import SweepSpec

CONFIGURATIONS = [("local", 1), ("local", 2), ("ray", 2)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=20)
    args = parser.parse_args()
    spec = SweepSpec(
        name="bench",
        scenarios=["stop_and_go"],
        seeds=list(range(100, 120)),
        policies=["odn", "lyapunov"],
        frames=args.frames,
        size="320x192",
    )
    steal = StealMeter()
    walls, results = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for backend, workers in CONFIGURATIONS:
            name = f"{backend}, {workers} worker{'s' if workers > 1 else ''}"
            out = Path(tmp) / f"{backend}{workers}"
            walls[name] = run_sweep(spec, out, backend, workers)["counts"]["wall_s"]
            results[name] = {p.name: json.loads(p.read_text())["result"] for p in (out / "runs").glob("*.json")}
    reference = next(iter(results.values()))
    identical = all(r.keys() == reference.keys() and all(r[k] == reference[k] for k in r) for r in results.values())
    one, two = walls["local, 1 worker"], walls["local, 2 workers"]
    data = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "runs": len(spec.tasks()),
        "frames": args.frames,
        "wall_s": walls,
        "ratio_2_over_1": round(two / one, 3),
        "identical_results": identical,
    }
    lines = [
        f"Sweep of {data['runs']} runs ({args.frames} frames each, 320x192); CPU stolen by the hypervisor: "
        f"{100 * (data['machine']['cpu_stolen_fraction'] or 0):.0f}%.",
        "",
        "| backend | wall s |",
        "|---|---|",
        *[f"| {k} | {v} |" for k, v in walls.items()],
        "",
        f"Local, 2 workers / 1 worker: **{data['ratio_2_over_1']}** (target <= 0.6); per-run results identical across "
        f"all three: {identical}.",
    ]
    write_results(args.out, "sweep", data, lines)


if __name__ == "__main__":
    main()
