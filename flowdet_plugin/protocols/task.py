"""One protocol case under one perception condition: run in a sweep worker, its artefacts into DIR/runs/KEY/.

The task carries its case whole (``params["spec"]``: the expanded case and the suite's driving function,
as the suite file read once at the start of the run gave them), so a worker never reads the suite
file: an edit to it during a run cannot reach a run already keyed. The perception condition's name
says what the function sees (``protocols/conditions.py``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from flowdet_plugin.closedloop.function import FunctionConfig
from flowdet_plugin.closedloop.plot import plot_closed_loop
from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
from flowdet_plugin.export.staging import staged_output_dir
from flowdet_plugin.protocols.conditions import condition
from flowdet_plugin.protocols.measure import decided_rule, measure
from flowdet_plugin.protocols.scoring import score
from flowdet_plugin.protocols.suite import ProtocolCase


def task_spec(case: ProtocolCase, function: FunctionConfig) -> dict:
    """What a task carries of its case: the expanded case and the function under test, as JSON data."""
    return {"case": case.model_dump(mode="json"), "function": function.model_dump(mode="json")}


def closed_loop_config(params: dict, *, render_process: bool = True) -> ClosedLoopConfig:
    """The closed-loop settings of a task (validated: a bad option fails here, before any run starts)."""
    perception, policy = condition(params["perception"])
    return ClosedLoopConfig(
        scenario=params["case"],
        seed=params["seed"],
        policy=policy,
        actions=params["actions"],
        scheduler=params["scheduler"],
        platform=params["platform"],
        fps=params["fps"],
        compute=params["compute"],
        function=FunctionConfig.model_validate(params["spec"]["function"]),
        perception=perception,
        render_process=render_process,
    )


def run_case(params: dict, out: Path, render_process: bool) -> tuple[dict, dict]:
    """The case's measured values and score (``result``), and its wall time (``timing``)."""
    t0 = time.perf_counter()
    case = ProtocolCase.model_validate(params["spec"]["case"])
    cfg = closed_loop_config(params, render_process=render_process)
    trace, summary = run_closed_loop(cfg, spec=case.scenario, decided=decided_rule(case))
    summary["config"].pop("render_process")  # how it ran, not what: the trace is the same either way
    measured = measure(case, trace)
    verdict = score(
        case.scoring,
        case.params["relative_kmh"],
        measured["impact_speed_kmh"],
        speed_reduction_kmh=measured["speed_reduction_kmh"],
        end=measured["end"],
    )
    result = {
        "name": case.name,
        "family": case.family,
        "cell": case.cell,
        "params": case.params,
        "perception": params["perception"],
        **measured,
        **verdict,
        "summary": summary,
    }
    with staged_output_dir(out, overwrite=True, command="closed-loop") as stage:
        (stage / "trace.jsonl").write_text("".join(json.dumps(r) + "\n" for r in trace))
        plot_closed_loop(trace, stage / "closed_loop.png")
        (stage / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    return result, {"wall_s": round(time.perf_counter() - t0, 2), "frames": len(trace)}
