"""What rendering once saves: ``flowdet run`` / ``compare`` on a recorded clip against the same on a render.

Renders stop_and_go (seed 3, ``--frames``) once with ``flowdet render``, then times, as fresh
``flowdet`` processes, ``--repeats`` times in turn: ``run`` on the scenario and ``run --clip``;
``compare`` on the scenario and ``compare --clip``. The table gives median wall times [s] and the
ratio, the render's own time, and whether the clip runs wrote the live runs' ``frames.jsonl`` and
``compare.json`` policies.

    python benchmarks/bench_clip_source.py --out benchmarks/results [--frames 150] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
from pathlib import Path

from bench_run import ROOT, flowdet
from timing import write_results

from flowdet_plugin.common.machine import StealMeter, machine_info


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--frames", type=int, default=150)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    steal = StealMeter()
    frames = ["--frames", str(args.frames)]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        render_s = flowdet(ROOT, ["render", "stop_and_go", "--seed", "3", *frames, "--out", str(work / "clip")])
        clip = ["--clip", str(work / "clip")]
        live = ["stop_and_go", "--seed", "3", *frames]
        commands = {
            "run, rendering": ["run", *live, "--out", str(work / "run_live")],
            "run --clip": ["run", *clip, "--out", str(work / "run_clip")],
            "compare, rendering": ["compare", *live, "--out", str(work / "cmp_live")],
            "compare --clip": ["compare", *clip, "--out", str(work / "cmp_clip")],
        }
        times: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.repeats):
            for name, argv in commands.items():
                times[name].append(flowdet(ROOT, [*argv, "--overwrite"]))
        same_run = (work / "run_live" / "frames.jsonl").read_bytes() == (
            work / "run_clip" / "frames.jsonl"
        ).read_bytes()
        policies = [json.loads((work / d / "compare.json").read_text())["policies"] for d in ("cmp_live", "cmp_clip")]
    medians = {name: round(statistics.median(v), 2) for name, v in times.items()}
    lines = [
        f"# Recorded clip as a source: stop_and_go seed 3, {args.frames} frames, 640x384",
        "",
        f"`flowdet render` once: {render_s:.2f} s. Medians of {args.repeats} fresh processes each, in turn; "
        f"CPU stolen: {steal.fraction()}.",
        "",
        "| command | on the render [s] | on the clip [s] | ratio |",
        "|---|---|---|---|",
    ]
    for cmd in ("run", "compare"):
        a, b = medians[f"{cmd}, rendering"], medians[f"{cmd} --clip"]
        lines.append(f"| `flowdet {cmd}` | {a} | {b} | {a / b:.2f}x |")
    lines += [
        "",
        f"Same `frames.jsonl` (run): {same_run}; same `compare.json` policies: {policies[0] == policies[1]}.",
    ]
    data = {
        "machine": {**machine_info(), "cpu_stolen_fraction": steal.fraction()},
        "frames": args.frames,
        "render_s": round(render_s, 2),
        "wall_s": times,
        "median_s": medians,
        "same_frames_jsonl": same_run,
        "same_compare": policies[0] == policies[1],
    }
    write_results(args.out, "clip_source", data, lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
