"""The world's half of a clip (simulation + renderer) in a second process, running ahead of the caller.

On two cores a render loop leaves one idle: the simulation and pybullet run here while the caller
applies sensor effects, ground truth and perception to the frame before. The process is forked
where the platform can (no re-import, no ``if __name__ == "__main__"`` needed in the caller's
script; it uses only what the caller had imported) and spawned elsewhere, and it sends each
``Tick`` through a bounded queue: it runs at most ``AHEAD`` ticks ahead, so memory stays flat.
Frames are the same as in one process (the same code on the same inputs); tests pin it.

The process never outlives the caller: it ends with the caller's process (``exit_with_parent``),
is terminated when the caller stops reading (a run that fails or is interrupted), and an error in
it is raised in the caller with its traceback.
"""

from __future__ import annotations

import multiprocessing
import os
import queue
import traceback
from collections.abc import Iterator

from flowdet_plugin.common.processes import exit_with_parent, spawn_env, thread_env

AHEAD = 4  # [ticks] the world may run ahead of the caller (a drawn tick holds ~2.7 MB at 640x384)
POLL_S = 1.0  # [s] how often a waiting caller checks that the process is still alive


class RenderProcessError(RuntimeError):
    """The render process failed; the message carries its traceback."""


def _produce(clip, ticks: multiprocessing.Queue, parent_pid: int) -> None:
    """Child: every tick of ``clip`` into ``ticks``, then ("end", None); ("error", text) if it fails."""
    exit_with_parent(parent_pid)
    try:
        for tick in clip.ticks():
            ticks.put(("tick", tick))
        ticks.put(("end", None))
    except BaseException as exc:  # noqa: BLE001  (every failure is reported to the caller)
        ticks.put(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


def remote_ticks(clip) -> Iterator:
    """The ticks of ``clip`` (a ``SimulatedClip``) as ``clip.ticks()`` gives them, made in a second process."""
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    ticks = context.Queue(maxsize=AHEAD)
    with spawn_env(thread_env(1)):  # a spawned child's native pools: one thread each
        process = context.Process(target=_produce, args=(clip, ticks, os.getpid()), name="flowdet-render", daemon=True)
        process.start()
    try:
        while True:
            try:
                kind, item = ticks.get(timeout=POLL_S)
            except queue.Empty:
                if not process.is_alive():
                    raise RenderProcessError(
                        f"the render process of {clip.spec.name!r} ended without a result "
                        f"(exit code {process.exitcode})"
                    ) from None
                continue
            if kind == "end":
                return
            if kind == "error":
                raise RenderProcessError(f"the render process of {clip.spec.name!r} failed: {item}")
            yield item
    finally:
        if process.is_alive():
            process.terminate()
        process.join(timeout=5.0)
        ticks.close()
        ticks.cancel_join_thread()
