"""``flowdet test-scenarios SUITE``: every case x perception condition x seed of a suite, resumable, locally
or on Ray, into DIR/runs/ (one record and folder per run, as a sweep's), then suite.json, junit.xml and
report.html (and suite.md: the same in text).
"""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_text
from flowdet_plugin.export.staging import output_lock
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.conditions import DELAYED, condition
from flowdet_plugin.protocols.results import JUNIT, SUITE_JSON, SUITE_MD, case_records, write_junit, write_suite_json
from flowdet_plugin.protocols.suite import load_suite, select
from flowdet_plugin.protocols.summary import suite_markdown
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY
from flowdet_plugin.selection.controls import CONTROLS
from flowdet_plugin.selection.registry import SELECTORS
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER
from flowdet_plugin.sweep.runner import check_backend, run_tasks
from scenarios.seeds import EVAL_SEED_MAX

COMMAND = "test-scenarios"


def suite_tasks(
    suite_ref: str,
    *,
    cases: list[str] | None = None,
    perceptions: list[str] | None = None,
    seeds: list[int] | None = None,
    actions: str = DEFAULT_ACTION_SET,
    scheduler: str = DEFAULT_SCHEDULER,
    platform: str = "measured-here",
    fps: float | None = None,
    compute: str | None = None,
) -> list[dict]:
    """The parameters of every run: each selected case under each perception condition and seed."""
    chosen = select(expand(load_suite(suite_ref)), cases)
    perceptions = perceptions or [DEFAULT_POLICY]
    repeated = [p for i, p in enumerate(perceptions) if p in perceptions[:i]]
    if repeated:
        raise ValueError(f"--perception {repeated[0]} is listed more than once")
    known = (*SELECTORS, *(a.name for a in action_set(actions)), *CONTROLS)
    unknown = [p for p in perceptions if condition(p)[1] not in known]
    if unknown:
        raise ValueError(
            f"--perception {unknown[0]}: not a policy; choose ground_truth, {DELAYED}[:POLICY], none or a policy "
            f"({', '.join(known)})"
        )
    bad = [s for s in seeds or [] if not 0 <= s <= EVAL_SEED_MAX]
    if bad:
        raise ValueError(f"--seed: suites evaluate on held-out seeds 0..{EVAL_SEED_MAX}, got {bad}")
    return [
        {
            "kind": "protocol",
            "scenario": suite_ref,
            "case": case.name,
            "family": case.family,
            "perception": p,
            "policy": condition(p)[1],
            "seed": seed,
            "actions": actions,
            "scheduler": scheduler,
            "platform": platform,
            "fps": fps,
            "compute": compute,
        }
        for case in chosen
        for p in perceptions
        for seed in (seeds or [None])
    ]


def run_suite(
    suite_ref: str,
    out: Path,
    *,
    backend: str = "local",
    workers: int = 2,
    address: str | None = None,
    **selection,
) -> dict:
    """Run (or resume) the suite's selected runs into ``out`` and write its results; returns suite.json's data
    plus the run counts."""
    from flowdet_plugin.report import REPORT

    suite = load_suite(suite_ref)
    tasks = suite_tasks(suite_ref, **selection)
    check_backend(backend, workers, address)
    with output_lock(Path(out)):
        keyed, counts, _ = run_tasks(
            tasks,
            out,
            backend=backend,
            workers=workers,
            address=address,
            command=COMMAND,
            label=f"suite {suite.name}",
            stale=(JUNIT, SUITE_JSON, SUITE_MD, REPORT),
        )
        cases = case_records(Path(out), keyed)
        header = {"name": suite.name, "protocol": suite.protocol, "function": suite.function.model_dump()}
        timing = {"wall_s": counts["wall_s"], "case_s": sum(c["time_s"] for c in cases)}
        data = write_suite_json(out, header, cases, timing=timing)
        atomic_write_text(Path(out) / SUITE_MD, suite_markdown(data) + "\n")
        write_junit(out, suite.name, cases)
    return {**data, "counts": counts}
