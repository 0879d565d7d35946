"""Speed of ``flowdet run`` and of one closed-loop scenario test, exact against float32-native numerics and against a
baseline commit in the same run, and the range probe of each detector at its per-frame cost.

Each configuration is run as a user runs it (a fresh ``flowdet`` process), ``--repeats`` times in
turn; the tables give medians:

- ``flowdet run stop_and_go`` (all 570 frames, every sensor effect, the video on) at 640x384 and
  320x192: exact numerics in one process (``--one-process``) and with the render process (the default), and
  float32-native numerics (``--latency measured``: the float32 network as deployed, the time it takes charged to
  the queue); frames/s of the frame loop (``summary.json``) and the command's wall time end to end;
- the same runs at ``--baseline`` (the release before this work, unpacked by ``git archive`` into a temporary
  folder, with this venv), exact and native, so the ratios compare runs on the same machine at the same time;
- ``flowdet test-scenarios lead_brake --seed 1 --policy lyapunov`` (one closed-loop run, 22 s of
  scenario): the run's own wall time (its sweep record) and the real-time factor, now and at the baseline;
- the wall time per stage (ms per frame, in whichever process the stage ran: with the render process
  they overlap, so they add up to more than the wall time of a frame), and whether the render process
  wrote the same ``frames.jsonl`` as one process;
- the range probe (``training/detection_range.py``, held-out seeds ``--range-seeds``) of each detector with its
  median forward pass [ms] (one thread, a 640x384 camera frame), exact and native.

    python benchmarks/bench_run.py --out benchmarks/results [--repeats 3] [--baseline 5dddd60]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import median_ms, unpack_commit, write_results

from flowdet_plugin.common.machine import StealMeter, machine_info

ROOT = Path(__file__).resolve().parent.parent
SIZES = ("640x384", "320x192")
MODES = ("baseline exact", "baseline native", "exact, one process", "exact", "native")
SCENARIO_S = 22.0  # lead_brake's duration [s]
LAUNCH = "import sys; from flowdet_plugin.cli import main; sys.exit(main(sys.argv[1:]))"
RANGE_DETECTORS = (("tiny", (480, 288)), ("tiny", (640, 384)), ("tiny", (800, 480)), ("complex", None))


def flowdet(tree: Path, args: list[str]) -> float:
    """Run ``flowdet ARGS`` from the source tree ``tree``; its wall time [s]."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", LAUNCH, *args], cwd=tree, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def run_once(tree: Path, size: str, mode: str, out: Path) -> dict:
    args = ["run", "stop_and_go", "--size", size, "--out", str(out), "--overwrite"]
    args += ["--one-process"] if mode.endswith("one process") else []
    args += ["--latency", "measured"] if mode.endswith("native") else []
    wall = flowdet(tree, args)
    summary = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "fps": summary["frames_per_second"], "stages": summary["wall_ms_per_frame"]}


def closed_loop_once(tree: Path, out: Path) -> dict:
    wall = flowdet(tree, ["test-scenarios", "lead_brake", "--seed", "1", "--policy", "lyapunov", "--out", str(out)])
    (record,) = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    return {"wall_s": wall, "run_s": record["timing"]["wall_s"]}


def median(rows: list[dict], key: str) -> float:
    return round(statistics.median(r[key] for r in rows), 2)


def range_probes(seeds: tuple[int, ...]) -> list[dict]:
    """Each of ``RANGE_DETECTORS``: its range probe (exact numerics) and its forward pass, exact and native [ms]."""
    import torch

    from flowdet_plugin.common.processes import native_threads
    from flowdet_plugin.detectors.model import load_detector
    from flowdet_plugin.training.detection_range import detection_ranges

    frame = np.random.default_rng(0).integers(0, 255, (384, 640, 3), dtype=np.uint8)
    detectors, costs = [], []
    for name, size in RANGE_DETECTORS:
        exact, native = (load_detector(name, "cpu", numerics=n).at_input_size(size) for n in ("exact", "native"))
        detectors.append(exact)
        cost = {
            n: median_ms(lambda d=d: d.raw_outputs(d.prepare(frame)[None]), repeats=30)
            for n, d in (("exact", exact), ("native", native))
        }
        net64, x64 = copy.deepcopy(native.net).double(), native.to_tensor(native.prepare(frame)[None]).double()
        with native_threads(1), torch.inference_mode():
            cost["float64"] = median_ms(lambda: net64(x64), repeats=30)  # the baseline's exact numerics
        costs.append(cost)
    curves = detection_ranges(detectors, seeds=seeds)
    return [
        {
            "detector": d.name,
            "forward_ms": cost,
            "first_detected_median_m": curve.median_first_detected_m(),
            "range_90_m": curve.range_at_rate(0.9),
        }
        for d, cost, curve in zip(detectors, costs, curves)
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", default="5dddd60", help="commit to compare with (default: before issue 40)")
    parser.add_argument("--range-seeds", default="1:9", help="held-out seeds of the range probe, A:B (B excluded)")
    args = parser.parse_args()
    lo, hi = (int(x) for x in args.range_seeds.split(":"))
    steal = StealMeter()
    runs: dict = {f"{size}, {mode}": [] for size in SIZES for mode in MODES}
    loops: dict = {"baseline": [], "now": []}
    identical = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = unpack_commit(args.baseline, ROOT, tmp)
        for r in range(args.repeats):
            for size in SIZES:
                for mode in MODES:
                    out = tmp / f"{size}-{mode.replace(' ', '_').replace(',', '')}-{r}"
                    runs[f"{size}, {mode}"].append(
                        run_once(base if mode.startswith("baseline") else ROOT, size, mode, out)
                    )
                    print(f"repeat {r}: {size}, {mode}: {runs[f'{size}, {mode}'][-1]['fps']} frames/s", flush=True)
                one, two = (
                    (tmp / f"{size}-{m}-{r}" / "frames.jsonl").read_bytes() for m in ("exact_one_process", "exact")
                )
                identical &= one == two
            for name, tree in (("baseline", base), ("now", ROOT)):
                loops[name].append(closed_loop_once(tree, tmp / f"closed-{name}-{r}"))
                print(f"repeat {r}: closed loop, {name}: {loops[name][-1]}", flush=True)
    data = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "baseline": args.baseline,
        "repeats": args.repeats,
        "run": {k: {"fps": median(v, "fps"), "wall_s": median(v, "wall_s"), "all": v} for k, v in runs.items()},
        "closed_loop": {
            k: {"run_s": median(v, "run_s"), "wall_s": median(v, "wall_s"), "all": v} for k, v in loops.items()
        },
        "render_process_frames_identical": identical,
        "range_seeds": [lo, hi],
        "range_probe": range_probes(tuple(range(lo, hi))),
    }
    write_results(args.out, "run", data, report(data))


