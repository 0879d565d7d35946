"""A guard for the local Ray a sweep starts: when the driver dies, even by ``kill -9``, every process
it had started below it goes too.

Ray gives its direct children a parent-death signal, but the raylet's agents (``DashboardAgent``,
``RuntimeEnvAgent``) outlive a killed driver (seen with Ray 2.61: re-parented to init, still
alive a minute later). ``ProcessReaper`` starts a small process that notes the driver's
descendants (pid and start time, from ``/proc``) every ``PERIOD_S`` and holds the read end of a
pipe whose write end only the driver has. End of file on it means the driver is gone (or
``close()`` was called after a normal shutdown): it then kills those processes still running.
Linux only (``/proc``); elsewhere it does nothing.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
from pathlib import Path

PERIOD_S = 0.5


def _stat_fields(pid: int) -> list[str] | None:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def descendants(pid: int) -> dict[int, str]:
    """Every living process below ``pid``: pid -> its start time (clock ticks since boot)."""
    children: dict[int, list[int]] = {}
    start: dict[int, str] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (fields := _stat_fields(int(entry.name))) is not None and fields[0] != "Z":
            children.setdefault(int(fields[1]), []).append(int(entry.name))
            start[int(entry.name)] = fields[19]
    found: dict[int, str] = {}
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in found:
                found[child] = start[child]
                todo.append(child)
    return found


def _kill_remembered(seen: dict[int, str]) -> None:
    for pid, started in seen.items():
        fields = _stat_fields(pid)
        if fields is not None and fields[19] == started:  # the same process, not a reused pid
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def watch(driver_pid: int) -> None:
    """The reaper process: remember the driver's descendants until stdin closes, then kill them."""
    seen: dict[int, str] = {}
    while True:
        seen.update(descendants(driver_pid))
        readable, _, _ = select.select([sys.stdin.buffer], [], [], PERIOD_S)
        if readable and not os.read(sys.stdin.fileno(), 1024):
            break
    seen.pop(os.getpid(), None)
    _kill_remembered(seen)


class ProcessReaper:
    """Start with ``ProcessReaper()`` before starting the processes to guard; ``close()`` after shutting them down."""

    def __init__(self) -> None:
        self._proc = None
        if not Path("/proc/self/stat").exists():
            return
        read_end, self._write_end = os.pipe()  # both close-on-exec: no other child holds the write end
        self._proc = subprocess.Popen(
            [sys.executable, "-c", f"from flowdet_plugin.sweep.reaper import watch; watch({os.getpid()})"],
            stdin=read_end,
            start_new_session=True,
        )
        os.close(read_end)

    def close(self) -> None:
        """Closes the pipe, so the reaper kills the guarded processes still running, and waits for it to end."""
        if self._proc is not None:
            os.close(self._write_end)
            self._proc.wait(timeout=30)
            self._proc = None
