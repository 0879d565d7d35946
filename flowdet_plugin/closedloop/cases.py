"""Scenario-test cases from a sweep folder's run records: what the JUnit file and the report list."""

from __future__ import annotations

from pathlib import Path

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


def case_failed(case: dict) -> bool:
    return case["error"] is not None or not all(r["passed"] for r in case["results"])
