"""The world (simulation + renderer, ``sources/world.py``) in a second process, running beside the caller.

On two cores a render loop leaves one idle: the simulation and pybullet run here while the caller
applies sensor effects, ground truth and perception to the frame before. The process is forked
where the platform can (no re-import, no ``if __name__ == "__main__"`` needed in the caller's
script; it uses only what the caller had imported) and spawned elsewhere, and it sends each
``Tick`` through a bounded queue: it runs at most ``AHEAD`` ticks ahead, so memory stays flat.
Frames are the same as in one process (the same code on the same inputs); tests pin it.

Two ways to drive it: ``remote_ticks`` streams a recorded clip's ticks (the world runs ahead on the
scenario's speed profile); ``RenderProcessWorld`` steps on request (a closed loop: the controller's target
speed for tick k+1 is sent, and the world simulates and renders it while the caller perceives tick k).

While it runs, the caller keeps one thread per native pool (torch, OpenCV: ``native_threads``), so
the two processes have a core each; the pools are restored when it ends.

The process never outlives the caller: it ends with the caller's process (``exit_with_parent``),
is terminated when the caller stops reading (a run that fails or is interrupted), and an error in
it is raised in the caller with its traceback.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import queue
import signal
import time
import traceback
from collections.abc import Iterator
from contextlib import ExitStack
from multiprocessing.connection import Connection

from flowdet_plugin.common.processes import exit_with_parent, native_threads, spawn_env, thread_env
from flowdet_plugin.common.shared_ring import SharedRing
from flowdet_plugin.sources.world import ScenarioWorld
from scenarios.simulation import EgoControl

AHEAD = 4  # [ticks] the world may run ahead of the caller (a drawn tick holds ~2.7 MB at 640x384)
POLL_S = 1.0  # [s] how often a waiting caller checks that the process is still alive
WAITING_S = 1e-3  # [s] mean wait for a tick above which the world is the slower half (GroundTruthBalance)


class GroundTruthBalance:
    """Which process extracts the ground truth of the next drawn ticks: the world's while the caller keeps
    it waiting, the caller's while the caller waits for the world (a mean wait above ``WAITING_S``).

    Where the two halves cost about the same (640x384 vs 320x192, many vehicles or few, a closed loop
    or a clip) a fixed split leaves one process idle; this moves the one stage both can run. The
    objects are the same either way (the same function of the same render); only the time moves.
    """

    def __init__(self, context) -> None:
        self._world_does_it = context.Value("b", 1, lock=False)  # read by the world before each tick
        self._mean_wait = 0.0  # [s] exponential mean over the last few ticks

    def in_world(self) -> bool:
        """Whether the world's process extracts the next drawn tick's ground truth."""
        return bool(self._world_does_it.value)

    def waited(self, seconds: float) -> None:
        """The caller waited ``seconds`` for a tick."""
        self._mean_wait = 0.8 * self._mean_wait + 0.2 * seconds
        self._world_does_it.value = 0 if self._mean_wait > WAITING_S else 1


class RenderProcessError(RuntimeError):
    """The render process failed; the message carries its traceback."""


RENDER_ARRAYS = ("rgb", "depth", "instance_ids")


def _render_ring(context, spec, slots: int) -> SharedRing | None:
    """Shared slots for the renders of ``spec``'s camera; None where the child is not forked (then they are pickled)."""
    if context.get_start_method() != "fork":
        return None
    h, w = spec.camera.height, spec.camera.width
    fields = {"rgb": ((h, w, 3), "uint8"), "depth": ((h, w), "float32"), "instance_ids": ((h, w), "int32")}
    return SharedRing(context, fields, slots)


def _send(ticks, ring: SharedRing | None, tick) -> None:
    """Child: ``tick`` to the caller (a Queue or a Pipe end), its render's arrays through ``ring`` if any."""
    slot = None
    if ring is not None and tick.out is not None:
        slot = ring.put({name: getattr(tick.out, name) for name in RENDER_ARRAYS})
        tick = dataclasses.replace(tick, out=dataclasses.replace(tick.out, **dict.fromkeys(RENDER_ARRAYS)))
    (ticks.send if isinstance(ticks, Connection) else ticks.put)(("tick", (tick, slot)))


def _received(ring: SharedRing | None, item):
    tick, slot = item
    if slot is not None:
        tick.out = dataclasses.replace(tick.out, **ring.take(slot))
    return tick


