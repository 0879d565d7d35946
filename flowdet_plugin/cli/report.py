"""``flowdet report``: (re)build a result folder's report.html."""

from __future__ import annotations

import argparse
from pathlib import Path


def _cmd_report(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import rebuild_reports

    for path in rebuild_reports(Path(args.folder)):
        print(f"wrote {path}")
    return 0


def _add_report(sub) -> None:
    """``flowdet report`` and its options."""
    report = sub.add_parser(
        "report", help="(re)build report.html of a run, compare, test-scenarios, sweep or experiment folder"
    )
    report.add_argument(
        "folder", metavar="DIR", help="a folder that one of those commands wrote (a sweep's run pages are rebuilt too)"
    )
    report.set_defaults(func=_cmd_report)
