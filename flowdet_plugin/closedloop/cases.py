"""Scenario-test cases from a sweep folder's run records: what the JUnit file and the report list."""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.closedloop.criteria import outcome, record_outcome, skip_reasons
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER
from flowdet_plugin.sweep.store import RunStore


def case_name(params: dict) -> str:
    """``policy[seed=S]``, with the scheduler when it is not the default: one case of a scenario."""
    scheduler = "" if params["scheduler"] == DEFAULT_SCHEDULER else f",{params['scheduler']}"
    return f"{params['policy']}[seed={params['seed']}{scheduler}]"


def scenario_cases(out: Path, keys: list[str]) -> list[dict]:
    """One case per run key: scenario, name, key, time_s, results (criterion records), error (str | None).

    A key without a record (a run not yet done) is left out."""
    store, cases = RunStore(out), []
    for key in keys:
        rec = store.record(key)
        if rec is None:
            continue
        params = rec["params"]
        ok = rec["status"] == "ok"
        cases.append(
            {
                "scenario": params["scenario"],
                "name": case_name(params),
                "key": key,
                "time_s": rec["timing"]["task_s"] if ok else 0.0,
                "results": rec["result"]["criteria"] if ok else [],
                "error": None if ok else rec["error"] + "\n" + rec.get("traceback", ""),
            }
        )
    return cases


def case_outcome(case: dict) -> str:
    """'error' (the run raised), 'failed', 'skipped' (a criterion not measured, none failed) or 'passed'."""
    return "error" if case["error"] is not None else outcome(case["results"])


def case_line(case: dict) -> str:
    """'pass', 'FAIL <criteria>', 'SKIP <criterion (why)>' or 'ERROR': one case's verdict on a line."""
    result = case_outcome(case)
    if result == "failed":
        return "FAIL " + ", ".join(r["name"] for r in case["results"] if record_outcome(r) == "failed")
    if result == "skipped":
        return "SKIP " + skip_reasons(case["results"])
    return {"error": "ERROR", "passed": "pass"}[result]
