"""``flowdet sweep`` and ``flowdet test-scenarios`` (closed-loop criteria and protocol suites, JUnit)."""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from flowdet_plugin.cli.common import ACTION_SET_NAMES, PLATFORM_CHOICES, HelpFormatter, _described
from flowdet_plugin.export.staging import contents
from flowdet_plugin.protocols.suite import is_suite
from flowdet_plugin.selection.action_sets import DEFAULT_ACTION_SET
from flowdet_plugin.selection.config import DEFAULT_POLICY
from flowdet_plugin.selection.schedulers import DEFAULT_SCHEDULER, SCHEDULERS
from scenarios.catalogue import catalogue_names, load_scenario
from scenarios.compute import COMPUTE_PROFILES

BACKEND_HELP = "local: a process pool on this machine; ray: a Ray cluster (pip install '.[ray]'; --address)"


def _sweep_options() -> argparse.ArgumentParser:
    """The options ``sweep`` and ``test-scenarios`` share (a parent parser): where the runs go."""
    shared = argparse.ArgumentParser(add_help=False, formatter_class=HelpFormatter)
    shared.add_argument("--backend", choices=["local", "ray"], default="local", help=BACKEND_HELP)
    shared.add_argument("--workers", type=int, default=2, help="parallel runs")
    shared.add_argument("--address", help="Ray cluster address (with --backend ray; default: start a local Ray)")
    return shared


def _cmd_sweep(args: argparse.Namespace) -> int:
    from flowdet_plugin.report import report_beside
    from flowdet_plugin.sweep.runner import run_sweep
    from flowdet_plugin.sweep.spec import load_sweep_spec

    data = run_sweep(
        load_sweep_spec(args.spec),
        Path(args.out),
        args.backend,
        workers=args.workers,
        address=args.address,
        command="sweep",
    )
    page = report_beside(Path(args.out))
    c = data["counts"]
    print(f"{c['runs']} runs: {c['skipped']} already done, {c['ok']} ok, {c['error']} failed ({c['wall_s']} s)")
    print((Path(args.out) / "aggregate.md").read_text())
    print(f"wrote {args.out}/ ({contents(Path(args.out))})")
    if not page:
        print("report.html not written (see the warning above)")
    return 1 if c["error"] else 0