def report(data: dict) -> list[str]:
    run, loop = data["run"], data["closed_loop"]
    lines = [
        f"`flowdet run stop_and_go` (570 frames, every sensor effect, video on) and one closed-loop `lead_brake` run; "
        f"medians of {data['repeats']} runs each, baseline = commit `{data['baseline']}` in the same run; native = "
        f"`--latency measured` (the float32 network); CPU stolen by the hypervisor: "
        f"{data['machine']['cpu_stolen_fraction']}.",
        "",
        "| camera | baseline exact | baseline native | exact, one process | **exact** | native "
        "| exact / baseline exact | exact / baseline native | command wall s (baseline exact / exact) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for size in SIZES:
        f = {m: run[f"{size}, {m}"]["fps"] for m in MODES}
        lines.append(
            f"| {size} | {f['baseline exact']} | {f['baseline native']} | {f['exact, one process']} | **{f['exact']}** "
            f"| {f['native']} | {round(f['exact'] / f['baseline exact'], 2)}x "
            f"| {round(f['exact'] / f['baseline native'], 2)}x "
            f"| {run[f'{size}, baseline exact']['wall_s']} / {run[f'{size}, exact']['wall_s']} |"
        )
    b, n = loop["baseline"], loop["now"]
    lines += [
        "",
        f"Closed loop (`flowdet test-scenarios lead_brake --seed 1 --policy lyapunov`, {SCENARIO_S:g} s of scenario): "
        f"the run {b['run_s']} s -> **{n['run_s']} s** ({round(SCENARIO_S / n['run_s'], 2)}x real time; baseline "
        f"{round(SCENARIO_S / b['run_s'], 2)}x), the command {b['wall_s']} s -> {n['wall_s']} s.",
        "",
        "`frames.jsonl` with the render process identical to one process's: "
        f"{data['render_process_frames_identical']}.",
        "",
        "Wall time per stage [ms per frame] (render process: the world's stages and this process's overlap):",
        "",
    ]
    keys = [f"{size}, {m}" for size in SIZES for m in MODES]
    stages = sorted({s for k in keys for r in run[k]["all"] for s in r["stages"]}, key=_stage_order)
    lines += ["| stage | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for stage in stages:
        cells = [str(round(statistics.median(r["stages"].get(stage, 0.0) for r in run[k]["all"]), 2)) for k in keys]
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
    lo, hi = data["range_seeds"]
    lines += [
        "",
        f"Range probe (a stationary car closed on at 80 km/h from 200 m, held-out seeds {lo}-{hi - 1}, exact numerics, "
        "c_th 0.5) and the forward pass on one thread [ms]:",
        "",
        "| detector | first detected, median [m] | detected in >= 90 % of frames up to [m] | forward exact [ms] "
        "| float32 native [ms] | float64 (the baseline's exact) [ms] | exact / float64 |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in data["range_probe"]:
        lines.append(
            f"| {row['detector']} | {row['first_detected_median_m']} | {row['range_90_m']:g} "
            f"| {row['forward_ms']['exact']} | {row['forward_ms']['native']} | {row['forward_ms']['float64']} "
            f"| {round(row['forward_ms']['exact'] / row['forward_ms']['float64'], 2)}x |"
        )
    return lines


STAGE_ORDER = (
    "setup",
    "simulation",
    "render",
    "ground_truth",
    "ground_truth_flow",
    "sensor_effects",
    "perception",
    "consumer_motion",
    "scoring_and_writing",
    "video",
    "streaming_scores",
)


def _stage_order(stage: str) -> int:
    return STAGE_ORDER.index(stage) if stage in STAGE_ORDER else len(STAGE_ORDER)


if __name__ == "__main__":
    main()
