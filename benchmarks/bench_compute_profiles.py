"""What the competing load does to the detector: the slowdown a ``measured`` run under a compute profile sees.

``perception/competing_load.py`` keeps two spinning processes per core busy for a share of every
10-ms slice while a profile asks for a slowdown above 1. This times ODN (the paper pair's, tiny at
480x288, the deployed float32 network) on frames of stop_and_go seed 5 (held out) with the load set
for each slowdown the named profiles use, in rotating order so that drift hits every level alike,
and reports the median cycle and its ratio to no load: the slowdown the load really causes, beside
the one asked for. Writes DIR/compute_profiles.json and DIR/compute_profiles.md.

    python benchmarks/bench_compute_profiles.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import write_results

from flowdet_plugin.common.machine import machine_info
from flowdet_plugin.perception.competing_load import CompetingLoad
from flowdet_plugin.perception.step import action_runners
from flowdet_plugin.selection.config import paper_actions
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario

LEVELS = (1.0, 1.25, 1.5, 1.8)  # steady, throttled half-way and at its limit, bursty's bursts
SETTLE_S = 0.05  # [s] after a level change, before the next frame is timed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    frames = list(SimulatedClip(load_scenario("stop_and_go"), seed=5, frames=args.frames))
    runner = action_runners(paper_actions()[:1], 0.5, numerics="native")[0]
    for frame in frames[:5]:
        runner.run(frame)  # warm up
    times: dict[float, list[float]] = {level: [] for level in LEVELS}
    with CompetingLoad() as load:
        for r in range(args.rounds):
            for k in range(len(LEVELS)):
                level = LEVELS[(k + r) % len(LEVELS)]
                load.set(level)
                time.sleep(SETTLE_S)
                for frame in frames:
                    t0 = time.perf_counter()
                    runner.run(frame)
                    times[level].append(time.perf_counter() - t0)
        workers = load.workers
    base = float(np.median(times[1.0]))
    rows = {
        f"{level:g}": {
            "median_ms": round(1e3 * float(np.median(t)), 2),
            "ratio": round(float(np.median(t)) / base, 3),
            "frames": len(t),
        }
        for level, t in times.items()
    }
    results = {"machine": machine_info(), "load_workers": workers, "levels": rows}
    lines = [
        f"ODN (tiny, 480x288, float32) on stop_and_go seed 5, {args.frames} frames x {args.rounds} rounds per level, "
        f"beside {workers} spinning processes (two per core).",
        "",
        "| slowdown asked | load busy share | median cycle [ms] | measured slowdown |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {k} | {min(max(float(k) - 1.0, 0.0), 1.0):.0%} | {v['median_ms']} | {v['ratio']} |" for k, v in rows.items()
    ]
    write_results(args.out, "compute_profiles", results, lines)


if __name__ == "__main__":
    main()
