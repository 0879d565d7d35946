"""Shared by the benchmark scripts: median wall time of a call, writing DIR/NAME.json + NAME.md, and a baseline
commit's source tree to run beside the current one."""

from __future__ import annotations

import json
import subprocess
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


def unpack_commit(commit: str, repository: Path, where: Path) -> Path:
    """The source tree of ``commit`` of ``repository``, unpacked by ``git archive`` into a new folder of ``where``
    (the repository itself is left as it is)."""
    path = Path(where) / f"baseline-{commit}"
    path.mkdir()
    archive = subprocess.run(["git", "archive", commit], cwd=repository, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(path)], input=archive, check=True)
    return path
