"""Calibrate each action's detection range: how far ahead it finds a stationary car on a clear road.

The range probe of ``training/detection_range.py`` (an empty road, the ego at 80 km/h towards a
stationary car from 200 m) on training seeds (>= 10000, never evaluated on: docs/design.md §3), every plain
detector action of the ``full`` set at its input size and the operating threshold. An action's range
is the distance up to which the car is detected in >= 90 % of frames: what ``lyapunov_function``
expects an action to see (``selection/config.py`` holds them). Hybrid's is its ODN's: the probe's car
barely moves in the image, so its flow lowers no threshold there. Writes DIR/action_ranges.json and
DIR/action_ranges.md.

    python benchmarks/bench_action_ranges.py --out benchmarks/results
"""

from __future__ import annotations

import argparse

from timing import write_results

from flowdet_plugin.detectors.registry import open_detector
from flowdet_plugin.selection.action_sets import full_actions
from flowdet_plugin.training.detection_range import detection_ranges

SEEDS = tuple(range(10001, 10009))


def _rounded(metres: float | None) -> float | None:
    return None if metres is None else round(metres, 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--c-th", type=float, default=0.5)
    args = parser.parse_args()
    actions = [a for a in full_actions() if a.ofen is None]
    loaded = {name: open_detector(name) for name in {a.detector for a in actions}}
    models = [loaded[a.detector].at_input_size(a.input_size) for a in actions]
    curves = detection_ranges(models, seeds=SEEDS, c_th=args.c_th, held_out=False)
    ranges = {
        a.name: {
            "range_m": c.range_at_rate(0.9),
            "median_first_detected_m": None
            if c.median_first_detected_m() is None
            else round(c.median_first_detected_m(), 1),
            "input": "as trained" if a.input_size is None else f"{a.input_size[0]}x{a.input_size[1]}",
        }
        for a, c in zip(actions, curves)
    }
    results = {"seeds": list(SEEDS), "c_th": args.c_th, "ranges": ranges, "curves": [c.model_dump() for c in curves]}
    lines = [
        f"Detection range per action (range probe, training seeds {SEEDS[0]}-{SEEDS[-1]}, c_th {args.c_th}).",
        "",
        "| action | input | detected in >= 90 % of frames up to [m] | median first detection [m] |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {n} | {r['input']} | {r['range_m']:.0f} | {r['median_first_detected_m']} |" for n, r in ranges.items()
    ]
    write_results(args.out, "action_ranges", results, lines)


if __name__ == "__main__":
    main()
