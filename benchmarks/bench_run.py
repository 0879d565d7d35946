"""Speed of ``flowdet run`` and of one closed-loop scenario test, against a baseline commit in the same run.

Each configuration is run as a user runs it (a fresh ``flowdet`` process), ``--repeats`` times in
turn; the table gives medians:

- ``flowdet run stop_and_go`` (all 570 frames, every sensor effect, the video on) at 640x384 and
  320x192: in one process (``--one-process``) and with the render process (the default); frames/s of
  the frame loop (``summary.json``) and the command's wall time end to end;
- ``flowdet test-scenarios lead_brake --seed 1 --policy lyapunov`` (one closed-loop run, 22 s of
  scenario): the run's own wall time (its sweep record) and the real-time factor;
- the same commands at ``--baseline`` (a commit before this work, unpacked by ``git archive`` into a
  temporary folder, with this venv), so the ratios compare runs on the same machine at the same time;
- the wall time per stage (ms per frame, in whichever process the stage ran: with the render process
  they overlap, so they add up to more than the wall time of a frame), and whether the render process
  wrote the same ``frames.jsonl`` as one process, and both the same as the baseline.

    python benchmarks/bench_run.py --out benchmarks/results [--repeats 3] [--baseline b4eedfe]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from timing import unpack_commit, write_results

from flowdet_plugin.common.machine import StealMeter, machine_info

ROOT = Path(__file__).resolve().parent.parent
SIZES = ("640x384", "320x192")
SCENARIO_S = 22.0  # lead_brake's duration [s]
LAUNCH = "import sys; from flowdet_plugin.cli import main; sys.exit(main(sys.argv[1:]))"


def flowdet(tree: Path, args: list[str]) -> float:
    """Run ``flowdet ARGS`` from the source tree ``tree``; its wall time [s]."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", LAUNCH, *args], cwd=tree, env=env, check=True, capture_output=True)
    return time.perf_counter() - start


def run_once(tree: Path, size: str, one_process: bool, out: Path) -> dict:
    args = ["run", "stop_and_go", "--size", size, "--out", str(out), "--overwrite"]
    wall = flowdet(tree, args + (["--one-process"] if one_process else []))
    summary = json.loads((out / "summary.json").read_text())
    return {"wall_s": wall, "fps": summary["frames_per_second"], "stages": summary["wall_ms_per_frame"]}


def closed_loop_once(tree: Path, out: Path) -> dict:
    wall = flowdet(tree, ["test-scenarios", "lead_brake", "--seed", "1", "--policy", "lyapunov", "--out", str(out)])
    (record,) = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    return {"wall_s": wall, "run_s": record["timing"]["wall_s"]}


def median(rows: list[dict], key: str) -> float:
    return round(statistics.median(r[key] for r in rows), 2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", default="b4eedfe", help="commit to compare with (default: before issue 17)")
    args = parser.parse_args()
    steal = StealMeter()
    configs = [(size, mode) for size in SIZES for mode in ("baseline", "one process", "render process")]
    runs: dict = {f"{size}, {mode}": [] for size, mode in configs}
    loops: dict = {"baseline": [], "now": []}
    identical = baseline_identical = True
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = unpack_commit(args.baseline, ROOT, tmp)
        for r in range(args.repeats):
            for size, mode in configs:
                tree = base if mode == "baseline" else ROOT
                out = tmp / f"{size}-{mode.replace(' ', '_')}-{r}"
                runs[f"{size}, {mode}"].append(run_once(tree, size, mode == "one process", out))
                print(f"repeat {r}: {size}, {mode}: {runs[f'{size}, {mode}'][-1]['fps']} frames/s", flush=True)
            for size in SIZES:
                old, one, two = (
                    (tmp / f"{size}-{m}-{r}" / "frames.jsonl").read_bytes()
                    for m in ("baseline", "one_process", "render_process")
                )
                identical &= one == two
                baseline_identical &= old == one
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
        "frames_identical_to_baseline": baseline_identical,
    }
    write_results(args.out, "run", data, report(data))


def report(data: dict) -> list[str]:
    run, loop = data["run"], data["closed_loop"]
    lines = [
        f"`flowdet run stop_and_go` (570 frames, video on) and one closed-loop `lead_brake` run; medians of "
        f"{data['repeats']} runs each, baseline = commit `{data['baseline']}` in the same run; CPU stolen by the "
        f"hypervisor: {data['machine']['cpu_stolen_fraction']}.",
        "",
        "| camera | baseline frames/s | one process | render process | ratio to baseline "
        "| command wall s (baseline / now) |",
        "|---|---|---|---|---|---|",
    ]
    for size in SIZES:
        b, o, p = (run[f"{size}, {m}"] for m in ("baseline", "one process", "render process"))
        lines.append(
            f"| {size} | {b['fps']} | {o['fps']} | **{p['fps']}** | {round(p['fps'] / b['fps'], 2)}x "
            f"| {b['wall_s']} / {p['wall_s']} |"
        )
    b, n = loop["baseline"], loop["now"]
    lines += [
        "",
        f"Closed loop (`flowdet test-scenarios lead_brake --seed 1 --policy lyapunov`, {SCENARIO_S:g} s of scenario): "
        f"the run {b['run_s']} s -> **{n['run_s']} s** ({round(SCENARIO_S / n['run_s'], 2)}x real time; baseline "
        f"{round(SCENARIO_S / b['run_s'], 2)}x), the command {b['wall_s']} s -> {n['wall_s']} s.",
        "",
        f"`frames.jsonl` with the render process identical to one process's: {data['render_process_frames_identical']};"
        f" identical to the baseline's (the same frames, detections, decisions and scores): "
        f"{data['frames_identical_to_baseline']}.",
        "",
        "Wall time per stage [ms per frame] (render process: the world's stages and this process's overlap):",
        "",
    ]
    keys = [f"{size}, {m}" for size in SIZES for m in ("one process", "render process")]
    stages = sorted({s for k in keys for r in run[k]["all"] for s in r["stages"]}, key=_stage_order)
    lines += ["| stage | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
    for stage in stages:
        cells = [str(round(statistics.median(r["stages"].get(stage, 0.0) for r in run[k]["all"]), 2)) for k in keys]
        lines.append(f"| {stage} | " + " | ".join(cells) + " |")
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
