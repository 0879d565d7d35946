"""A pool of worker processes that knows which task each worker holds.

Each worker (spawned: nothing shared with the parent) takes one task at a time over its own pipe and
sends its record back. The parent waits on every busy worker's pipe and process sentinel at once, so:

- a worker that dies (killed, out of memory) costs only the task it held: that task is tried again on a
  new worker up to ``attempts`` times in all, then recorded as an error; a task no worker took is never
  touched;
- Ctrl-C or SIGTERM in the parent (``KeyboardInterrupt``) stops dispatching at once; the tasks running
  then get ``grace_s`` [s] to finish (their records are kept), the rest are cancelled with their worker.

Workers ignore SIGINT (a terminal's Ctrl-C reaches the whole process group): only the parent decides.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections import Counter, deque
from collections.abc import Callable
from multiprocessing.connection import Connection, wait

from flowdet_plugin.common.processes import exit_with_parent, spawn_env, thread_env

Task = tuple[str, dict, str]  # key, parameters, artefact directory
Execute = Callable[[dict, str, int], dict]
GRACE_S = 3.0  # [s] running tasks may finish after an interrupt; then they are cancelled


def _serve(conn: Connection, parent_pid: int, execute: Execute, threads: int) -> None:
    """A worker: run each task the parent sends until it sends None (or goes)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_with_parent(parent_pid)
    while (task := conn.recv()) is not None:
        params, out = task
        conn.send(execute(params, out, threads))


class _Worker:
    """One worker process and the task it holds (None: idle)."""

    def __init__(self, execute: Execute, threads: int) -> None:
        context = multiprocessing.get_context("spawn")
        self.conn, child = context.Pipe()
        # not a daemon: a task may start processes of its own (the render process); the worker ends with its
        # parent all the same (``exit_with_parent``), and ``run_pool`` stops every worker before it returns
        self.process = context.Process(target=_serve, args=(child, os.getpid(), execute, threads))
        with spawn_env(thread_env(threads)):  # its native pools capped from its first import
            self.process.start()
        child.close()
        self.execute, self.threads = execute, threads
        self.task: Task | None = None

    def give(self, task: Task) -> None:
        self.task = task
        self.conn.send((task[1], task[2]))

    def stop(self) -> None:
        """Ends the process: told to when idle, terminated when it still holds a task."""
        if self.process.is_alive():
            if self.task is None:
                try:
                    self.conn.send(None)
                except OSError:
                    pass
                self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.terminate()
                self.process.join(timeout=5)
            if self.process.is_alive():
                self.process.kill()
                self.process.join()
        self.conn.close()


def run_pool(
    tasks: list[Task],
    *,
    workers: int,
    threads: int,
    execute: Execute,
    on_record: Callable[[str, dict], None],
    on_lost: Callable[[Task, int], dict],
    attempts: int = 3,
    grace_s: float = GRACE_S,
) -> None:
    """Run ``tasks`` on ``workers`` processes; ``on_record(key, record)`` in the parent as each finishes
    (``record["attempts"]``: the tries it took), ``on_lost(task, tries)`` the record of a task whose worker
    died ``attempts`` times. Raises the ``KeyboardInterrupt`` that stopped it, after the grace period."""
    pending, tried = deque(tasks), Counter()
    pool = [_Worker(execute, threads) for _ in range(max(1, min(workers, len(pending))))]
    try:
        while pending or any(w.task for w in pool):
            for w in pool:
                if w.task is None and pending:
                    w.give(pending.popleft())
            _collect(pool, tried, pending, on_record=on_record, on_lost=on_lost, attempts=attempts, timeout=None)
    except KeyboardInterrupt:
        pending.clear()  # nothing more starts
        deadline = time.monotonic() + grace_s
        while any(w.task for w in pool) and (left := deadline - time.monotonic()) > 0:
            _collect(pool, tried, pending, on_record=on_record, on_lost=on_lost, attempts=0, timeout=left)
        raise
    finally:
        for w in pool:
            w.stop()


def _collect(pool: list[_Worker], tried: Counter, pending: deque, *, on_record, on_lost, attempts, timeout) -> None:
    """Wait for a busy worker's record or death; a dead worker's task is queued again or, after ``attempts``
    tries, recorded as lost, and the worker replaced (``attempts`` 0, while stopping: neither)."""
    busy = [w for w in pool if w.task is not None]
    ready = set(wait([x for w in busy for x in (w.conn, w.process.sentinel)], timeout=timeout))
    for w in busy:
        key = w.task[0]
        if w.conn in ready:
            try:
                record = w.conn.recv()
            except (EOFError, OSError):
                record = None  # it died while sending: as a death below
            if record is not None:
                tried[key] += 1
                w.task = None
                on_record(key, {**record, "attempts": tried[key]})
                continue
        if w.process.sentinel in ready or not w.process.is_alive():
            tried[key] += 1
            task, w.task = w.task, None
            w.stop()
            if not attempts:  # stopping: the task is cancelled, the worker not replaced
                continue
            if tried[key] < attempts:
                pending.appendleft(task)
            else:
                on_record(key, on_lost(task, tried[key]))
            pool[pool.index(w)] = _Worker(w.execute, w.threads)
