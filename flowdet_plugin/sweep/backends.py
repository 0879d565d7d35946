"""Where a sweep's runs execute: ``local`` (a process pool, the default) or ``ray``.

Both call ``on_record(key, record)`` in the parent as each run finishes. A run that raises comes
back as an ``error`` record (its traceback kept) and the sweep goes on. A worker that dies (killed,
out of memory) takes its runs with it: those are retried up to ``attempts`` times in all, then
recorded as errors. Each worker gives torch cpu_count / workers threads, so runs do not fight over
cores.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool

Task = tuple[str, dict, str]  # key, parameters, artefact directory
OnRecord = Callable[[str, dict], None]


def torch_threads(workers: int) -> int:
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def error_record(params: dict, message: str, attempts: int, details: str = "") -> dict:
    """``message``: what went wrong, in a line or a few; ``details``: the traceback."""
    return {"params": params, "status": "error", "error": message, "traceback": details, "attempts": attempts}


def safe_execute(params: dict, out: str, threads: int) -> dict:
    """``tasks.execute`` in a worker, with the exception turned into an error record."""
    import torch

    from flowdet_plugin.sweep.tasks import execute

    torch.set_num_threads(threads)
    try:
        return execute(params, out)
    except Exception as exc:  # noqa: BLE001  (any failure of a run is that run's result)
        return error_record(params, f"{type(exc).__name__}: {exc}", 1, traceback.format_exc())


def run_local(tasks: list[Task], workers: int, on_record: OnRecord, attempts: int = 3) -> None:
    """Run ``tasks`` on a pool of ``workers`` processes (spawned: no state shared with the parent)."""
    tried: Counter[str] = Counter()
    pending = list(tasks)
    threads = torch_threads(workers)
    while pending:
        lost = []
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(safe_execute, params, out, threads): (key, params, out) for key, params, out in pending}
            for future in as_completed(futures):
                key, params, out = futures[future]
                tried[key] += 1
                try:
                    on_record(key, {**future.result(), "attempts": tried[key]})
                except BrokenProcessPool:
                    lost.append((key, params, out))
        pending = []
        for key, params, out in lost:
            if tried[key] < attempts:
                pending.append((key, params, out))
            else:
                on_record(key, error_record(params, f"worker died {tried[key]} times running it", tried[key]))


def run_ray(tasks: list[Task], workers: int, on_record: OnRecord, address: str | None = None, attempts: int = 3) -> None:
    """Run ``tasks`` on Ray: the cluster at ``address``, or a local one with ``workers`` CPUs.

    On a cluster every node needs this package installed (``pip install 'flowdet[ray]'``).
    """
    try:
        import ray
    except ImportError:
        raise RuntimeError("backend 'ray' needs Ray: pip install 'flowdet[ray]'") from None
    started = not ray.is_initialized()
    if started:
        ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=attempts - 1)(safe_execute)
        threads = torch_threads(workers)
        refs = {remote.remote(params, out, threads): (key, params) for key, params, out in tasks}
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            for ref in done:
                key, params = refs.pop(ref)
                try:
                    on_record(key, {**ray.get(ref), "attempts": 1})
                except ray.exceptions.RayError as err:  # the worker died on every attempt
                    on_record(key, error_record(params, f"ray: {type(err).__name__}: {err}", attempts))
    finally:
        if started:
            ray.shutdown()
