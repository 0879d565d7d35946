"""What a command prints: no banner from pybullet, help for every option, a closed pipe that is not an error."""

from __future__ import annotations

import argparse
import subprocess
import sys

from flowdet_plugin.cli import build_parser


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


def test_importing_the_renderer_prints_no_pybullet_banner():
    code = "import renderers.pybullet_renderer as r; print('ready')"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout == "ready\n" and "pybullet build time" not in done.stderr


def test_help_lists_every_command_with_examples_and_every_option_has_a_help_text():
    parser = build_parser()
    commands = _subparsers(parser)
    top = parser.format_help()
    for name in commands:
        assert f"    {name}" in top, name
    assert top.count("\n  flowdet ") >= 3  # three examples
    for name, sub in commands.items():
        text = sub.format_help()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            assert action.help, f"{name} {action.option_strings or action.dest}: no help text"
            if action.choices and action.option_strings:
                assert "{" + ",".join(map(str, action.choices)) + "}" in text, (name, action.dest)
            if action.default not in (None, False) and action.option_strings:
                help_line = sub._get_formatter()._get_help_string(action)
                assert "default" in help_line, f"{name} {action.option_strings[0]}: its default is not stated"


def test_a_closed_pipe_ends_the_command_quietly():
    done = subprocess.run(
        f"{sys.executable} -m flowdet_plugin.cli scenarios | head -c 10",
        shell=True,
        capture_output=True,
        text=True,
    )
    assert len(done.stdout) == 10 and "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr


def test_the_help_loads_no_torch():
    """`flowdet --help` and the parser of every command read the configs' descriptions without torch (1.5 s)."""
    code = "import sys\nfrom flowdet_plugin.cli import build_parser\nbuild_parser()\nprint('torch' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip().splitlines()[-1] == "False"


def test_config_backed_options_take_their_help_from_the_field_description():
    from flowdet_plugin.runs.config import RunConfig
    from flowdet_plugin.sweep.spec import SweepSpec
    from flowdet_plugin.training.config import DatasetConfig, EvalConfig, TrainConfig
    from flowdet_plugin.training.reinforce_config import PolicyTrainingConfig

    commands = _subparsers(build_parser())
    cases = [  # the option, the config field it fills, and the default the help must state
        ("run", "--scheduler", RunConfig, "scheduler", "(default fifo)"),
        ("train-detector", "--lr", TrainConfig, "lr", "(default 0.002)"),
        ("train-detector", "--seeds", TrainConfig, "seeds", "(default 10000:10010)"),
        ("train-detector", "--train-seed", TrainConfig, "seed", "(default 0)"),
        ("train-policy", "--episodes", PolicyTrainingConfig, "episodes", "(default 150)"),
        ("test-scenarios", "--seed", SweepSpec, "seeds", "(default: each scenario's own)"),
        ("dataset", "--seeds", DatasetConfig, "seeds", "(default 10000:10002)"),
        ("eval-detector", "--c-th", EvalConfig, "c_th", "(default 0.5)"),
        ("eval-detector", "--scenario", EvalConfig, "scenarios", "(default stop_and_go cruise)"),
    ]
    for command, option, model, field, default in cases:
        action = next(a for a in commands[command]._actions if option in a.option_strings)
        assert action.help.startswith(model.model_fields[field].description), (command, option)
        assert default in action.help, (command, option, action.help)
