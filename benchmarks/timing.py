"""Shared by the benchmark scripts: median wall time of a call, and writing DIR/NAME.json + NAME.md."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np


def median_ms(fn: Callable, inputs: Sequence | None = None, repeats: int = 100, digits: int = 3) -> float:
    """Median wall time [ms] of ``fn(x)`` over ``repeats`` calls cycling through ``inputs``.

    Without ``inputs`` it times ``fn()`` with no argument.
    """
    call = (lambda _x: fn()) if inputs is None else fn
    inputs = [None] if inputs is None else inputs
    times = []
    for r in range(repeats):
        x = inputs[r % len(inputs)]
        t0 = time.perf_counter()
        call(x)
        times.append(time.perf_counter() - t0)
    return round(1000.0 * float(np.median(times)), digits)


def write_results(out: str | Path, name: str, data: dict, lines: list[str]) -> None:
    """DIR/NAME.json (``data``) and DIR/NAME.md (``lines``), and the Markdown printed."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{name}.json").write_text(json.dumps(data, indent=2))
    (out / f"{name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
