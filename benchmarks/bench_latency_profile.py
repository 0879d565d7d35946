"""Calibrate the ``model`` latency profile: base + per-candidate cost of each action, on this machine.

Every action runs on every frame of stop_and_go seed 5 (held out; moving, braking and stopped
ego) in rotating order; ``perception/calibrate.py`` fits the line. Writes DIR/latency_profile.json
(the profile, loadable as ``LatencyProfile``) and DIR/latency_profile.md, with the CPU share the
hypervisor stole during the run.

    python benchmarks/bench_latency_profile.py --out benchmarks/results
"""

from __future__ import annotations

import argparse

from timing import write_results

from flowdet_plugin.common.machine import StealMeter, machine_info
from flowdet_plugin.perception.calibrate import calibrate
from flowdet_plugin.selection.action_sets import full_actions
from flowdet_plugin.selection.config import paper_actions
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario

HYBRID = paper_actions()[1]
ACTIONS = [  # every action of the named sets (``hybrid`` is DIS fast), two cheaper flows for Hybrid, and
    # Hybrid at tiny's trained 640x384, against odn_640 (why the pair runs at 480x288: selection/config.py)
    *full_actions(),
    HYBRID.model_copy(update={"name": "hybrid_dis_ultrafast", "ofen": "dis_ultrafast"}),
    HYBRID.model_copy(update={"name": "hybrid_x0.5", "ofen": "dis_ultrafast_x0.5"}),
    HYBRID.model_copy(update={"name": "hybrid_640", "input_size": (640, 384)}),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=200)
    args = parser.parse_args()
    frames = list(SimulatedClip(load_scenario("stop_and_go"), seed=5, frames=args.frames))
    steal = StealMeter()
    profile, fits = calibrate(ACTIONS, frames)
    results = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "frames": f"stop_and_go seed 5, {len(frames)} consecutive frames at 640x384",
        "profile": profile.model_dump(),
        "fits": fits,
    }
    odn = fits["odn"]["median_ms"]
    lines = [
        f"Latency profile ({results['frames']}); CPU stolen by the hypervisor during the run: "
        f"{100 * (results['machine']['cpu_stolen_fraction'] or 0):.0f}%.",
        "",
        "| action | base ms | per candidate ms | R^2 | outliers dropped | median ms | median candidates | median vs "
        "odn |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {n} | {f['base_ms']} | {f['per_candidate_ms']} | {f['r2']} | {100 * f['outlier_fraction']:.0f}% | "
        f"{f['median_ms']} | {f['median_candidates']:.0f} | {f['median_ms'] / odn:.2f}x |"
        for n, f in fits.items()
    ]
    write_results(args.out, "latency_profile", results, lines)


if __name__ == "__main__":
    main()
