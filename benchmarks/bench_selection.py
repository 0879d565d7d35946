"""Benchmark of the per-frame decision overhead of each selector (target: <= 50 us for lyapunov).

One decision = ``SelectionLoop.decide`` (estimates + objective + argmax) + ``charge`` (queue and
estimate update, Decision record), with the model latency source and no models. Medians over
``--repeats`` frames; writes DIR/selection.json and DIR/selection.md.

    python benchmarks/bench_selection.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from timing import write_results

from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.selection.config import DEFAULT_PLATFORM_SCALE, SelectionConfig
from flowdet_plugin.selection.latency import scaled_profile
from flowdet_plugin.selection.loop import SelectionLoop


def decision_us(policy: str, repeats: int) -> dict:
    loop = SelectionLoop(
        SelectionConfig(), policy, "model", profile=scaled_profile(DEFAULT_PLATFORM_SCALE), queue_capacity=300.0
    )
    rng = np.random.default_rng(0)
    detections, candidates = rng.integers(2, 12, repeats), rng.integers(20, 200, repeats)
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        choice = loop.decide(i / 15.0)
        loop.charge(
            choice,
            i / 15.0,
            i,
            candidates=int(candidates[i]),
            detections=int(detections[i]),
            used_flow=choice.index == 1,
            wall_s=None,
        )
        times.append(time.perf_counter() - t0)
    return {
        "median_us": round(1e6 * float(np.median(times)), 2),
        "p95_us": round(1e6 * float(np.percentile(times, 95)), 2),
        "flops": loop.selector.decision_flops,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=20000)
    args = parser.parse_args()
    steal = StealMeter()
    rows = {policy: decision_us(policy, args.repeats) for policy in ("lyapunov", "literal", "odn")}
    results = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "repeats": args.repeats,
        "decision": rows,
    }
    lines = [
        f"Decision overhead per frame, {args.repeats} frames; CPU stolen by the hypervisor during the run: "
        f"{100 * (results['machine']['cpu_stolen_fraction'] or 0):.0f}%.",
        "",
        "| selector | median [us] | p95 [us] | FLOPs |",
        "|---|---|---|---|",
    ]
    lines += [f"| {p} | {r['median_us']} | {r['p95_us']} | {r['flops']} |" for p, r in rows.items()]
    write_results(args.out, "selection", results, lines)


if __name__ == "__main__":
    main()
