"""Experiment tasks on the sweep's local process pool: one task per clip, a failure reported with its clip."""

from __future__ import annotations

import importlib
import traceback

from flowdet_plugin.sweep.backends import run_local


def guarded_task(params: dict, out: str, threads: int) -> dict:
    """Run ``params["task"]`` ('module:function', called with (params, out)) in a pool worker with ``threads``
    native threads; an exception comes back as an error record."""
    import cv2
    import torch

    torch.set_num_threads(threads)
    cv2.setNumThreads(threads)
    module, name = params["task"].split(":")
    try:
        return {"status": "ok", **getattr(importlib.import_module(module), name)(params, out)}
    except Exception as exc:  # noqa: BLE001  (reported with the clip it belongs to)
        return {
            "status": "error",
            "params": params,
            "error": f"{type(exc).__name__}: {exc}",
            "tb": traceback.format_exc(),
        }


def run_tasks(what: str, tasks: list[tuple[str, dict, str]], workers: int) -> dict[str, dict]:
    """Key -> result of every task; a ``RuntimeError`` naming ``what`` and the first failure if any failed."""
    done: dict[str, dict] = {}
    run_local(tasks, workers, done.__setitem__, execute=guarded_task)
    failed = [r for r in done.values() if r.get("status") != "ok"]
    if failed:
        raise RuntimeError(
            f"{what}: {len(failed)} task(s) failed; first: {failed[0]['error']}\n{failed[0].get('tb', '')}"
        )
    return done
