"""Same seed and config, same bytes: whatever thread counts the caller's torch, OpenCV and OpenMP hold,
and on a CPU with narrower vector units (emulated here by capping torch, MKL, oneDNN, OpenBLAS, NumPy
and OpenCV at AVX2, and at SSE4.1, below any CPU CI runs on, in a second process whose caps are checked)."""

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
SSE41_CPU = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
    "ONEDNN_MAX_CPU_ISA": "SSE41",
    "OPENBLAS_CORETYPE": "Nehalem",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3,X86_V4",
    "OPENCV_CPU_DISABLE": "AVX,FP16,AVX2,FMA3",
}
# What each library reports it uses, in a process started with the caps: (torch's ATen, oneDNN, NumPy's
# dispatch of AVX2 and beyond, OpenCV's AVX2 (feature 11)).
CAP_PROBE = """
import cv2, numpy as np, torch
from numpy._core._multiarray_umath import __cpu_features__ as numpy_features
from flowdet_plugin.detectors.model import load_detector
load_detector("tiny").raw_outputs(np.zeros((1, 192, 320, 3), np.uint8))
aten, avx2 = torch.backends.cpu.get_cpu_capability(), cv2.checkHardwareSupport(11)
print("ATEN", aten, "X86_V3", numpy_features["X86_V3"], "CV_AVX2", avx2)
"""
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
    # the integer network's outputs are the float32 network's to within its quantization (on noise, beyond the
    # calibrated ranges, inputs saturate; on held-out frames the scores are the same: docs/detectors.md)
    sigmoid = lambda a: 1.0 / (1.0 + np.exp(-a))  # noqa: E731
    close = [np.abs(sigmoid(a) - sigmoid(b)).max() for a, b in zip(outputs[1], native.raw_outputs(batch))]
    assert 0.0 < max(close) < 0.15
    assert INFERENCE_THREADS == 1
    with pytest.raises(ValueError, match="numerics: expected one of exact, native"):
        load_detector("tiny", numerics="fast")


def _outputs(folder) -> tuple[bytes, dict]:
    summary = json.loads((folder / "summary.json").read_text())
    for name in ("wall_ms_per_frame", "frames_per_second", "stage_ms", "config", "manifest"):
        summary.pop(name, None)
    return (folder / "frames.jsonl").read_bytes(), summary


def test_the_sse41_caps_take_in_every_library_the_run_uses():
    """Without this the SSE4.1 run below could pass on a CPU whose libraries ignore the caps."""
    done = subprocess.run(
        [sys.executable, "-c", CAP_PROBE],
        env={**os.environ, **SSE41_CPU, "ONEDNN_VERBOSE": "1"},
        check=True,
        capture_output=True,
        text=True,
    )
    assert "isa:Intel SSE4.1" in done.stdout, "oneDNN ignored ONEDNN_MAX_CPU_ISA"
    assert "ATEN DEFAULT X86_V3 False CV_AVX2 False" in done.stdout


@pytest.mark.slow
def test_a_run_writes_the_same_bytes_at_any_thread_count_and_on_older_cpus(tmp_path, caller_threads):
    """In this process at 1, 2 and 4 threads (one process); in others (render process) on an emulated AVX2 CPU
    with OMP_NUM_THREADS=1 and on an emulated SSE4.1 CPU with OMP_NUM_THREADS=4."""
    runs = {}
    for threads in (1, 2, 4):
        caller_threads(threads)
        cfg = RunConfig(scenario="stop_and_go", frames=12, size="160x96", policy="hybrid", video=False)
        run_scenario(cfg.model_copy(update={"render_process": False}), tmp_path / f"here{threads}")
        runs[f"here{threads}"] = _outputs(tmp_path / f"here{threads}")
    older = (("avx2_omp1", {**AVX2_CPU, "OMP_NUM_THREADS": "1"}), ("sse41_omp4", {**SSE41_CPU, "OMP_NUM_THREADS": "4"}))
    for name, extra in older:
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
