"""A real competing load on this machine's cores: other work sharing the processor, for ``measured`` latency.

``CompetingLoad.set(slowdown)`` makes two spinning processes per core busy for a share
``min(slowdown - 1, 1)`` of every 10-ms slice (1.8 -> 80 %, 1.5 -> 50 %, 1 -> idle): the detector's
wall time then grows by whatever the contention causes, which is what a ``measured`` run records.
The slowdown it causes is not the profile's number; ``benchmarks/bench_compute_profiles.py`` measures
it. The processes end with ``close`` (or when the parent dies: a watchdog).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time

from flowdet_plugin.common.processes import exit_with_parent

SLICE_S = 0.01


def _spin(level, stop, parent: int) -> None:
    """Busy for ``level`` of each slice until ``stop`` is set (``level`` 0: sleep)."""
    exit_with_parent(parent)
    while not stop.is_set():
        duty = level.value
        if duty <= 0.0:
            time.sleep(SLICE_S)
            continue
        end = time.perf_counter() + duty * SLICE_S
        while time.perf_counter() < end:
            pass
        if duty < 1.0:
            time.sleep((1.0 - duty) * SLICE_S)


class CompetingLoad:
    """``workers`` spinning processes (default: two per core) whose busy share follows ``set``."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or 2 * (os.cpu_count() or 1)
        ctx = mp.get_context("spawn")
        self._level, self._stop = ctx.Value("d", 0.0, lock=False), ctx.Event()
        self._procs = [
            ctx.Process(target=_spin, args=(self._level, self._stop, os.getpid()), daemon=True)
            for _ in range(self.workers)
        ]
        for proc in self._procs:
            proc.start()
        self.level = 0.0

    def set(self, slowdown: float) -> None:
        """The load for a processor ``slowdown`` times slower than idle (>= 1)."""
        self.level = min(max(slowdown - 1.0, 0.0), 1.0)
        self._level.value = self.level

    def close(self) -> None:
        """Stops the spinning processes (killing any still alive after 2 s)."""
        self._stop.set()
        for proc in self._procs:
            proc.join(timeout=2.0)
            if proc.is_alive():
                proc.kill()
        self._procs = []

    def __enter__(self) -> CompetingLoad:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
