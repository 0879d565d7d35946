"""Progress of long work (common/progress.py): a bar on a terminal, whole lines in a log, nothing when off."""

from __future__ import annotations

import io

import pytest

from flowdet_plugin.common import progress as progress_module
from flowdet_plugin.common.progress import LineProgress, NoProgress, progress, progress_mode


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
