"""What a command prints: no banner from pybullet, progress as lines in a log and as a bar only on a
terminal, help for every option, a closed pipe that is not an error."""

from __future__ import annotations

import argparse
import io
import subprocess
import sys

import pytest

from flowdet_plugin.cli import build_parser
from flowdet_plugin.common import progress as progress_module
from flowdet_plugin.common.progress import LineProgress, NoProgress, progress, progress_mode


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


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_a_bar_on_a_terminal_lines_in_a_log_and_off_on_request(monkeypatch):
    monkeypatch.delenv(progress_module.ENV, raising=False)
    assert progress_mode(_Terminal()) == "bar" and progress_mode(io.StringIO()) == "lines"
    monkeypatch.setenv(progress_module.ENV, "off")
    assert isinstance(progress(range(3), desc="x", stream=io.StringIO()), NoProgress)
    monkeypatch.setenv(progress_module.ENV, "sideways")
    with pytest.raises(ValueError, match="FLOWDET_PROGRESS"):
        progress_mode(io.StringIO())


def test_lines_come_per_tenth_not_closer_than_the_gap_and_once_at_the_end(monkeypatch):
    clock = iter(float(t) for t in range(0, 1000, 3))  # 3 s per item: every tenth gets its line
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: next(clock))
    log = io.StringIO()
    assert list(LineProgress(range(20), total=None, desc="render", unit="frame", stream=log)) == list(range(20))
    lines = log.getvalue().splitlines()
    assert len(lines) == 10 and "\r" not in log.getvalue()
    assert lines[0].startswith("render: 2/20 frame (10 %)") and lines[-1].startswith("render: 20/20 frame (100 %)")
    fast = iter([0.0] * 100)  # all at once: the last line only
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: next(fast))
    log = io.StringIO()
    list(LineProgress(range(20), total=None, desc="render", unit="frame", stream=log))
    assert log.getvalue().splitlines() == ["render: 20/20 frame (100 %), 0 s"]
