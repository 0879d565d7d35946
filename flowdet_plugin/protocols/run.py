"""``flowdet test-scenarios SUITE``: every case x perception condition x seed of a suite, resumable, locally
or on Ray, into DIR/runs/ (one record and folder per run, as a sweep's), then suite.json, junit.xml and
report.html (and suite.md: the same in text).

The suite file is read once, at the start: every task carries its expanded case, and a file that
changed by the end is refused (``suite.check_unchanged``). Every option is checked against the suite and
the perception conditions before anything is created.
"""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.closedloop.functions import FUNCTION, function_from_ref, function_label, resolve_function
from flowdet_plugin.common.atomic import atomic_write_text
from flowdet_plugin.export.staging import output_lock
from flowdet_plugin.protocols.cases import expand
from flowdet_plugin.protocols.conditions import DELAYED, condition
from flowdet_plugin.protocols.results import (
    JUNIT,
    SUITE_COMMAND,
    SUITE_JSON,
    SUITE_MD,
    case_records,
    write_junit,
    write_suite_json,
)
from flowdet_plugin.protocols.suite import SuiteSource, check_unchanged, read_suite, select
from flowdet_plugin.protocols.summary import suite_markdown
from flowdet_plugin.protocols.task import closed_loop_config, task_spec
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET, action_set
from flowdet_plugin.selection.config import DEFAULT_POLICY, DppWeights
from flowdet_plugin.selection.controls import CONTROLS
from flowdet_plugin.selection.registry import SELECTORS, make_selector
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER
from flowdet_plugin.sweep.runner import check_backend, run_tasks
from scenarios.seeds import EVAL_SEED_MAX

OPTION_KEYS = ("actions", "scheduler", "platform", "fps", "compute")  # what every run of a suite shares
SUITE_FUNCTION = "suite"  # --function's name for the suite's own function


def _function(value: str, source: SuiteSource) -> tuple:
    """One ``--function``: ``suite`` (the suite's own) or a reference (``functions.function_from_ref``); resolved:
    (configuration, file location)."""
    if value == SUITE_FUNCTION:
        base = Path.cwd() if source.path is None else source.path.parent
        where = f"suite {source.spec.name}: function" if source.path is None else f"{source.path}: function"
        return resolve_function(source.spec.function, base=base, where=where)
    return function_from_ref(value, where=f"--function {value}", own=SUITE_FUNCTION)


def _detector(ref: str | None) -> tuple[str | None, str | None]:
    """``--detector``: a user's detector's digest (in every run key) and its file (beside, out of the key)."""
    if ref is None:
        return None, None
    from flowdet_plugin.detectors.user import keyed_detector

    return keyed_detector(ref, argument="--detector")


def resolve_functions(values: list[str] | None, source: SuiteSource) -> list[tuple[str, object, str | None]]:
    """(label, configuration, location) of each function a suite run puts in the loop (default: the suite's)."""
    values = values or [SUITE_FUNCTION]
    out = []
    for value in values:
        if values.count(value) > 1:
            raise ValueError(f"--function {value} is listed more than once")
        config, location = _function(value, source)
        label = function_label(config)
        if any(label == seen for seen, _, _ in out):
            raise ValueError(f"--function {value}: another function is named {label!r} too; rename one class or file")
        out.append((label, config, location))
    return out


def check_perceptions(perceptions: list[str], actions: str) -> None:
    """A ``ValueError`` naming the first perception condition that is not one, or names one listed before."""
    known = (*SELECTORS, *(a.name for a in action_set(actions)), *CONTROLS)
    seen: dict[tuple[str, str], str] = {}
    for p in perceptions:
        if p.endswith(":") or p.startswith(":"):
            raise ValueError(f"--perception {p}: a name on both sides of ':' ({DELAYED}:POLICY), or none")
        if condition(p)[1] not in known:
            raise ValueError(
                f"--perception {p}: not a policy; choose ground_truth, {DELAYED}[:POLICY], none or a policy "
                f"({', '.join(known)})"
            )
        if perceptions.count(p) > 1:
            raise ValueError(f"--perception {p} is listed more than once")
        same = seen.setdefault(condition(p), p)
        if same != p:
            raise ValueError(f"--perception {p} runs the same condition as {same}: list it once")


