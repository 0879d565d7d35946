"""The local worker pool: a dying worker costs only the task it held, an interrupt stops at once and keeps
what finished."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

from flowdet_plugin.sweep.backends import run_local
from flowdet_plugin.sweep.pool import GRACE_S


def mark_and_maybe_die(params: dict, out: str, threads: int) -> dict:
    """A task that notes it started (``out``.started) and, for ``params["die"]``, kills its own worker."""
    Path(out + ".started").write_text(str(os.getpid()))
    if params.get("die"):
        os.kill(os.getpid(), signal.SIGKILL)  # as the kernel's OOM killer does
    time.sleep(params.get("sleep_s", 0.0))
    return {"params": params, "status": "ok", "result": {"i": params["i"]}}


def _tasks(folder: Path, n: int, extra: dict[int, dict]) -> list[tuple[str, dict, str]]:
    return [(f"k{i}", {"i": i, **extra.get(i, {})}, str(folder / f"k{i}")) for i in range(n)]


def test_a_worker_that_dies_fails_only_the_run_it_held(tmp_path):
    records: dict[str, dict] = {}
    tasks = _tasks(tmp_path, 12, {3: {"die": True}})
    run_local(tasks, 2, records.__setitem__, attempts=3, execute=mark_and_maybe_die)
    assert sorted(records) == sorted(k for k, _, _ in tasks)
    failed = {k: r for k, r in records.items() if r["status"] != "ok"}
    assert list(failed) == ["k3"] and failed["k3"]["attempts"] == 3
    assert "its worker died 3 times running it" in failed["k3"]["error"]
    assert all(r["attempts"] == 1 for k, r in records.items() if k != "k3")  # nobody else was retried


def test_an_interrupt_stops_dispatching_keeps_what_finished_and_cancels_the_rest(tmp_path):
    records: dict[str, dict] = {}
    tasks = _tasks(tmp_path, 8, {i: {"sleep_s": 0.2 if i < 2 else 60.0} for i in range(8)})
    timer = threading.Timer(6.0, os.kill, (os.getpid(), signal.SIGINT))  # after the first two (worker start ~2 s)
    timer.start()
    start = time.monotonic()
    try:
        run_local(tasks, 2, records.__setitem__, execute=mark_and_maybe_die)
    except KeyboardInterrupt:
        pass
    else:
        raise AssertionError("the interrupt was swallowed")
    finally:
        timer.cancel()
    took = time.monotonic() - start
    assert took < 6.0 + GRACE_S + 8.0, took  # not the 60 s a running task would take
    assert {"k0", "k1"} <= set(records) and all(r["status"] == "ok" for r in records.values())
    started = sorted(p.name for p in tmp_path.glob("*.started"))
    assert len(started) <= 4 and "k7.started" not in started  # nothing was dispatched after the interrupt
