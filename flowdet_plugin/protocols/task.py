"""One protocol case under one perception condition: run in a sweep worker, its artefacts into DIR/runs/KEY/.

The task carries its case whole (``params["spec"]``: the expanded case, the driving function with its code's
digest and the actuator, as the suite file read once at the start of the run gave them), so a worker never
reads the suite file: an edit to it during a run cannot reach a run already keyed. A user's function file is
read where it runs (``params["locations"]``, outside the key) and refused if its bytes changed. The
perception condition's name says what the function sees (``protocols/conditions.py``). A function that fails
(``contract.FunctionError``) fails its case with that reason (``outcome`` ``function error``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from flowdet_plugin.closedloop.actuator import ActuatorConfig
from flowdet_plugin.closedloop.functions import FUNCTION
from flowdet_plugin.closedloop.plot import plot_closed_loop
from flowdet_plugin.closedloop.runner import ClosedLoopConfig, run_closed_loop
from flowdet_plugin.detectors.user import task_detector
from flowdet_plugin.export.staging import staged_output_dir
from flowdet_plugin.protocols.conditions import condition
from flowdet_plugin.protocols.measure import decided_rule, measure
from flowdet_plugin.protocols.scoring import FUNCTION_ERROR, score
from flowdet_plugin.protocols.suite import ProtocolCase


def task_spec(case: ProtocolCase, function, actuator: ActuatorConfig) -> dict:
    """What a task carries of its case: the expanded case, the function under test (resolved: its code's digest
    set) and the actuator, as JSON data."""
    return {
        "case": case.model_dump(mode="json"),
        "function": FUNCTION.dump_python(function, mode="json"),
        "actuator": actuator.model_dump(mode="json"),
    }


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
        function=FUNCTION.validate_python(params["spec"]["function"]),
        actuator=ActuatorConfig.model_validate(params["spec"]["actuator"]),
        perception=perception,
        detector=task_detector(params),
        detector_cost=params.get("detector_cost", "measured"),
        render_process=render_process,
    )


def run_case(params: dict, out: Path, render_process: bool) -> tuple[dict, dict]:
    """The case's measured values and score (``result``), and its wall time (``timing``)."""
    t0 = time.perf_counter()
    case = ProtocolCase.model_validate(params["spec"]["case"])
    cfg = closed_loop_config(params, render_process=render_process)
    timing: dict = {}
    trace, summary = run_closed_loop(
        cfg,
        spec=case.scenario,
        decided=decided_rule(case),
        function_location=params["locations"]["function"],
        timing=timing,
    )
    summary["config"].pop("render_process")  # how it ran, not what: the trace is the same either way
    measured = measure(case, trace)
    if "function_error" in summary:
        verdict = {"band": None, "points": 0.0, "passed": False, "outcome": FUNCTION_ERROR}
    else:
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
        "function": params["function"],
        "perception": params["perception"],
        "function_error": summary.get("function_error"),
        **measured,
        **verdict,
        "summary": summary,
    }
    with staged_output_dir(out, overwrite=True, command="closed-loop") as stage:
        (stage / "trace.jsonl").write_text("".join(json.dumps(r) + "\n" for r in trace))
        plot_closed_loop(trace, stage / "closed_loop.png")
        (stage / "summary.json").write_text(json.dumps(result, indent=2) + "\n")
    return result, {"wall_s": round(time.perf_counter() - t0, 2), "frames": len(trace), **timing}
