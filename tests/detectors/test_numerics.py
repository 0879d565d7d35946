"""Same seed and config, same bytes: whatever thread counts the caller's torch, OpenCV and OpenMP hold,
and on a CPU with narrower vector units (emulated here by capping torch, MKL, oneDNN, OpenBLAS, NumPy
and OpenCV at AVX2 in a second process)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from flowdet_plugin.detectors.model import INFERENCE_THREADS, load_detector
from flowdet_plugin.runs.config import RunConfig
from flowdet_plugin.runs.run import run_scenario

AVX2_CPU = {
    "ATEN_CPU_CAPABILITY": "avx2",
    "MKL_ENABLE_INSTRUCTIONS": "AVX2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "OPENBLAS_CORETYPE": "Haswell",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4",
    "OPENCV_CPU_DISABLE": "AVX512_SKX,AVX512_COMMON,AVX512_CLX,AVX512_CNL,AVX512_ICL,AVX512_KNL,AVX512_KNM",
}
RUN_ARGS = ["stop_and_go", "--frames", "12", "--size", "160x96", "--policy", "hybrid", "--no-video"]


@pytest.fixture
def caller_threads():
    """Sets the caller's torch and OpenCV pools; restores them after the test."""
    saved = torch.get_num_threads(), cv2.getNumThreads()

    def set_threads(n: int) -> None:
        torch.set_num_threads(n)
        cv2.setNumThreads(n)

    yield set_threads
    set_threads(saved[0])
    cv2.setNumThreads(saved[1])


def test_detector_outputs_are_the_same_at_any_caller_thread_count(caller_threads):
    exact, native = load_detector("tiny"), load_detector("tiny", numerics="native")
    assert (exact.numerics, native.numerics) == ("exact", "native")
    batch = exact.prepare(np.random.default_rng(0).integers(0, 255, (192, 320, 3), dtype=np.uint8))[None]
    outputs = {}
    for threads in (1, 2, 4):
        caller_threads(threads)
        outputs[threads] = exact.raw_outputs(batch)
        assert (torch.get_num_threads(), cv2.getNumThreads()) == (threads, threads)  # the caller's, restored
    for threads in (2, 4):
        assert all(a.tobytes() == b.tobytes() for a, b in zip(outputs[1], outputs[threads]))
    assert all(o.dtype == np.float32 for o in outputs[1])
    # the exact outputs are the float32 network's, to float32's precision
    close = [np.abs(a - b).max() for a, b in zip(outputs[1], native.raw_outputs(batch))]
    assert max(close) < 1e-4
    assert INFERENCE_THREADS == 1
    with pytest.raises(ValueError, match="numerics: expected one of exact, native"):
        load_detector("tiny", numerics="fast")


def _outputs(folder) -> tuple[bytes, dict]:
    summary = json.loads((folder / "summary.json").read_text())
    for name in ("wall_ms_per_frame", "frames_per_second", "stage_ms", "config", "manifest"):
        summary.pop(name, None)
    return (folder / "frames.jsonl").read_bytes(), summary


@pytest.mark.slow
def test_a_run_writes_the_same_bytes_at_any_thread_count_and_on_an_avx2_cpu(tmp_path, caller_threads):
    """In this process at 1, 2 and 4 threads (one process); in others (render process) with OMP_NUM_THREADS=1
    and on an emulated AVX2 CPU with OMP_NUM_THREADS=4."""
    runs = {}
    for threads in (1, 2, 4):
        caller_threads(threads)
        cfg = RunConfig(scenario="stop_and_go", frames=12, size="160x96", policy="hybrid", video=False)
        run_scenario(cfg.model_copy(update={"render_process": False}), tmp_path / f"here{threads}")
        runs[f"here{threads}"] = _outputs(tmp_path / f"here{threads}")
    for name, extra in (("omp1", {"OMP_NUM_THREADS": "1"}), ("avx2", {**AVX2_CPU, "OMP_NUM_THREADS": "4"})):
        out = tmp_path / name
        command = [sys.executable, "-c", "import sys; from flowdet_plugin.cli import main; sys.exit(main())"]
        subprocess.run(
            [*command, "run", *RUN_ARGS, "--out", str(out)],
            env={**os.environ, **extra},
            check=True,
            capture_output=True,
        )
        runs[name] = _outputs(out)
    reference = runs.pop("here1")
    assert reference[0].count(b"\n") == 12
    for name, outputs in runs.items():
        assert outputs[0] == reference[0], f"frames.jsonl differs: {name}"
        assert outputs[1] == reference[1], f"summary.json differs: {name}"


def test_a_measured_latency_times_the_network_as_deployed_and_a_modelled_one_keeps_it_exact():
    from flowdet_plugin.perception.step import PerceptionStep

    for latency, numerics in (("measured", "native"), ("model", "exact")):
        step = PerceptionStep(latency=latency)
        assert {r.odn.numerics for r in step.runners} == {numerics}, latency
