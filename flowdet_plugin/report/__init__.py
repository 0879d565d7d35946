"""``report.html``: one self-contained page per result folder, built from the folder's files alone.

``write_report(DIR)`` reads the manifest to learn which command wrote DIR, builds that kind's page
(``pages.py``) from its files and writes DIR/report.html atomically. Plots are embedded; the
annotated video and the linked run pages are relative paths inside the folder.

- ``registry``: which page a folder gets; ``pages``: a page per kind; ``suite``: a suite's pages;
- ``headlines``: a page's first line; ``tables``: its tables as data; ``grids``: a suite's families
  as speed x overlap grids; ``timeline``: a protocol case's detection timeline;
- ``render``: the Jinja2 templates; ``browser``: headless Chromium for tests and screenshots.
"""

from __future__ import annotations

import sys
from pathlib import Path

from flowdet_plugin.common.atomic import atomic_write_text
from flowdet_plugin.export.staging import MANIFEST, read_manifest
from flowdet_plugin.protocols.results import SUITE_COMMAND
from flowdet_plugin.report.pages import REPORT, ReportError, files_of
from flowdet_plugin.report.registry import PAGES, is_suite_folder
from flowdet_plugin.report.render import render_page

__all__ = ["REPORT", "ReportError", "rebuild_reports", "report_beside", "write_report"]
FOLDERS_WITH_RUNS = ("sweep", "test-scenarios", SUITE_COMMAND)


def _command(folder: Path) -> str:
    manifest = read_manifest(folder)
    if manifest is None:
        raise ReportError(
            f"{folder}: not a folder that flowdet wrote (no {MANIFEST}); a report is made from the folder of "
            "`flowdet run`, `compare`, `test-scenarios`, `sweep` or `experiment`"
        )
    if manifest["command"] not in PAGES:
        raise ReportError(
            f"{folder}: written by `flowdet {manifest['command']}`, which has no report; reports cover the folders "
            "of `flowdet run`, `compare`, `test-scenarios`, `sweep` and `experiment`"
        )
    return manifest["command"]


def _case_pages_missing(folder: Path) -> None:
    """A protocol suite's case pages (DIR/runs/KEY/report.html) that are not there yet, each made as
    ``report_beside`` makes one: the suite page links them, and its runs' workers do not write them."""
    if not is_suite_folder(folder) or not (folder / "runs").is_dir():
        return
    for run in sorted((folder / "runs").iterdir()):
        if run.is_dir() and not run.name.startswith(".") and not (run / REPORT).exists() and read_manifest(run):
            report_beside(run)


def write_report(folder: Path) -> Path:
    """DIR/report.html for the folder flowdet wrote at DIR; its path. A ``ReportError`` names what is wrong.

    For a protocol suite's folder, first the case pages it links that are missing (one that cannot be made
    is a warning, and its cell has no link)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder")
    command = _command(folder)
    if command in ("test-scenarios", SUITE_COMMAND):
        _case_pages_missing(folder)
    template, context = PAGES[command](folder)
    html = render_page(template, {**context, "manifest": read_manifest(folder), "files": files_of(folder)})
    atomic_write_text(folder / REPORT, html)
    return folder / REPORT


def report_beside(folder: Path) -> Path | None:
    """``write_report`` as the last step of a command: a page that cannot be made is a warning on stderr,
    not the loss of the results it would show (``flowdet report DIR`` makes it later)."""
    try:
        return write_report(folder)
    except Exception as exc:  # any: a view must never cost the results it shows
        print(
            f"flowdet: warning: report.html not written ({type(exc).__name__}: {exc}); the results are complete, "
            "and `flowdet report DIR` makes the page from them",
            file=sys.stderr,
        )
        return None


def rebuild_reports(folder: Path) -> list[Path]:
    """``flowdet report DIR``: DIR's page and, for a sweep, scenario tests or a protocol suite, first each run's
    (each case's) page it links."""
    folder = Path(folder)
    written = []
    if folder.is_dir() and _command(folder) in FOLDERS_WITH_RUNS and (folder / "runs").is_dir():
        for run in sorted((folder / "runs").iterdir()):
            if run.is_dir() and not run.name.startswith(".") and read_manifest(run) is not None:
                written.append(write_report(run))
    return [*written, write_report(folder)]
