"""Choose the timely utility's jitter and V on training clips (never on the clips it is reported on).

Records every action of the ``full`` set on training clips (seeds >= 10000: stop_and_go 10003 and
cruise 10002 at 15 fps, with each box's image motion), then replays ``lyapunov_timely`` over a grid
of the scene motion's jitter (``selection/scene_motion.py``) and V, under both schedulers, scored by
sAP50 with and without the consumer's flow forecast. Writes DIR/timely_utility.json and
DIR/timely_utility.md (the grid, means over the clips; the embedded defaults are marked).

    python benchmarks/calibrate_timely_utility.py --out benchmarks/results
"""

from __future__ import annotations

import itertools

import numpy as np
from timing import write_results
from training_clips import CLIPS, FPS, calibration_arguments, record_training_clips

from flowdet_plugin.experiments.forecasting import forecast_scores
from flowdet_plugin.forecast.consumer import ForecastSettings
from flowdet_plugin.replays.scoring import replay_records
from flowdet_plugin.selection import scene_motion
from flowdet_plugin.selection.config import TIMELY_V
from flowdet_plugin.selection.replay import with_actions
from flowdet_plugin.selection.selectors import TimelyLyapunovSelector

JITTERS = (0.0, 0.03, 0.06, 0.09, 0.12)
VS = (1.0, 3.0, 10.0)


def main() -> None:
    args = calibration_arguments(__doc__)
    full, profile, clips = record_training_clips(args.frames)
    names = [a.name for a in full.actions]
    grid = {}
    for jitter, V, scheduler in itertools.product(JITTERS, VS, ("fifo", "latest")):
        selection = full.with_V(V)
        scores = {"none": [], "flow": []}
        for recorded, gt in clips:
            rule = TimelyLyapunovSelector(selection.actions, selection.weights, jitter=jitter)
            _, records, dets = replay_records(
                recorded, selection, rule, profile=profile, capacity=300.0, fps=FPS, scheduler=scheduler
            )
            for kind in scores:
                s = forecast_scores(
                    recorded, records, dets, gt=gt, fps=FPS, settings=ForecastSettings(kind=kind), names=names
                )
                scores[kind].append(s["overall"]["sAP50"])
        grid[f"{jitter:g},{V:g},{scheduler}"] = {k: round(float(np.mean(v)), 4) for k, v in scores.items()}
    fixed = {}
    for i, name in enumerate(names):
        single = full.model_copy(update={"actions": [full.actions[i]]})
        for scheduler in ("fifo", "latest"):
            vals = {"none": [], "flow": []}
            for recorded, gt in clips:
                view = with_actions(recorded, [i])
                _, records, dets = replay_records(
                    view, single, name, profile=profile, capacity=300.0, fps=FPS, scheduler=scheduler
                )
                for kind in vals:
                    s = forecast_scores(
                        view, records, dets, gt=gt, fps=FPS, settings=ForecastSettings(kind=kind), names=[name]
                    )
                    vals[kind].append(s["overall"]["sAP50"])
            fixed[f"{name},{scheduler}"] = {k: round(float(np.mean(v)), 4) for k, v in vals.items()}
    where = ", ".join(f"{n} seed {s}" for n, s in CLIPS)
    results = {"clips": where, "fps": FPS, "grid": grid, "fixed": fixed, "defaults": [scene_motion.JITTER, TIMELY_V]}
    lines = [
        f"lyapunov_timely over the `full` set on training clips ({where}, {FPS:g} fps): mean sAP50 by jitter, V and "
        f"scheduler, without / with the flow forecast. Embedded: jitter {scene_motion.JITTER:g}, V {TIMELY_V:g}.",
        "",
        "| jitter | V | scheduler | sAP50 no forecast | sAP50 flow forecast |",
        "|---|---|---|---|---|",
    ]
    for key, v in grid.items():
        j, V, sch = key.split(",")
        mark = " (embedded)" if float(j) == scene_motion.JITTER and float(V) == TIMELY_V else ""
        lines.append(f"| {j}{mark} | {V} | {sch} | {v['none']} | {v['flow']} |")
    lines += [
        "",
        "Each action alone on the same clips:",
        "",
        "| action | scheduler | no forecast | flow |",
        "|---|---|---|---|",
    ]
    lines += [f"| {k.split(',')[0]} | {k.split(',')[1]} | {v['none']} | {v['flow']} |" for k, v in fixed.items()]
    write_results(args.out, "timely_utility", results, lines)


if __name__ == "__main__":
    main()