def _check_policies(perceptions: list[str], actions: str) -> None:
    """Each policy that runs can choose over ``actions`` (the trained REINFORCE policy only over the set it
    was trained on): a ``ValueError`` naming the pair, before any run."""
    for policy in dict.fromkeys(condition(p)[1] for p in perceptions):
        if policy not in CONTROLS:
            try:
                make_selector(policy, action_set(actions), DppWeights())
            except ValueError as err:
                raise ValueError(f"--perception {policy} with --actions {actions}: {err}") from None


def suite_tasks(
    suite: SuiteSource | str,
    *,
    cases: list[str] | None = None,
    perceptions: list[str] | None = None,
    seeds: list[int] | None = None,
    functions: list[str] | None = None,
    detector: str | None = None,
    detector_cost: str = "measured",
    actions: str = DEFAULT_ACTION_SET,
    scheduler: str = DEFAULT_SCHEDULER,
    platform: str = "measured-here",
    fps: float | None = None,
    compute: str | None = None,
) -> list[dict]:
    """The parameters of every run: each selected case under each function, perception condition and seed,
    checked (every option as the runs will read it) before any runs."""
    source = read_suite(suite) if isinstance(suite, str) else suite
    chosen = select(expand(source.spec), cases)
    perceptions = perceptions or [DEFAULT_POLICY]
    check_perceptions(perceptions, actions)
    bad = [s for s in seeds or [] if not 0 <= s <= EVAL_SEED_MAX]
    if bad:
        raise ValueError(f"--seed: suites evaluate on held-out seeds 0..{EVAL_SEED_MAX}, got {bad}")
    options = {"actions": actions, "scheduler": scheduler, "platform": platform, "fps": fps, "compute": compute}
    detector_digest, detector_location = _detector(detector)
    tasks = [
        {
            "kind": "protocol",
            "suite": source.spec.name,
            "case": case.name,
            "family": case.family,
            "function": label,
            "perception": p,
            "policy": condition(p)[1],
            "seed": seed,
            **options,
            "detector": detector_digest,
            **({"detector_cost": detector_cost} if detector_digest is not None else {}),
            "spec": task_spec(case, function, source.spec.actuator),
            "locations": {"function": location, "detector": detector_location},
        }
        for case in chosen
        for label, function, location in resolve_functions(functions, source)
        for p in perceptions
        for seed in (seeds or [None])
    ]
    for task in {t["perception"]: t for t in tasks}.values():
        closed_loop_config(task)  # a ValidationError naming the option (--fps 0, --fps 200)
    _check_policies(perceptions, actions)
    return tasks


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

    source = read_suite(suite_ref)
    tasks = suite_tasks(source, **selection)
    check_backend(backend, workers, address)
    with output_lock(Path(out)):
        keyed, counts, _ = run_tasks(
            tasks,
            out,
            backend=backend,
            workers=workers,
            address=address,
            command=SUITE_COMMAND,
            label=f"suite {source.spec.name}",
            kept=(SUITE_JSON, JUNIT, REPORT),
        )
        check_unchanged(source)
        cases = case_records(Path(out), keyed)
        data = write_suite_json(
            out,
            _header(source, tasks, selection),
            cases,
            timing={"wall_s": counts["wall_s"], "case_s": sum(c["time_s"] for c in cases)},
        )
        atomic_write_text(Path(out) / SUITE_MD, suite_markdown(data) + "\n")
        write_junit(out, data["suite"], cases)
    return {**data, "counts": counts}


def _header(source: SuiteSource, tasks: list[dict], selection: dict) -> dict:
    """suite.json's ``suite``: the suite, its file, the options every run shared and the selection (the case
    filter, perception conditions and seeds as given; ``filtered``: not every case of the suite ran)."""
    spec = source.spec
    return {
        "name": spec.name,
        "protocol": spec.protocol,
        "description": spec.description,
        "file": None if source.path is None else str(source.path),
        "sha256": source.digest,
        "function": FUNCTION.dump_python(spec.function, mode="json"),
        "functions": {t["function"]: t["spec"]["function"] for t in tasks},
        "options": {k: tasks[0][k] for k in OPTION_KEYS},
        "detector": tasks[0]["locations"]["detector"],
        "detector_cost": tasks[0].get("detector_cost"),
        "selection": {
            "cases": selection.get("cases"),
            "perceptions": list(dict.fromkeys(t["perception"] for t in tasks)),
            "functions": list(dict.fromkeys(t["function"] for t in tasks)),
            "seeds": selection.get("seeds"),
        },
        "filtered": len({t["case"] for t in tasks}) < len(expand(spec)),
    }