def _child_start(parent_pid: int) -> None:
    """A child ends with its parent, and leaves Ctrl-C to it (the parent stops it and says "interrupted")."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    exit_with_parent(parent_pid)


def _produce(clip, ticks: multiprocessing.Queue, ring: SharedRing | None, balance, parent_pid: int) -> None:
    """Child: every tick of ``clip`` into ``ticks``, then ("end", None); ("error", text) if it fails."""
    _child_start(parent_pid)
    try:
        for tick in clip.ticks(balance.in_world):
            _send(ticks, ring, tick)
        ticks.put(("end", None))
    except BaseException as exc:  # noqa: BLE001  (every failure is reported to the caller)
        ticks.put(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


def _context():
    return multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")


def _start(context, target, args: tuple) -> multiprocessing.Process:
    with spawn_env(thread_env(1)):  # a spawned child's native pools: one thread each
        process = context.Process(target=target, args=(*args, os.getpid()), name="flowdet-render", daemon=True)
        process.start()
    return process


def _next(ticks, process: multiprocessing.Process, name: str, balance: GroundTruthBalance):
    """The next ("tick", Tick) or ("end", None) from the child (through a Queue or a Pipe end); its error
    raised here; the wait told to ``balance``."""
    start = time.perf_counter()
    while True:
        try:
            if isinstance(ticks, Connection):
                if not ticks.poll(POLL_S):
                    raise queue.Empty
                kind, item = ticks.recv()
            else:
                kind, item = ticks.get(timeout=POLL_S)
        except queue.Empty:
            if not process.is_alive():
                raise RenderProcessError(
                    f"the render process of {name!r} ended without a result (exit code {process.exitcode})"
                ) from None
            continue
        if kind == "error":
            raise RenderProcessError(f"the render process of {name!r} failed: {item}")
        balance.waited(time.perf_counter() - start)
        return kind, item


def _stop(process: multiprocessing.Process, ring: SharedRing | None, *queues: multiprocessing.Queue) -> None:
    if process.is_alive():
        process.terminate()
    process.join(timeout=5.0)
    for q in queues:
        q.close()
        q.cancel_join_thread()
    if ring is not None:
        ring.close()


def remote_ticks(clip) -> Iterator:
    """The ticks of ``clip`` (a ``SimulatedClip``) as ``clip.ticks()`` gives them, made in a second process."""
    context = _context()
    ticks, ring = context.Queue(maxsize=AHEAD), _render_ring(context, clip.spec, AHEAD + 1)
    balance = GroundTruthBalance(context)
    process = _start(context, _produce, (clip, ticks, ring, balance))
    try:
        with native_threads(1):
            while True:
                kind, item = _next(ticks, process, clip.spec.name, balance)
                if kind == "end":
                    return
                yield _received(ring, item)
    finally:
        _stop(process, ring, ticks)


def _serve(spec, seed: int, maker, renderer: str, conn: Connection, ring, balance, parent_pid: int) -> None:
    """Child: tick 0, then one more tick per ("step", ego control) request, until ("stop", None)."""
    _child_start(parent_pid)
    try:
        world = InProcessWorld(spec, seed, maker, renderer=renderer, ground_truth=balance.in_world)
        try:
            _send(conn, ring, world.receive())
            while (request := conn.recv())[0] == "step":
                world.request(request[1])
                _send(conn, ring, world.receive())
        finally:
            world.close()
    except BaseException as exc:  # noqa: BLE001  (every failure is reported to the caller)
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


class InProcessWorld:
    """A ``ScenarioWorld`` driven by requests, in this process: ``receive()`` gives tick 0, then after each
    ``request(control)`` the next tick (``RenderProcessWorld``'s protocol, nothing run ahead). ``ground_truth()``:
    whether to extract each tick's ground truth here (``GroundTruthBalance.in_world`` in the render process)."""

    def __init__(self, spec, seed: int, maker, *, renderer: str = "tiny", ground_truth=lambda: True) -> None:
        self.world = ScenarioWorld(spec, seed, maker, renderer=renderer)
        self._index, self._target, self._ground_truth = -1, None, ground_truth

    def request(self, control: EgoControl | None) -> None:
        """Sets the ego's control for the next tick (None: the scenario's profile)."""
        self._target = control

    def receive(self):
        """The next tick: tick 0 first, then the world stepped once under the requested control."""
        if self._index >= 0:
            self.world.step(self._target)
        self._index += 1
        return self.world.tick(self._index, ground_truth=self._ground_truth())

    def close(self) -> None:
        """Closes the world (simulation and renderer)."""
        self.world.close()


class RenderProcessWorld:
    """``InProcessWorld``'s protocol with the world in a second process: after ``request(control)`` it simulates
    and renders the next tick while the caller works; ``receive()`` waits for it. Requests and ticks go
    through a pipe, sent by the calling thread (a Queue's feeder thread would wait for the GIL while the
    caller works)."""

    def __init__(self, spec, seed: int, maker, *, renderer: str = "tiny") -> None:
        context = _context()
        self._name = spec.name
        self._conn, child = context.Pipe()
        self._ring, self._balance = _render_ring(context, spec, 2), GroundTruthBalance(context)
        self._process = _start(context, _serve, (spec, seed, maker, renderer, child, self._ring, self._balance))
        child.close()
        self._threads = ExitStack()
        self._threads.enter_context(native_threads(1))

    def request(self, control: EgoControl | None) -> None:
        """Asks the render process for the next tick under this ego control (None: the profile)."""
        self._conn.send(("step", control))

    def receive(self):
        """The next tick from the render process, waiting for it; its error raised here."""
        return _received(self._ring, _next(self._conn, self._process, self._name, self._balance)[1])

    def close(self) -> None:
        """Stops the render process (terminated if it does not end within 5 s) and restores the native thread pools."""
        if self._process.is_alive():
            try:
                self._conn.send(("stop", None))
            except OSError:  # the child is gone already
                pass
            self._process.join(timeout=5.0)
        _stop(self._process, self._ring)
        self._conn.close()
        self._threads.close()
