"""One simulation tick: highway-env's own path against flowdet's exact shortcuts, in the same run.

For each scenario two simulations of the same seed tick side by side: one as highway-env runs it
(``Road`` and ``env.step``: observation, reward and info included), one as ``ScenarioSimulation``
runs it (``FastRoad``, dynamics only). Medians over ``--ticks`` ticks [ms] and whether every
snapshot of the two was equal. Writes DIR/simulation_step.json and .md.

    python benchmarks/bench_simulation_step.py --out benchmarks/results [--ticks 200]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from highway_env.road.road import Road
from timing import write_results

from scenarios.catalogue import load_scenario
from scenarios.simulation import ScenarioSimulation

SCENARIOS = ("stop_and_go", "dense_traffic", "lead_brake")


def bench(name: str, ticks: int, seed: int = 3) -> dict:
    spec = load_scenario(name)
    fast, plain = ScenarioSimulation(spec, seed), ScenarioSimulation(spec, seed)
    plain.dynamics_only, plain.core.road.__class__ = False, Road
    times: dict[str, list[float]] = {"highway_env": [], "flowdet": []}
    equal = True
    for _ in range(ticks):
        for sim, key in ((plain, "highway_env"), (fast, "flowdet")):
            start = time.perf_counter()
            sim.step()
            times[key].append(time.perf_counter() - start)
        equal &= fast.snapshot() == plain.snapshot()
    vehicles = len(fast.core.road.vehicles)
    fast.close()
    plain.close()
    ms = {k: round(1e3 * float(np.median(v)), 2) for k, v in times.items()}
    return {"vehicles": vehicles, **ms, "ratio": round(ms["highway_env"] / ms["flowdet"], 2), "identical": equal}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--ticks", type=int, default=200)
    args = parser.parse_args()
    rows = {name: bench(name, args.ticks) for name in SCENARIOS}
    lines = [
        f"One simulation tick, median of {args.ticks} [ms]; both paths on the same seed, side by side.",
        "",
        "| scenario | vehicles | highway-env's own | flowdet (`FastRoad`, dynamics only) | ratio | snapshots equal |",
        "|---|---|---|---|---|---|",
        *[
            f"| {n} | {r['vehicles']} | {r['highway_env']} | {r['flowdet']} | {r['ratio']}x | {r['identical']} |"
            for n, r in rows.items()
        ],
    ]
    write_results(args.out, "simulation_step", {"ticks": args.ticks, "scenarios": rows}, lines)


if __name__ == "__main__":
    main()
