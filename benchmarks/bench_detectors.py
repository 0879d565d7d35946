"""Detector benchmark: per-frame latency of the shipped detectors at 2 threads, stage by stage.

Stages (medians over real held-out frames, stop_and_go seed 5): resize to the network input,
network forward (torch, and onnxruntime for the exported ``tiny``), dense decoding, threshold + NMS
at c_th = 0.5 and at c_th/(1+e^2) (the lowest threshold Hybrid's ``paper`` variant can set).
Also the CPU time stolen by the hypervisor during the run, since it inflates every figure.
    python benchmarks/bench_detectors.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import tempfile
from pathlib import Path

import numpy as np
import torch
from timing import median_ms

from flowdet_plugin.common.machine import StealMeter
from flowdet_plugin.detectors.dense import decode, decode_raw
from flowdet_plugin.detectors.model import INFERENCE_THREADS, load_detector
from flowdet_plugin.detectors.network import count_macs
from flowdet_plugin.detectors.onnx_adapter import OnnxDetector, export_onnx
from flowdet_plugin.sources.clip import SimulatedClip
from scenarios.catalogue import load_scenario

THREADS = 2
LOW_THRESHOLD = 0.5 / (1 + math.e**2)


def bench_model(name: str, frames: list[np.ndarray], repeats: int) -> dict:
    det = load_detector(name, "cpu", numerics="native")  # the float32 network as deployed
    exact = load_detector(name, "cpu")  # the integer network, the same outputs on every CPU (what runs score)
    batches = [det.prepare(f)[None] for f in frames]
    raws = [det.raw_outputs(b) for b in batches]
    size = (frames[0].shape[1], frames[0].shape[0])
    grids = [decode_raw([r[0] for r in raw], det.layout, size) for raw in raws]
    for b in batches[:5]:
        det.raw_outputs(b)  # warm-up
    row = {
        "model": name,
        "input": f"{det.layout.input_width}x{det.layout.input_height}",
        "parameters": int(sum(p.numel() for p in det.net.parameters())),
        "gmacs": round(count_macs(det.net) / 1e9, 3),
        "resize_ms": median_ms(det.prepare, frames, repeats),
        "forward_ms": median_ms(det.raw_outputs, batches, repeats),
        "forward_ms_exact": median_ms(exact.raw_outputs, batches, repeats),
        "exact_outputs_max_abs_difference": float(
            max(
                np.abs(a - b).max()
                for batch in batches[:5]
                for a, b in zip(det.raw_outputs(batch), exact.raw_outputs(batch))
            )
        ),
        "dense_decode_ms": median_ms(lambda raw: decode_raw([r[0] for r in raw], det.layout, size), raws, repeats),
        "nms_ms_at_0.5": median_ms(lambda g: decode(g, 0.5, det.layout.class_names), grids, repeats),
        f"nms_ms_at_{LOW_THRESHOLD:.3f}": median_ms(
            lambda g: decode(g, LOW_THRESHOLD, det.layout.class_names), grids, repeats
        ),
        "detect_end_to_end_ms": median_ms(exact.detect, frames, repeats),
    }
    row["exact_over_native_forward"] = round(row["forward_ms_exact"] / row["forward_ms"], 2)
    row["decode_plus_nms_ms"] = round(row["dense_decode_ms"] + row["nms_ms_at_0.5"], 3)
    if name == "tiny":
        with tempfile.TemporaryDirectory() as tmp:
            onnx = OnnxDetector(export_onnx(det, Path(tmp) / "tiny.onnx"), threads=THREADS)
            onnx_batches = [onnx.prepare(f)[None] for f in frames]
            for b in onnx_batches[:5]:
                onnx.raw_outputs(b)
            row["onnxruntime_forward_ms"] = median_ms(onnx.raw_outputs, onnx_batches, repeats)
    print(row, flush=True)
    return row


def bench_resolutions(repeats: int) -> list[dict]:
    """Forward time of each design at other input sizes (the input-resolution choice of the model card).

    Architecture only: random weights, BN folded, as the shipped detectors run."""
    from flowdet_plugin.detectors.architectures import DESIGNS
    from flowdet_plugin.detectors.layout import DenseLayout, GridSpec
    from flowdet_plugin.detectors.model import fuse_batchnorm
    from flowdet_plugin.detectors.network import GridDetector

    rows = []
    for name, design in DESIGNS.items():
        for w, h in ((416, 256), (480, 288), (640, 384)):
            layout = DenseLayout(
                input_width=w,
                input_height=h,
                class_names=("car", "truck", "bus"),
                grids=[GridSpec(stride=s, anchors=((8, 6), (16, 12), (32, 24))) for s in design.strides],
            )
            net = fuse_batchnorm(GridDetector(design.arch, layout)).to(memory_format=torch.channels_last)
            x = [torch.rand(1, 3, h, w).contiguous(memory_format=torch.channels_last) for _ in range(4)]
            with torch.inference_mode():
                for xi in x:
                    net(xi)
                rows.append({"model": name, "input": f"{w}x{h}", "forward_ms": median_ms(net, x, repeats // 2)})
            print(rows[-1], flush=True)
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    torch.set_num_threads(THREADS)
    frames = [f.rgb for f in SimulatedClip(load_scenario("stop_and_go"), seed=5, frames=args.frames * 3, frame_step=3)]
    steal = StealMeter()
    rows = [bench_model(name, frames, args.repeats) for name in ("tiny", "complex")]
    resolutions = bench_resolutions(args.repeats)
    stolen = steal.fraction()
    results = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "python": platform.python_version(),
            "torch": torch.__version__,
            "threads": {"torch_inference": INFERENCE_THREADS, "onnxruntime": THREADS},
            "cpu_stolen_fraction": stolen,
        },
        "frames": f"stop_and_go seed 5, {len(frames)} frames at 640x384",
        "detectors": rows,
        "complex_over_tiny_forward": round(rows[1]["forward_ms"] / rows[0]["forward_ms"], 2),
        "forward_ms_by_input_size": resolutions,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "detectors.json").write_text(json.dumps(results, indent=2))
    low = f"nms_ms_at_{LOW_THRESHOLD:.3f}"
    lines = [
        f"Detector latency, medians over {args.repeats} calls, {results['frames']}; the torch network runs "
        f"with {INFERENCE_THREADS} thread (flowdet's fixed count), onnxruntime with {THREADS}; "
        f"CPU stolen by the hypervisor during the run: {100 * results['machine']['cpu_stolen_fraction']:.0f}%. "
        "forward ms (torch): float32 as deployed (`native`); exact: the integer network (`detectors/integer.py`), "
        "what scored runs use (the same outputs on every CPU).",
        "",
        "| model | input | params | GMACs | resize ms | forward ms (torch) | forward ms (exact) | exact / native "
        f"| max abs output difference | forward ms (onnxruntime) | dense decode ms | NMS ms @0.5 | "
        f"NMS ms @{LOW_THRESHOLD:.3f} | detect() ms (exact) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['model']} | {r['input']} | {r['parameters'] / 1e6:.2f} M | {r['gmacs']} | {r['resize_ms']} | "
            f"{r['forward_ms']} | {r['forward_ms_exact']} | {r['exact_over_native_forward']}x | "
            f"{r['exact_outputs_max_abs_difference']:.1e} | {r.get('onnxruntime_forward_ms', '–')} | "
            f"{r['dense_decode_ms']} | {r['nms_ms_at_0.5']} | {r[low]} | {r['detect_end_to_end_ms']} |"
        )
    lines += [
        "",
        f"complex / tiny forward time: {results['complex_over_tiny_forward']}x",
        "",
        "Forward time by input size (same architectures, random weights):",
        "",
        "| model | input | forward ms |",
        "|---|---|---|",
    ]
    lines += [f"| {r['model']} | {r['input']} | {r['forward_ms']} |" for r in resolutions]
    (out / "detectors.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
