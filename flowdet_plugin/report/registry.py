"""Which page a folder gets: one builder per flowdet command (``PAGES``), and the two commands whose folders
hold either kind of result (a closed-loop case of a scenario test or of a protocol suite; scenario tests or
a suite run)."""

from __future__ import annotations

from pathlib import Path

from flowdet_plugin.protocols.results import SUITE_COMMAND, SUITE_JSON
from flowdet_plugin.report.pages import (
    case_page,
    compare_page,
    experiment_page,
    read_json,
    run_page,
    sweep_page,
    tests_page,
)
from flowdet_plugin.report.suite import protocol_case_page, suite_page


def closed_loop_page(folder: Path) -> tuple[str, dict]:
    """A closed-loop folder: a scenario test's case (``case_page``), or a protocol suite's case (its summary.json
    holds a band and no criteria: ``suite.protocol_case_page``)."""
    summary = read_json(folder / "summary.json")
    if "criteria" not in summary and "band" in summary:
        return protocol_case_page(folder)
    return case_page(folder)


def is_suite_folder(folder: Path) -> bool:
    """Whether a ``test-scenarios`` folder holds a protocol suite's run: suite.json and no aggregate.json."""
    return not (folder / "aggregate.json").exists() and (folder / SUITE_JSON).is_file()


def scenario_tests_page(folder: Path) -> tuple[str, dict]:
    """A ``test-scenarios`` folder: scenario tests (aggregate.json, ``tests_page``), or a protocol suite run
    (``is_suite_folder``: ``suite.suite_page``)."""
    if is_suite_folder(folder):
        return suite_page(folder)
    return tests_page(folder)


PAGES = {
    "run": run_page,
    "closed-loop": closed_loop_page,
    "compare": compare_page,
    "test-scenarios": scenario_tests_page,
    SUITE_COMMAND: suite_page,
    "sweep": sweep_page,
    "experiment": experiment_page,
}
