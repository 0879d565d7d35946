"""Benchmark of sweeps: the same 40 short runs locally with 1 and 2 workers and on Ray with 2 (target: 2
local workers <= 0.6x of 1), and the local ones at a baseline commit in the same run.

40 runs = stop_and_go x 20 held-out seeds x {odn, lyapunov}, ``--frames`` frames each at 320x192.
Each configuration starts from an empty results folder and runs in a fresh process (the baseline's
from its source tree, unpacked by ``git archive``, with this venv); the per-run results of all are
checked identical. Writes DIR/sweep.json and DIR/sweep.md with the CPU share the hypervisor stole.

    python benchmarks/bench_sweep.py --out benchmarks/results [--baseline b4eedfe]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from timing import unpack_commit, write_results

from flowdet_plugin.common.machine import StealMeter, machine_info

ROOT = Path(__file__).resolve().parent.parent
CONFIGURATIONS = [("local", 1), ("local", 2), ("ray", 2)]
BASELINE_CONFIGURATIONS = [("local", 1), ("local", 2)]
SWEEP = """
import json, sys
from flowdet_plugin.sweep.runner import run_sweep
from flowdet_plugin.sweep.spec import SweepSpec
spec = SweepSpec(name="bench", scenarios=["stop_and_go"], seeds=list(range(100, 120)), policies=["odn", "lyapunov"],
                 frames=int(sys.argv[3]), size="320x192")
print(json.dumps(run_sweep(spec, sys.argv[4], sys.argv[1], workers=int(sys.argv[2]))["counts"]["wall_s"]))
"""


def sweep(tree: Path, backend: str, workers: int, frames: int, out: Path) -> tuple[float, dict]:
    """The sweep's wall time [s] with the code of ``tree``, and its per-run results by their parameters."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    done = subprocess.run(
        [sys.executable, "-c", SWEEP, backend, str(workers), str(frames), str(out)],
        cwd=tree,
        env=env,
        check=True,
        capture_output=True,
        text=True,
    )
    wall = float(done.stdout.strip().splitlines()[-1])
    records = [json.loads(p.read_text()) for p in (out / "runs").glob("*.json")]
    return wall, {json.dumps(r["params"], sort_keys=True): r["result"] for r in records}


def _name(backend: str, workers: int) -> str:
    return f"{backend}, {workers} worker{'s' if workers > 1 else ''}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--baseline", default="b4eedfe", help="commit to compare with (default: before issue 17)")
    args = parser.parse_args()
    steal = StealMeter()
    walls, baseline_walls, results, baseline_results = {}, {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = unpack_commit(args.baseline, ROOT, tmp)
        for backend, workers in CONFIGURATIONS:
            name = _name(backend, workers)
            walls[name], results[name] = sweep(ROOT, backend, workers, args.frames, tmp / f"{backend}{workers}")
            if (backend, workers) in BASELINE_CONFIGURATIONS:
                baseline_walls[name], baseline_results[name] = sweep(
                    base, backend, workers, args.frames, tmp / f"baseline-{backend}{workers}"
                )
    reference = next(iter(results.values()))
    identical = all(r == reference for r in results.values())
    same_as_baseline = all(r == reference for r in baseline_results.values())  # how a run ran is not in its result
    one, two = walls["local, 1 worker"], walls["local, 2 workers"]
    data = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "runs": 40,
        "frames": args.frames,
        "baseline": args.baseline,
        "wall_s": walls,
        "baseline_wall_s": baseline_walls,
        "ratio_2_over_1": round(two / one, 3),
        "speedup_over_baseline": {k: round(baseline_walls[k] / walls[k], 2) for k in baseline_walls},
        "identical_results": identical,
        "results_same_as_baseline": same_as_baseline,
    }
    lines = [
        f"Sweep of {data['runs']} runs ({args.frames} frames each, 320x192); baseline = commit `{args.baseline}` in "
        f"the same run; CPU stolen by the hypervisor: {100 * (data['machine']['cpu_stolen_fraction'] or 0):.0f}%.",
        "",
        "| backend | baseline wall s | wall s | speed-up |",
        "|---|---|---|---|",
        *[
            f"| {k} | {baseline_walls.get(k, '-')} | {v} | {data['speedup_over_baseline'].get(k, '-')}"
            + ("x |" if k in baseline_walls else " |")
            for k, v in walls.items()
        ],
        "",
        f"Local, 2 workers / 1 worker: **{data['ratio_2_over_1']}** (target <= 0.6); per-run results identical across "
        f"all three: {identical}; the same as the baseline's: {same_as_baseline}.",
    ]
    write_results(args.out, "sweep", data, lines)


if __name__ == "__main__":
    main()
