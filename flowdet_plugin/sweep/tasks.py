"""One run of a sweep, executed in a worker: its artefacts into DIR/runs/KEY/, its record returned.

The record holds the parameters and the deterministic result (scores, queue, decisions; with the
``model`` latency the same on every machine and backend); wall-clock figures sit apart under
``timing``, so runs from different backends compare equal on ``result``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from flowdet_plugin.export.staging import staged_output_dir
from flowdet_plugin.report import report_beside

TIMING_KEYS = ("wall_ms_per_frame", "frames_per_second")
RUN_KEYS = (
    "scenario",
    "seed",
    "policy",
    "V",
    "platform_scale",
    "frames",
    "fps",
    "scheduler",
    "platform",
    "actions",
    "compute",
)


def _split_timing(summary: dict) -> tuple[dict, dict]:
    return {k: v for k, v in summary.items() if k not in TIMING_KEYS}, {
        k: summary[k] for k in TIMING_KEYS if k in summary
    }


def _open_loop(params: dict, out: Path, render_process: bool) -> tuple[dict, dict]:
    from flowdet_plugin.detectors.user import task_detector
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.runs.run import run_scenario

    cfg = RunConfig(
        **{k: params[k] for k in (*RUN_KEYS, "size")},
        detector=task_detector(params),
        video=False,
        render_process=render_process,
    )
    result, timing = _split_timing(run_scenario(cfg, out, overwrite=True))
    result["config"].pop("render_process")  # how it ran, not what: the result is the same either way
    return result, timing


def _closed_loop(params: dict, out: Path, render_process: bool) -> tuple[dict, dict]:
    from flowdet_plugin.closedloop.criteria import evaluate, measure
    from flowdet_plugin.closedloop.functions import FUNCTION
    from flowdet_plugin.closedloop.plot import plot_closed_loop
    from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
    from flowdet_plugin.detectors.user import task_detector
    from scenarios.catalogue import load_scenario

    t0 = time.perf_counter()
    function = {} if params.get("function") is None else {"function": FUNCTION.validate_python(params["function"])}
    cfg = ClosedLoopConfig(
        **{k: params[k] for k in RUN_KEYS}, **function, detector=task_detector(params), render_process=render_process
    )
    timing: dict = {}
    location = params.get("locations", {}).get("function")
    trace, summary = run_closed_loop(cfg, function_location=location, timing=timing)
    summary["config"].pop("render_process")  # how it ran, not what: the trace is the same either way
    measured = measure(trace, summary)
    criteria = load_scenario(params["scenario"]).criteria
    results = [r.to_record() for r in evaluate(criteria, measured)] if criteria is not None else []
    result = {**summary, "measured": measured, "criteria": results, "passed": all(r["passed"] for r in results)}
    with staged_output_dir(out, overwrite=True, command="closed-loop") as stage:
        (stage / "trace.jsonl").write_text("".join(json.dumps(r) + "\n" for r in trace))
        plot_closed_loop(trace, stage / "closed_loop.png")
        (stage / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
        report_beside(stage)
    return result, {"wall_s": round(time.perf_counter() - t0, 2), **timing}


def _protocol_case(params: dict, out: Path, render_process: bool) -> tuple[dict, dict]:
    from flowdet_plugin.protocols.task import run_case

    return run_case(params, out, render_process)


def execute(params: dict, out: str, cores: int = 1) -> dict:
    """Run one task on ``cores`` cores of its own; raises whatever the run raises (the caller records it).

    With two or more the world (simulation + renderer) runs in a second process beside perception; with
    one it would only compete with it."""
    start = time.perf_counter()
    runner = {"run": _open_loop, "closed_loop": _closed_loop, "protocol": _protocol_case}[params["kind"]]
    result, timing = runner(params, Path(out), cores >= 2)
    return {
        "params": params,
        "status": "ok",
        "result": result,
        "timing": {**timing, "task_s": round(time.perf_counter() - start, 2)},
    }
