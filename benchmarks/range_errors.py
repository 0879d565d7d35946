"""The range errors the driving function saw in a suite run: each arrived result's in-lane gap against the
target's true gap at its capture time, per 15 m of true gap (mean and standard deviation), for one
perception condition; and how far out the target was first detected.

    python benchmarks/range_errors.py runs/aeb --perception lyapunov --family CCRs

A result within 2 m or 30 % of the true gap counts as the target's (another vehicle's box does not).
"""

from __future__ import annotations

import argparse
import json
import statistics
from collections import defaultdict
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path, help="a test-scenarios suite folder")
    parser.add_argument("--perception", default="lyapunov")
    parser.add_argument("--family", default="CCRs")
    parser.add_argument("--bin-m", type=float, default=15.0)
    args = parser.parse_args()
    errors, first = defaultdict(list), []
    for summary_path in sorted((args.out / "runs").glob("*/summary.json")):
        summary = json.loads(summary_path.read_text())
        if summary["perception"] != args.perception or summary["family"] != args.family:
            continue
        first.append(summary["first_detection_m"])
        trace = [json.loads(line) for line in (summary_path.parent / "trace.jsonl").read_text().splitlines()]
        target = "lead" if summary["params"].get("lead_kmh") is None else "scripted[0]"
        truth = {
            round(r["t"], 4): next(v["gap_m"] for v in r["closed_loop"]["scripted"] if v["name"] == target)
            for r in trace
        }
        for rec in trace:
            for t_capture, gap in rec["closed_loop"]["arrived"]:
                true = truth.get(round(t_capture, 4))
                if gap is None or true is None or abs(gap - true) > max(2.0, 0.3 * true):
                    continue
                errors[int(true // args.bin_m)].append(gap - true)
    print("| true gap [m] | results | mean error [m] | standard deviation [m] |\n|---|---|---|---|")
    for k in sorted(errors):
        e = errors[k]
        low = k * args.bin_m
        print(f"| {low:g}-{low + args.bin_m:g} | {len(e)} | {statistics.mean(e):+.2f} | {statistics.pstdev(e):.2f} |")
    seen = [f for f in first if f is not None]
    if seen:
        print(f"first detection: {min(seen):g}-{max(seen):g} m ({len(seen)} of {len(first)} cases)")


if __name__ == "__main__":
    main()
