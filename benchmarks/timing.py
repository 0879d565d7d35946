"""Shared by the benchmark scripts: median wall time of a call."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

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
