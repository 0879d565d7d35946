"""``flowdet experiment``: the paper's tables and figures and the project's studies."""

from __future__ import annotations

import argparse
from pathlib import Path

from flowdet_plugin.cli.common import OVERWRITE_HELP, PLATFORM_CHOICES, _given_fields
from flowdet_plugin.export.staging import staged_output_dir
from flowdet_plugin.selection.action_sets import ACTION_SETS
from flowdet_plugin.selection.schedulers import SCHEDULERS
from scenarios.compute import COMPUTE_PROFILES


def _cmd_experiment(args: argparse.Namespace) -> int:
    from flowdet_plugin.experiments.registry import ExperimentOptions, planned, run_planned
    from flowdet_plugin.report import report_beside

    given = _given_fields(args, ExperimentOptions)
    if args.clip:
        given["clip"] = [_clip_ref(text) for text in args.clip]
    plan = planned(args.name, ExperimentOptions(**given))  # bad names and options fail before --out is looked at
    out = Path(args.out)
    with staged_output_dir(out, args.overwrite, "experiment") as stage:
        paths = run_planned(plan, stage)
        paths += filter(None, [report_beside(stage)])
    for path in paths:
        print(f"wrote {out / path.name}")
    return 0


def _clip_ref(text: str):
    """``SCENARIO:SEED`` -> a ClipRef (a clear error naming the option otherwise)."""
    from flowdet_plugin.experiments.config import ClipRef

    scenario, sep, seed = text.rpartition(":")
    if not sep or not scenario or not seed.isdigit():
        raise ValueError(f"--clip: expected SCENARIO:SEED (e.g. stop_and_go:3), got {text!r}")
    return ClipRef(scenario=scenario, seed=int(seed))


def _add_experiment(sub) -> None:
    """``flowdet experiment`` and its options."""
    experiment = sub.add_parser("experiment", help="the paper's tables and figure from ground truth (held-out seeds)")
    experiment.add_argument(
        "name",
        nargs="+",
        help="table3 (mAP50), table4 (latency), table5 (counts), fig3 (CDFs), vsweep (utility vs backlog over V), all "
        "(those five), stress (traffic density), soak (20,000 frames), streaming (both schedulers x fps, sAP and the "
        "timely ceiling), forecast (each action's results forecast by flow or a tracker), switching (the action sets x "
        "both utilities x forecasters against the best fixed action and the ceiling)",
    )
    experiment.add_argument("--out", required=True, help="directory for NAME.json, NAME.md and NAME_*.png")
    experiment.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)
    from flowdet_plugin.experiments.registry import ExperimentOptions

    def described(field: str) -> str:
        return ExperimentOptions.model_fields[field].description

    experiment.add_argument("--scenario", default="stop_and_go", help=described("scenario"))
    experiment.add_argument("--seed", type=int, action="append", help=described("seed"))
    experiment.add_argument("--frames", type=int, help=described("frames"))
    experiment.add_argument("--timing-frames", type=int, help=described("timing_frames"))
    experiment.add_argument("--models", nargs="+", help=described("models"))
    experiment.add_argument("--estimators", nargs="+", help=described("estimators"))
    experiment.add_argument("--variants", nargs="+", help=described("variants"))
    experiment.add_argument("--c-th", type=float, default=0.5, help=described("c_th"))
    experiment.add_argument("--levels", type=int, nargs="+", help=described("levels"))
    experiment.add_argument("--soak-frames", type=int, help=described("soak_frames"))
    experiment.add_argument("--fps", type=float, nargs="+", help=described("fps"))
    experiment.add_argument("--platform", choices=PLATFORM_CHOICES, help=described("platform"))
    experiment.add_argument("--workers", type=int, help=described("workers"))
    experiment.add_argument("--clip", action="append", metavar="SCENARIO:SEED", help=described("clip"))
    experiment.add_argument("--compute", action="append", choices=COMPUTE_PROFILES, help=described("compute"))
    experiment.add_argument("--scheduler", action="append", choices=SCHEDULERS, help=described("scheduler"))
    experiment.add_argument("--sets", nargs="+", choices=list(ACTION_SETS), help=described("sets"))
    experiment.set_defaults(func=_cmd_experiment)
