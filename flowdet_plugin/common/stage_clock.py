"""Wall time per named stage of a loop, summed over its iterations (what ``summary.json`` reports per frame)."""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Iterator, Mapping
from contextlib import contextmanager


class StageClock:
    """Seconds [s] spent in each stage; ``with clock("render"): ...`` adds one interval."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[stage] += time.perf_counter() - start

    def add(self, seconds: Mapping[str, float]) -> None:
        """Add intervals measured elsewhere (e.g. in the render process)."""
        for stage, s in seconds.items():
            self.seconds[stage] += s

    def ms_per(self, count: int) -> dict[str, float]:
        """Milliseconds per item of each stage over ``count`` items, rounded to 0.01 ms."""
        return {stage: round(1e3 * s / max(1, count), 2) for stage, s in self.seconds.items()}
