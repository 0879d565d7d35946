"""Calibrate each action's match yield: ground-truth matches per frame relative to odn's on the same frames.

Every action of the ``full`` set runs on every frame of training clips (seeds >= 10000, never
evaluated on: docs/design.md §3); ``perception/calibrate.py`` counts detections and matches. The yields are
what ``lyapunov_timely`` expects of an action it has not run lately (``selection/action_sets.py``
holds them); precision converts a result's detections into matches. Writes DIR/action_yields.json
and DIR/action_yields.md.

    python benchmarks/bench_action_yields.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import itertools

from timing import write_results

from flowdet_plugin.perception.calibrate import match_yields
from flowdet_plugin.perception.recording import record_outcomes
from flowdet_plugin.selection.action_sets import full_actions
from flowdet_plugin.selection.config import SelectionConfig
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario

CLIPS = (("stop_and_go", 10003), ("cruise", 10002))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=300, help="frames per clip")
    args = parser.parse_args()
    selection = SelectionConfig(actions=full_actions())
    clips = [SimulatedClip(load_scenario(name), seed=seed, frames=args.frames) for name, seed in CLIPS]
    recorded = record_outcomes(itertools.chain(*clips), selection, total=sum(c.rendered_count for c in clips))
    yields = match_yields(recorded, [a.name for a in selection.actions])
    where = ", ".join(f"{n} seed {s}" for n, s in CLIPS)
    results = {"frames": f"{where}: {len(recorded)} frames at 640x384, c_th 0.5", "yields": yields}
    lines = [
        f"Match yields ({results['frames']}).",
        "",
        "| action | detections / frame | matches / frame | precision | match yield vs odn |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {n} | {y['detections_per_frame']} | {y['matches_per_frame']} | {y['precision']} | {y['match_yield']} |"
        for n, y in yields.items()
    ]
    write_results(args.out, "action_yields", results, lines)


if __name__ == "__main__":
    main()
