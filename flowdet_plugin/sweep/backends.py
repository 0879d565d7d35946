"""Where a sweep's runs execute: ``local`` (a process pool, the default) or ``ray``.

Both call ``on_record(key, record)`` in the parent as each run finishes. A run that raises comes
back as an ``error`` record (its traceback kept) and the sweep goes on. A worker that dies (killed,
out of memory) costs only the run it held: that run is retried up to ``attempts`` times in all, then
recorded as an error. An interrupt (Ctrl-C, SIGTERM) stops dispatching at once; the runs that finish
within a few seconds are recorded, the rest cancelled. Each worker gets cpu_count / workers threads for
every native pool (torch, OpenMP, OpenBLAS, OpenCV): with the default pools two workers on two cores
spin against each other and a render loop runs 2-10x slower.

Workers never outlive their driver: local workers watch their parent and exit when it is gone
(``exit_with_parent``); a local Ray started here is guarded by a ``ProcessReaper`` (its agents
outlive a killed driver otherwise); on a cluster Ray ends a job's tasks when its driver exits.

On a cluster this project's own packages reach the nodes through Ray's ``runtime_env`` (``py_modules``,
``cluster_runtime_env``): nothing of flowdet is installed there. Its third-party dependencies (torch,
highway-env, pybullet, OpenCV...) are not shipped: every node's Python must have them (the same image).
"""

from __future__ import annotations

import os
import socket
import traceback
from collections.abc import Callable
from importlib.util import find_spec

from flowdet_plugin.common.processes import thread_env, worker_threads
from flowdet_plugin.common.progress import ENV as PROGRESS_ENV
from flowdet_plugin.sweep.pool import GRACE_S, Task, run_pool
from flowdet_plugin.sweep.reaper import ProcessReaper

OnRecord = Callable[[str, dict], None]
PACKAGES = ("flowdet_plugin", "scenarios", "renderers")  # the project's top-level packages, as pyproject lists them
UPLOAD_EXCLUDES = ["__pycache__/", "*.pyc"]  # gitignore patterns, relative to each package's folder


def error_record(params: dict, message: str, attempts: int, *, details: str = "") -> dict:
    """``message``: what went wrong, in a line or a few; ``details``: the traceback."""
    return {"params": params, "status": "error", "error": message, "traceback": details, "attempts": attempts}


def safe_execute(params: dict, out: str, threads: int) -> dict:
    """``tasks.execute`` in a worker, with the exception turned into an error record."""
    import cv2
    import torch

    from flowdet_plugin.sweep.tasks import execute

    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    os.environ[PROGRESS_ENV] = "off"  # this worker's own process: the sweep's one bar shows its runs
    try:
        return execute(params, out, threads)
    except Exception as exc:  # noqa: BLE001  (any failure of a run is that run's result)
        return error_record(params, f"{type(exc).__name__}: {exc}", 1, details=traceback.format_exc())


def run_local(
    tasks: list[Task],
    workers: int,
    on_record: OnRecord,
    *,
    attempts: int = 3,
    execute: Callable[[dict, str, int], dict] = safe_execute,
) -> None:
    """Run ``tasks`` on ``workers`` processes of their own (``sweep/pool.py``: a dying worker costs only its
    task, an interrupt stops at once). ``execute(params, out, threads)`` runs one task in a worker (a
    module-level function)."""
    workers = max(1, min(workers, len(tasks)))  # one task needs one worker, with every core
    run_pool(
        tasks,
        workers=workers,
        threads=worker_threads(workers),
        execute=execute,
        on_record=on_record,
        on_lost=lambda task, tries: error_record(task[1], f"its worker died {tries} times running it", tries),
        attempts=attempts,
    )


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``RuntimeError`` naming ``address`` (``HOST:PORT`` or ``ray://HOST:PORT``) when nothing accepts a TCP
    connection there within ``timeout_s`` [s]; Ray itself would retry for minutes."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise RuntimeError(f"--address {address}: expected HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise RuntimeError(f"--address {address}: no Ray cluster answers there ({exc.strerror or exc})") from None


def package_dirs() -> list[str]:
    """The folder of each of ``PACKAGES`` as this driver imports them (found without importing them)."""
    dirs = []
    for name in PACKAGES:
        spec = find_spec(name)
        if spec is None or spec.origin is None:
            raise RuntimeError(f"backend 'ray': cannot find package {name} to ship to the cluster")
        dirs.append(os.path.dirname(spec.origin))
    return dirs


def cluster_runtime_env(threads: int) -> dict:
    """Ray's ``runtime_env`` for a job on a cluster: the thread caps of ``thread_env`` and this project's
    packages as ``py_modules``.

    Each package folder is zipped whole (package data included: detector and selection weights,
    scenario and suite YAMLs, report templates; about 5 MiB zipped in all, Ray refuses 512 MiB),
    bytecode caches left out; Ray uploads it once per content hash and puts it first on the workers'
    ``sys.path``, before any installed copy. Third-party dependencies are not in it.
    """
    return {"env_vars": thread_env(threads), "py_modules": package_dirs(), "excludes": list(UPLOAD_EXCLUDES)}


def ray_execute(params: dict, out: str, threads: int) -> dict:
    """``safe_execute`` in a Ray worker; the record also names the Ray node that ran it (``node``)."""
    import ray

    return {**safe_execute(params, out, threads), "node": ray.get_runtime_context().get_node_id()}


def run_ray(
    tasks: list[Task], workers: int, on_record: OnRecord, *, address: str | None = None, attempts: int = 3
) -> None:
    """Run ``tasks`` on Ray: the cluster at ``address``, or a local one with ``workers`` CPUs.

    On a cluster this project's packages travel with the job (``cluster_runtime_env``): the nodes need
    no flowdet install, only its third-party dependencies (torch, highway-env, pybullet, ...) in their
    Python, as on this machine (the same image). A local Ray runs on this machine's install.
    Each record also names the Ray node that ran it (``node``).
    """
    try:
        import ray
    except ImportError:
        raise RuntimeError("backend 'ray' needs Ray: pip install 'flowdet[ray]'") from None
    started = not ray.is_initialized()  # a cluster's address is checked by run_sweep, before anything is created
    threads = worker_threads(workers)
    reaper = ProcessReaper() if started and address is None else None  # a local Ray dies with this driver
    if started:
        ray.init(
            address=address,
            num_cpus=None if address else workers,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
            runtime_env=cluster_runtime_env(threads) if address else {"env_vars": thread_env(threads)},
        )
    try:
        remote = ray.remote(num_cpus=1, max_retries=attempts - 1)(ray_execute)
        refs = {remote.remote(params, out, threads): (key, params) for key, params, out in tasks}

        def record(done) -> None:
            for ref in done:
                key, params = refs.pop(ref)
                try:
                    on_record(key, {**ray.get(ref), "attempts": 1})
                except ray.exceptions.RayError as err:  # the worker died on every attempt
                    on_record(key, error_record(params, f"ray: {type(err).__name__}: {err}", attempts))

        try:
            while refs:
                record(ray.wait(list(refs), num_returns=1)[0])
        except KeyboardInterrupt:  # stop: the runs that finish within the grace period are kept, the rest cancelled
            record(ray.wait(list(refs), num_returns=len(refs), timeout=GRACE_S)[0])
            for ref in refs:
                ray.cancel(ref, force=True)
            raise
    finally:
        if started:
            ray.shutdown()
        if reaper is not None:
            reaper.close()
