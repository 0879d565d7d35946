"""Benchmark of the Hybrid's own stages: each flow estimator and the flow-map processing per variant.

Real held-out frames (stop_and_go seed 5, moving ego), medians over ``--repeats`` calls; the flow
map is timed on DIS-ultrafast flow of those frames at the frame size (640x384) and at the x0.5
working size. Writes DIR/flow.json and DIR/flow.md and records the CPU share the hypervisor stole.

    python benchmarks/bench_flow.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from timing import median_ms

from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.detectors.model import load_detector
from flowdet_plugin.flow.estimators import ESTIMATORS, make_estimator
from flowdet_plugin.hybrid.flow_map import VARIANTS, threshold_maps
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()

    frames = list(SimulatedClip(load_scenario("stop_and_go"), seed=5, frames=30, with_flow=True))
    pairs = list(zip(frames[:-1], frames[1:]))
    steal = StealMeter()
    estimators = {}
    for name in ESTIMATORS:
        repeats = args.repeats if name != "farneback" else max(20, args.repeats // 10)
        est = make_estimator(name)
        estimators[name] = {
            "frame_size_ms": median_ms(lambda p: est(*p), pairs, repeats),
            "working_size_ms": median_ms(lambda p: est.working_flow(*p), pairs, repeats),
        }
    grids = [load_detector("tiny", "cpu").layout.grid_shape(g) for g in range(3)]
    flow_map = {}
    for name in ("dis_ultrafast", "dis_ultrafast_x0.5"):
        est = make_estimator(name)
        flows = [est.working_flow(*p) for p in pairs]
        size = f"{flows[0].shape[1]}x{flows[0].shape[0]}"
        flow_map[size] = {
            v: median_ms(lambda f, v=v: threshold_maps(f, grids, 0.5, variant=v), flows, args.repeats) for v in VARIANTS
        }
    results = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "frames": f"stop_and_go seed 5, {len(pairs)} frame pairs at 640x384, moving ego",
        "estimators_ms": estimators,
        "flow_map_ms": flow_map,
        "grids": grids,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "flow.json").write_text(json.dumps(results, indent=2))
    lines = [
        f"Flow stages, medians over {args.repeats} calls ({results['frames']}); CPU stolen by the hypervisor during "
        "the run: "
        f"{100 * (results['machine']['cpu_stolen_fraction'] or 0):.0f}%.",
        "",
        "| estimator | ms (flow at frame size) | ms (working size) |",
        "|---|---|---|",
    ]
    lines += [f"| {n} | {e['frame_size_ms']} | {e['working_size_ms']} |" for n, e in estimators.items()]
    lines += ["", "| flow-map input | " + " | ".join(VARIANTS) + " |", "|---|" + "---|" * len(VARIANTS)]
    lines += [f"| {size} | " + " | ".join(str(ms[v]) for v in VARIANTS) + " |" for size, ms in flow_map.items()]
    (out / "flow.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
