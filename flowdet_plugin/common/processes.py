"""Helpers for the processes flowdet starts: native thread caps, the environment they are spawned with,
and a watchdog that ends a child once its parent is gone (a ``kill -9`` gives no other warning)."""

from __future__ import annotations

import os
import threading
import time
from contextlib import contextmanager

THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_threads(workers: int) -> int:
    """Native threads per worker: the CPU count shared among ``workers``, at least 1."""
    return max(1, (os.cpu_count() or 1) // max(1, workers))


def thread_env(threads: int) -> dict[str, str]:
    """Environment that caps the native thread pools a worker loads at start (before numpy)."""
    return {name: str(threads) for name in THREAD_ENV}


@contextmanager
def spawn_env(env: dict[str, str]):
    """Processes spawned inside inherit ``env``; the parent's environment is restored after."""
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


WATCHDOG_PERIOD_S = 0.25


def exit_with_parent(parent_pid: int) -> None:
    """Pool initializer: a daemon thread ends this worker as soon as its driver (``parent_pid``) is gone.

    A ``kill -9`` of the driver gives its workers no chance to be told; they are re-parented, which
    this notices within ``WATCHDOG_PERIOD_S``. Their exit closes the resource tracker's pipe, so it ends too.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(WATCHDOG_PERIOD_S)
        os._exit(1)

    threading.Thread(target=watch, name="flowdet-parent-watchdog", daemon=True).start()


@contextmanager
def native_threads(threads: int):
    """torch's and OpenCV's thread pools at ``threads`` inside, as they were after: beside a second busy
    process, two threads each spin against it. Their results do not depend on the count (tests pin it)."""
    import cv2
    import torch

    saved = torch.get_num_threads(), cv2.getNumThreads()
    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(saved[0])
        cv2.setNumThreads(saved[1])
