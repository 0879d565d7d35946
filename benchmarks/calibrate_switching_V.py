"""Choose V of each switching rule on training clips (never on the clips it is reported on).

Records every action of the ``full`` set on training clips (seeds >= 10000: stop_and_go 10003 and
cruise 10002 at 15 fps, with each box's image motion), then replays ``lyapunov``, ``lyapunov_timely``
and ``lyapunov_function`` over a grid of V, over the ``sizes`` and ``full`` sets, under ``fifo`` on a
steady and a bursty platform (``scenarios/compute.py``), scored by sAP50 (the ranked lists, the
consumer's flow forecast). A rule's V is the one with the best mean sAP50 over sets and profiles
among those whose backlog stays <= 20 frames. Writes DIR/switching_V.json and DIR/switching_V.md.

    python benchmarks/calibrate_switching_V.py --out benchmarks/results
"""

from __future__ import annotations

import itertools

import numpy as np
from timing import write_results
from training_clips import CLIPS, FPS, calibration_arguments, record_training_clips

from flowdet_plugin.experiments.forecasting import forecast_scores
from flowdet_plugin.forecast.consumer import ForecastSettings
from flowdet_plugin.replays.scoring import replay_records
from flowdet_plugin.selection.action_sets import action_set
from flowdet_plugin.selection.config import default_V
from flowdet_plugin.selection.replay import with_actions
from scenarios.compute import compute_of

RULES = ("lyapunov", "lyapunov_timely", "lyapunov_function")
VS = (0.1, 0.3, 1.0, 3.0, 10.0)
SETS = ("sizes", "full")
COMPUTES = ("steady", "bursty")
MAX_Q = 20.0


def main() -> None:
    args = calibration_arguments(__doc__)
    full, profile, clips = record_training_clips(args.frames)
    names = [a.name for a in full.actions]
    flow = ForecastSettings(kind="flow")
    grid = {}
    for rule, V, set_name, compute in itertools.product(RULES, VS, SETS, COMPUTES):
        members = [a.name for a in action_set(set_name)]
        indices = [names.index(n) for n in members]
        selection = full.model_copy(update={"actions": [full.actions[i] for i in indices]}).with_V(V)
        slowdown = None if compute == "steady" else compute_of(compute).slowdown
        saps, qs = [], []
        for recorded, gt in clips:
            view = with_actions(recorded, indices)
            _, records, dets = replay_records(
                view, selection, rule, profile=profile, capacity=300.0, fps=FPS, scheduler="fifo", slowdown=slowdown
            )
            saps.append(
                forecast_scores(view, records, dets, gt=gt, fps=FPS, settings=flow, names=members)["overall"]["sAP50"]
            )
            qs.append(max(r["decision"]["backlog_after"] for r in records))
        grid[f"{rule},{V:g},{set_name},{compute}"] = {
            "sAP50": round(float(np.mean(saps)), 4),
            "Q_max": round(max(qs), 2),
        }
    chosen = {}
    for rule in RULES:
        scored = []
        for V in VS:
            cells = [grid[f"{rule},{V:g},{s},{c}"] for s, c in itertools.product(SETS, COMPUTES)]
            if max(c["Q_max"] for c in cells) <= MAX_Q:
                scored.append((float(np.mean([c["sAP50"] for c in cells])), V))
        chosen[rule] = max(scored)[1] if scored else None
    where = ", ".join(f"{n} seed {s}" for n, s in CLIPS)
    results = {"clips": where, "fps": FPS, "grid": grid, "chosen": chosen, "embedded": {r: default_V(r) for r in RULES}}
    lines = [
        f"V per rule on training clips ({where}, {FPS:g} fps, fifo): mean sAP50 (flow forecast) and the largest "
        f"backlog over the clips, per set and compute profile. Chosen (best mean sAP50 with Q max <= {MAX_Q:g}): "
        + ", ".join(f"{r} {v}" for r, v in chosen.items())
        + "; embedded: "
        + ", ".join(f"{r} {default_V(r):g}" for r in RULES)
        + ".",
        "",
        "| rule | V | set | compute | sAP50 | Q max |",
        "|---|---|---|---|---|---|",
    ]
    for key, v in grid.items():
        rule, V, set_name, compute = key.split(",")
        lines.append(f"| {rule} | {V} | {set_name} | {compute} | {v['sAP50']} | {v['Q_max']} |")
    write_results(args.out, "switching_V", results, lines)


if __name__ == "__main__":
    main()
