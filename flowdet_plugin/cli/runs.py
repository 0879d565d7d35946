"""``flowdet run`` (the main job) and ``flowdet compare`` (every policy on the same frames)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import get_args

from flowdet_plugin.cli.common import (
    ACTION_SET_NAMES,
    OVERWRITE_HELP,
    PLATFORM_CHOICES,
    HelpFormatter,
    _described,
    _given_fields,
    _one_process_flag,
)
from flowdet_plugin.export.staging import contents, folder_name, refuse_reading_from, staged_output_dir
from flowdet_plugin.forecast.consumer import FORECASTERS
from flowdet_plugin.runs.config import CompareConfig
from flowdet_plugin.selection.config import DEFAULT_RUN_V, FUNCTION_V, TIMELY_V
from flowdet_plugin.selection.latency import LatencySource
from flowdet_plugin.selection.schedulers import SCHEDULERS
from scenarios.compute import COMPUTE_PROFILES


def _run_options() -> argparse.ArgumentParser:
    """The options ``run`` and ``compare`` share (a parent parser), each described by its config field."""
    shared = argparse.ArgumentParser(add_help=False, formatter_class=HelpFormatter)
    shared.add_argument("scenario", nargs="?", help=_described("scenario"))
    shared.add_argument("--seed", type=int, help=_described("seed"))
    shared.add_argument("--frames", type=int, help=_described("frames"))
    shared.add_argument("--size", help=_described("size"))
    shared.add_argument("--actions", choices=ACTION_SET_NAMES, help=_described("actions"))
    shared.add_argument("--scheduler", choices=SCHEDULERS, help=_described("scheduler"))
    shared.add_argument("--compute", choices=COMPUTE_PROFILES, help=_described("compute"))
    shared.add_argument("--forecast", choices=FORECASTERS, help=_described("forecast"))
    shared.add_argument("--platform", choices=PLATFORM_CHOICES, help=_described("platform"))
    shared.add_argument("--platform-scale", type=float, help=_described("platform_scale"))
    shared.add_argument("--detector", metavar="REF", help=_described("detector"))
    _one_process_flag(shared)
    shared.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    return shared


def _cmd_run(args: argparse.Namespace) -> int:
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.runs.run import run_scenario, summary_lines

    cfg = RunConfig(**_given_fields(args, RunConfig))
    inputs = cfg.inputs()
    name = inputs[0].stem if inputs else cfg.scenario_spec().name
    out = Path(args.out or f"runs/run_{folder_name(name)}_{folder_name(cfg.policy)}")
    summary = run_scenario(cfg, out, overwrite=args.overwrite)
    print("\n".join(summary_lines(summary)))
    print(f"wrote {out}/ ({contents(out)})")
    return 0


def _add_run(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet run`` and its options."""
    run = sub.add_parser(
        "run",
        parents=[shared],
        help="the main job: ODN / Hybrid chosen per frame by drift-plus-penalty on a scenario",
    )
    run.add_argument(
        "--policy",
        help="lyapunov (default; the paper's utility), lyapunov_timely (a utility that knows time), "
        "lyapunov_function (and what the driving function needs: range or freshness), literal, reinforce (paper set "
        "only) or an action of the set alone",
    )
    run.add_argument("--latency", choices=get_args(LatencySource), help=_described("latency"))
    run.add_argument(
        "--V",
        type=float,
        help=f"Lyapunov trade-off V (default {TIMELY_V:g} for lyapunov_timely, {FUNCTION_V:g} for lyapunov_function, "
        f"{DEFAULT_RUN_V:g} for the others; the paper's is 90)",
    )
    run.add_argument(
        "--fps", type=float, help=_described("fps") + "; with --video / --images: their frame rate where none is stored"
    )
    source = run.add_mutually_exclusive_group()
    source.add_argument("--clip", metavar="DIR", help=_described("clip"))
    source.add_argument("--video", dest="video_file", metavar="FILE", help=_described("video_file"))
    source.add_argument("--images", metavar="DIR", help=_described("images"))
    run.add_argument("--no-video", dest="video", action="store_false", default=None, help="skip annotated.mp4")
    run.add_argument("--out", help="output directory (default runs/run_SCENARIO_POLICY)")
    run.set_defaults(func=_cmd_run)


def _cmd_compare(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import report_beside
    from flowdet_plugin.runs.compare import write_comparison

    cfg = CompareConfig(**_given_fields(args, CompareConfig))
    out = Path(args.out)
    refuse_reading_from(out, cfg.inputs())
    with staged_output_dir(out, args.overwrite, "compare") as stage:
        paths = [*write_comparison(cfg, stage), *filter(None, [report_beside(stage)])]
        table = (stage / "compare.md").read_text()
    for path in paths:
        print(f"wrote {out / path.name}")
    print(table)
    return 0


def _add_compare(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet compare`` and its options."""
    compare = sub.add_parser(
        "compare", parents=[shared], help="every policy on the same rendered frames (the paper's Fig. 4)"
    )
    compare.add_argument("--policies", nargs="+", help=CompareConfig.model_fields["policies"].description)
    compare.add_argument("--V", type=float, help="V of every rule (default: each rule's own, as in run)")
    compare.add_argument("--fps", type=float, help=_described("fps"))
    compare.add_argument("--clip", metavar="DIR", help=_described("clip"))
    compare.add_argument("--out", required=True, help="output directory (compare.json, compare.md, report.html)")
    compare.set_defaults(func=_cmd_compare)
