"""`flowdet` command line: one short function per command over the library modules, each beside the
function that adds its parser; this module assembles the parser (``build_parser``) and runs a command
(``main``: a config, scenario or file error as one line and status 2; Ctrl-C 130, SIGTERM 143).

- ``common``: what the parsers share: the help formatter, help texts from config fields (``_described``),
  seed ranges, the values a user gave;
- ``scenarios``: ``scenarios`` (the catalogue and suites);
- ``data``: ``render`` (a labelled clip) and ``dataset`` (COCO + YOLO data);
- ``detectors``: ``train-detector``, ``calibrate-detector``, ``eval-detector`` and ``export-onnx``;
- ``runs``: ``run`` (the main job) and ``compare`` (every policy on the same frames);
- ``policy``: ``train-policy`` (the REINFORCE baseline);
- ``sweeps``: ``sweep`` and ``test-scenarios`` (closed-loop criteria and protocol suites, JUnit);
- ``experiments``: ``experiment`` (the paper's tables and the project's studies);
- ``report``: ``report`` (a result folder's page);
- ``__main__``: ``python -m flowdet_plugin.cli``.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys

from pydantic import ValidationError

from flowdet_plugin.cli.common import HelpFormatter
from flowdet_plugin.cli.data import _add_dataset, _add_render
from flowdet_plugin.cli.detectors import (
    _add_calibrate_detector,
    _add_eval_detector,
    _add_export_onnx,
    _add_train_detector,
)
from flowdet_plugin.cli.experiments import _add_experiment
from flowdet_plugin.cli.policy import _add_train_policy
from flowdet_plugin.cli.report import _add_report
from flowdet_plugin.cli.runs import _add_compare, _add_run, _run_options
from flowdet_plugin.cli.scenarios import _add_scenarios
from flowdet_plugin.cli.sweeps import _add_sweep, _add_test_scenarios, _sweep_options
from flowdet_plugin.common.sigterm import Terminated, sigterm_as_interrupt
from flowdet_plugin.export.staging import OutputDirError
from renderers import RendererUnavailable
from scenarios.catalogue import ScenarioError

DESCRIPTION = """flowdet: real-time detection (ODN or ODN + optical flow) chosen per frame by Lyapunov
drift-plus-penalty, on highway-env scenarios rendered by pybullet, scored against exact ground truth."""

EXAMPLES = """examples:
  flowdet run stop_and_go                      the main job -> runs/run_stop_and_go_lyapunov/report.html
  flowdet test-scenarios lead_brake --seed 1   a closed-loop scenario test -> runs/scenario_tests/junit.xml
  flowdet render my_scenario.yaml --flow       your own scenario's clip with ground truth -> runs/my_scenario/

`flowdet COMMAND --help` describes a command's options; docs/usage.md the outputs."""


def build_parser() -> argparse.ArgumentParser:
    """The `flowdet` command line: one short function per command adds its parser."""
    parser = argparse.ArgumentParser(
        prog="flowdet", description=DESCRIPTION, epilog=EXAMPLES, formatter_class=HelpFormatter
    )
    sub = parser.add_subparsers(
        dest="command",
        required=True,
        metavar="COMMAND",
        parser_class=functools.partial(argparse.ArgumentParser, formatter_class=HelpFormatter),
    )
    _add_scenarios(sub)
    _add_render(sub)
    _add_dataset(sub)
    _add_train_detector(sub)
    _add_calibrate_detector(sub)
    _add_eval_detector(sub)
    _add_export_onnx(sub)
    shared = _run_options()
    _add_run(sub, shared)
    _add_compare(sub, shared)
    _add_train_policy(sub)
    runs = _sweep_options()
    _add_sweep(sub, runs)
    _add_test_scenarios(sub, runs)
    _add_experiment(sub)
    _add_report(sub)
    return parser


def _flags(parser: argparse.ArgumentParser, command: str) -> dict[str, str]:
    """A command's option destinations -> the option a user types (``seeds`` -> ``--seed``)."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    return {a.dest: a.option_strings[0] for a in sub._actions if a.option_strings}


def _where(loc: tuple, flags: dict[str, str]) -> str:
    """Where a config error lies, as the command line names it: the option for a field it sets (a list's
    index left out), else the field path."""
    if loc and loc[0] in flags and all(isinstance(p, int) for p in loc[1:]):
        return flags[loc[0]]
    return ".".join(str(p) for p in loc)


def main(argv: list[str] | None = None) -> int:
    """The command line; SIGTERM ends a command as Ctrl-C does (status 143)."""
    with sigterm_as_interrupt():
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "frames", None) is not None and args.frames <= 0:
        print(f"flowdet: error: --frames must be positive, got {args.frames}", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ValidationError as exc:
        flags = _flags(parser, args.command)
        for err in exc.errors():
            where = _where(err["loc"], flags)
            print(
                f"flowdet: error: {where + ': ' if where else ''}{err['msg'].removeprefix('Value error, ')}",
                file=sys.stderr,
            )
        return 2
    except (ScenarioError, OutputDirError, RendererUnavailable, ValueError, RuntimeError) as exc:
        print(f"flowdet: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # the reader stopped reading (`flowdet scenarios | head`): nothing of ours failed
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # Python's exit flush then writes nowhere
        return 0
    except OSError as exc:  # a path that cannot be read or written: name it, no traceback
        out = getattr(args, "out", None)  # an error naming no file (a full disk) arose writing the command's output
        where = exc.filename or (f"{out} (while writing it)" if out else "")
        print(f"flowdet: error: {where}{': ' if where else ''}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print("flowdet: interrupted; nothing was left half-written", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
