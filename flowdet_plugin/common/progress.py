"""Progress of long work, shown the way its reader sees it: a tqdm bar on a terminal, otherwise one
line per 10 % done or per minute (a log stays readable, no carriage returns), and nothing at all
inside a sweep's workers (the sweep shows one bar for all its runs).

``FLOWDET_PROGRESS`` chooses: ``auto`` (the default: a bar when stderr is a terminal, else lines),
``bar``, ``lines`` or ``off``.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Iterable, Iterator
from typing import TextIO

from tqdm import tqdm

MODES = ("auto", "bar", "lines", "off")
ENV = "FLOWDET_PROGRESS"
LINE_EVERY_S = 60.0  # [s] a line at least this often in ``lines`` mode
LINE_EVERY_FRACTION = 0.1  # and one per tenth of the work done,
LINE_GAP_S = 2.0  # [s] but not closer together than this (short work prints its last line only)


def progress_mode(stream: TextIO | None = None) -> str:
    """``bar``, ``lines`` or ``off``: ``FLOWDET_PROGRESS`` resolved against ``stream`` (stderr)."""
    mode = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if mode not in MODES:
        raise ValueError(f"{ENV}: expected one of {', '.join(MODES)}, got {mode!r}")
    if mode != "auto":
        return mode
    stream = sys.stderr if stream is None else stream
    return "bar" if getattr(stream, "isatty", lambda: False)() else "lines"


class LineProgress:
    """tqdm's iterate / ``update`` / ``close`` / ``set_postfix`` surface, writing whole lines."""

    def __init__(
        self, iterable: Iterable | None, *, total: int | None, desc: str, unit: str, stream: TextIO | None
    ) -> None:
        if total is None and iterable is not None and hasattr(iterable, "__len__"):
            total = len(iterable)
        self.iterable, self.total, self.desc, self.unit = iterable, total, desc, unit
        self.stream = sys.stderr if stream is None else stream
        self.n, self.lined, self.postfix = 0, 0, ""
        self.start = self.last_line = time.monotonic()
        self.next_fraction = LINE_EVERY_FRACTION
        self.closed = False

    def __iter__(self) -> Iterator:
        try:
            for item in self.iterable:
                yield item
                self.update(1)
        finally:
            self.close()

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def set_postfix(self, **values) -> None:
        """Shown at the end of the next line."""
        self.postfix = ", ".join(f"{k}={v}" for k, v in values.items())

    def update(self, n: int = 1) -> None:
        """``n`` more units done; a line when a tenth more is done (at least ``LINE_GAP_S`` after the last)
        or a minute has passed."""
        self.n += n
        now = time.monotonic()
        fraction = self.n / self.total if self.total else 0.0
        tenth = self.total and fraction >= self.next_fraction
        if (tenth and now - self.last_line >= LINE_GAP_S) or now - self.last_line >= LINE_EVERY_S:
            while self.total and self.next_fraction <= fraction:
                self.next_fraction += LINE_EVERY_FRACTION
            self._line(now)

    def close(self) -> None:
        """The last line (what was done, in how long), once."""
        if not self.closed:
            self.closed = True
            if self.n != self.lined:
                self._line(time.monotonic())

    def _line(self, now: float) -> None:
        self.last_line, self.lined = now, self.n
        of = f"/{self.total}" if self.total else ""
        pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
        tail = f"; {self.postfix}" if self.postfix else ""
        line = f"{self.desc}: {self.n}{of} {self.unit}{pct}, {now - self.start:.0f} s{tail}"
        print(line, file=self.stream, flush=True)


class NoProgress(LineProgress):
    """The same surface, silent."""

    def _line(self, now: float) -> None:
        self.last_line, self.lined = now, self.n


def progress(
    iterable: Iterable | None = None,
    *,
    total: int | None = None,
    desc: str,
    unit: str = "it",
    stream: TextIO | None = None,
):
    """A progress display over ``iterable`` (or updated by hand with ``update``) for ``progress_mode``."""
    mode = progress_mode(stream)
    if mode == "bar":
        return tqdm(iterable, total=total, desc=desc, unit=unit, file=sys.stderr if stream is None else stream)
    kind = LineProgress if mode == "lines" else NoProgress
    return kind(iterable, total=total, desc=desc, unit=unit, stream=stream)