def _add_sweep(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet sweep`` and its options."""
    sweep = sub.add_parser(
        "sweep",
        parents=[shared],
        help="run a sweep YAML (scenarios x seeds x policies x V ...), resumable, locally or on Ray",
    )
    sweep.add_argument("spec", help="sweep YAML (see examples/sweep_small.yaml)")
    sweep.add_argument("--out", required=True, help="results directory; rerun with the same to resume")
    sweep.set_defaults(func=_cmd_sweep)


def _cmd_test_scenarios(args: argparse.Namespace) -> int:
    from flowdet_plugin.closedloop.cases import case_line, case_outcome, scenario_cases
    from flowdet_plugin.closedloop.criteria import short_run_warning
    from flowdet_plugin.closedloop.junit import JUNIT, write_junit
    from flowdet_plugin.report import REPORT, report_beside
    from flowdet_plugin.sweep.runner import run_sweep
    from flowdet_plugin.sweep.spec import SweepSpec

    suites = [name for name in args.scenarios if is_suite(name)]
    if suites:
        if len(args.scenarios) > 1:
            raise ValueError(
                f"test-scenarios: run one suite at a time, without scenarios beside it (got {args.scenarios})"
            )
        return _test_suite(args)
    if args.cases or args.perception:
        raise ValueError("--cases and --perception apply to a suite (flowdet scenarios lists them)")
    if args.function and len(args.function) > 1:
        raise ValueError("--function: scenario tests run one function; a suite runs several side by side")
    names = args.scenarios or [n for n in catalogue_names() if load_scenario(n).criteria is not None]
    spec = SweepSpec(
        name="test-scenarios",
        kind="closed_loop",
        scenarios=names,
        seeds=args.seed,  # None: each scenario's own
        policies=args.policy or [DEFAULT_POLICY],
        frames=args.frames,
        fps=args.fps,
        schedulers=args.scheduler or [DEFAULT_SCHEDULER],
        compute=[args.compute],
        platform=args.platform,
        actions=args.actions,
        detector=args.detector,
        function=args.function[0] if args.function else None,
    )
    for name in names:
        if warning := short_run_warning(load_scenario(name), frames=args.frames, fps=args.fps):
            print(f"flowdet: warning: {warning}", file=sys.stderr)
    out = Path(args.out)
    data = run_sweep(
        spec,
        out,
        args.backend,
        workers=args.workers,
        address=args.address,
        command="test-scenarios",
        kept=(JUNIT, REPORT),
    )
    cases = scenario_cases(out, data["keys"])
    write_junit(out / JUNIT, cases)
    page = report_beside(out)
    for c in cases:
        print(f"{c['scenario']:12s} {c['name']:28s} {case_line(c)}")
    outcomes = [case_outcome(c) for c in cases]
    skipped = f", {outcomes.count('skipped')} skipped (not measured)" if "skipped" in outcomes else ""
    written = [out / JUNIT, out / "aggregate.md", *([page] if page else [])]
    print(f"{outcomes.count('passed')}/{len(cases)} passed{skipped}; wrote {', '.join(map(str, written))}")
    return 1 if {"failed", "error"} & set(outcomes) else 0


def _test_suite(args: argparse.Namespace) -> int:
    from flowdet_plugin.protocols.results import JUNIT, SUITE_JSON, SUITE_MD
    from flowdet_plugin.protocols.run import run_suite
    from flowdet_plugin.protocols.summary import settings_line, totals_table
    from flowdet_plugin.report import report_beside

    if args.frames is not None:
        raise ValueError(
            "--frames: a suite's cases end when their outcome is decided (or at the suite's max_duration_s)"
        )
    if args.policy:
        raise ValueError(
            f"--policy: a suite runs policies as perception conditions: --perception {' '.join(args.policy)}"
        )
    if args.scheduler and len(args.scheduler) > 1:
        raise ValueError("--scheduler: a suite runs one scheduler; run each into its own --out")
    out = Path(args.out)
    data = run_suite(
        args.scenarios[0],
        out,
        backend=args.backend,
        workers=args.workers,
        address=args.address,
        cases=args.cases,
        perceptions=args.perception,
        functions=args.function,
        detector=args.detector,
        detector_cost=args.detector_cost,
        seeds=args.seed,
        actions=args.actions,
        scheduler=(args.scheduler or [DEFAULT_SCHEDULER])[0],
        platform=args.platform,
        fps=args.fps,
        compute=args.compute,
    )
    page = report_beside(out)
    c = data["counts"]
    print(f"{c['runs']} runs: {c['skipped']} already done, {c['ok']} ok, {c['error']} failed ({c['wall_s']} s)")
    print(settings_line(data["suite"]))
    print(totals_table(data))
    written = [out / JUNIT, out / SUITE_JSON, out / SUITE_MD, *([page] if page else [])]
    print(f"wrote {', '.join(map(str, written))}")
    return 1 if any(not case["passed"] for case in data["cases"]) else 0


def _add_test_scenarios(sub, shared: argparse.ArgumentParser) -> None:
    """``flowdet test-scenarios`` and its options (help texts: ``SweepSpec``'s and ``RunConfig``'s fields)."""
    from flowdet_plugin.sweep.spec import SweepSpec

    described = functools.partial(_described, model=SweepSpec)

    tests = sub.add_parser(
        "test-scenarios", parents=[shared], help="closed-loop scenario tests against their criteria; JUnit XML"
    )
    tests.add_argument(
        "scenarios",
        nargs="*",
        help="scenario names or YAML paths (default: every catalogue scenario with criteria), or one suite "
        "(euro_ncap_aeb, euro_ncap_acc, un_r152 or a suite YAML: see flowdet scenarios)",
    )
    tests.add_argument(
        "--cases", nargs="+", action="extend", metavar="GLOB", help="a suite's cases, e.g. 'CCRs_*_o100'"
    )
    tests.add_argument(
        "--perception",
        nargs="+",
        action="extend",
        metavar="NAME",
        help="a suite's perception conditions: ground_truth, ground_truth_delayed[:POLICY], none or a policy "
        "(default: the default policy)",
    )
    tests.add_argument(
        "--function",
        nargs="+",
        action="extend",
        metavar="REF",
        help="a suite's driving functions, side by side: suite (its own; the default), FILE.py:Class, "
        "package.module:Class, or FILE.yaml with a function mapping (a class and its params, or an FMU: "
        "docs/functions.md)",
    )
    tests.add_argument(
        "--detector",
        metavar="REF",
        help="a suite's detector in place of ODN's network: a .onnx model (with its .layout.json) or FILE.py:Class "
        "(docs/detectors.md); its digest is in every run key",
    )
    tests.add_argument(
        "--detector-cost",
        choices=["measured", "ours"],
        default="measured",
        help="a suite's --detector's latencies: timed against ours at first use (measured), or ours (the same "
        "delays, so the verdicts differ only by the boxes)",
    )
    tests.add_argument("--seed", type=int, action="append", help=described("seeds") + "; repeatable")
    tests.add_argument("--policy", action="append", help=described("policies") + "; repeatable")
    tests.add_argument("--actions", choices=ACTION_SET_NAMES, default=DEFAULT_ACTION_SET, help=_described("actions"))
    tests.add_argument("--frames", type=int, help=described("frames"))
    tests.add_argument("--fps", type=float, help=_described("fps"))
    tests.add_argument(
        "--scheduler", action="append", choices=SCHEDULERS, help=_described("scheduler") + "; repeatable"
    )
    tests.add_argument("--compute", choices=COMPUTE_PROFILES, help=_described("compute"))
    tests.add_argument("--platform", choices=PLATFORM_CHOICES, default="measured-here", help=_described("platform"))
    tests.add_argument("--out", default="runs/scenario_tests", help="junit.xml, aggregate.md and one folder per run")
    tests.set_defaults(func=_cmd_test_scenarios)
