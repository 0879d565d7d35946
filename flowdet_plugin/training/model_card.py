"""Write the shipped detectors' model card from their training records and evaluation metrics.

Every number in the card is read from files a rerun produces::

    python -m flowdet_plugin.training.model_card \\
        --weights flowdet_plugin/detectors/weights --eval runs/eval_tiny runs/eval_complex

(``--eval`` directories hold ``metrics.json`` written by ``flowdet eval-detector``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from flowdet_plugin.detectors.weights import read_metadata
from flowdet_plugin.training.augment import AugmentConfig
from flowdet_plugin.training.evaluate import metrics_table

AUG = AugmentConfig()  # what train.py uses
RESOLUTION_NOTE = """\
**Input resolution: 480x288** (0.75 of the 640x384 camera, aspect kept, both sides divisible by 32).
Small, distant vehicles are where the paper expects flow to help, so the input keeps as many of
their pixels as the budgets allow: a vehicle at the 6 px ground-truth floor at 640x384 is 4.5 px
here, still covered by a stride-8 cell and its smallest anchor. The binding budget was training
time, not inference: ``tiny``'s 22 epochs used the whole 30 minutes this 2-core CPU allows, and
640x384 has 1.78x the pixels. Inference would have fitted (forward 8.1 ms tiny / 24.7 ms complex at
640x384 against 5.9 / 16.1 ms at 480x288, ``benchmarks/results/detectors.md``), at the cost of the
head-room Hybrid's optical flow needs within a frame. We did not train at other resolutions, so
how much accuracy on far vehicles training at 640x384 would buy is not measured. Both detectors read
the same input, so their accuracy difference is the network's, not the resolution's.

**Other input sizes, same weights.** The network is fully convolutional and its anchors are in input
pixels, so ``tiny`` also reads 320x192, 640x384 or 800x480 (``Detector.at_input_size``; the camera
frame is resized to it, up-sampled at 800x480): a vehicle then has the pixels it would have at that
resolution, inside the 0.7-1.5x scale range the training augmentation covered. These are the
actions of the ``sizes`` set; the table "Input sizes" below scores each on the same frames."""


def _design_row(name: str, record: dict) -> str:
    t = record["training"]
    arch = record["arch"]
    grids = ", ".join(
        f"s{g['stride']}: " + " ".join(f"{w:g}x{h:g}" for w, h in g["anchors"]) for g in record["layout"]["grids"]
    )
    return (
        f"| {name} | {t['parameters'] / 1e6:.2f} M | {t['macs'] / 1e9:.2f} | widths {tuple(arch['widths'])}, blocks "
        f"{tuple(arch['depths'])}, "
        f"neck {arch['neck']} | {grids} |"
    )


def comparison_table(metrics: dict[str, dict]) -> str:
    """Side-by-side mAP50 / mAP50:95 / recall of several models on the same held-out frames."""
    names = list(metrics)
    first = metrics[names[0]]
    c = first["c_th"]
    rows = [("overall", "overall", None)]
    for group in ("per_regime", "per_distance", "per_visibility", "per_difficulty"):
        rows += [(sub, group, sub) for sub in first.get(group, {})]
    head = " | ".join(f"{n} mAP50 | {n} mAP50:95 | {n} recall@{c}" for n in names)
    lines = [f"| subset | objects | {head} |", "|---|---|" + "---|" * (3 * len(names))]
    fmt = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    for label, group, sub in rows:
        cells = []
        for n in names:
            m = metrics[n][group] if sub is None else metrics[n][group][sub]
            cells += [fmt(m["mAP50"]), fmt(m["mAP50_95"]), fmt(m[f"recall@{c}"])]
        objects = (first[group] if sub is None else first[group][sub])["objects"]
        lines.append(f"| {label} | {objects} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


MAP_THRESHOLD_NOTE = "0.01 (every candidate COCO needs)"


def _pixels(metrics: dict) -> int:
    """Input pixels of an evaluated model named ``tiny`` (480x288) or ``tiny@WxH``."""
    name = str(metrics["model"])
    w, h = (480, 288) if "@" not in name else (int(v) for v in name.split("@")[1].split("x"))
    return w * h


def render_card(weights_dir: Path, eval_dirs: list[Path]) -> str:
    records = {p.stem: read_metadata(p) for p in sorted(weights_dir.glob("*.safetensors"))}
    metrics = {}
    for d in eval_dirs:
        m = json.loads((d / "metrics.json").read_text())
        metrics[Path(str(m["model"])).stem] = m
    lines = [
        "# flowdet detectors: model card",
        "",
        "YOLO-style single-stage detectors (``flowdet_plugin/detectors/network.py``), trained from scratch on",
        "flowdet's own pybullet renders of highway-env traffic. Classes: "
        + ", ".join(next(iter(records.values()))["layout"]["class_names"])
        + ".",
        "Output: three grids (strides 8, 16, 32), three anchors per cell, raw per-cell confidence and box",
        "(``flowdet_plugin/detectors/layout.py``); decoding takes a scalar or per-cell threshold, then NMS (IoU 0.2).",
        "",
        RESOLUTION_NOTE,
        "",
        "| model | parameters | GMACs | network | anchors [px at the input] |",
        "|---|---|---|---|---|",
        *(_design_row(name, rec) for name, rec in records.items()),
        "",
        "## Training data and runs",
        "",
    ]
    for name, rec in records.items():
        t = rec["training"]
        c = t["config"]
        epochs = t["history"]
        lines += [
            f"### {name}",
            "",
            f"- Command: `{t['command']}`",
            f"- Data: scenarios {', '.join(c['scenarios'])}; seeds {min(c['seeds'])}-{max(c['seeds'])} (all >= 10000, "
            "never evaluated on); "
            f"{c['clip_frames']} ticks per clip, one frame in {c['frame_step']} kept: {t['images']} images, "
            f"{t['boxes']} required boxes. "
            "Each clip has its own seeded sun direction, shading, exposure drift, sensor noise and motion blur.",
            f"- Augmentation: random scale {AUG.scale[0]}-{AUG.scale[1]} with translation, horizontal flip (p "
            f"{AUG.flip}), "
            f"brightness / contrast / saturation jitter (+-{AUG.brightness} / {AUG.contrast} / {AUG.saturation}).",
            f"- Optimiser: AdamW lr {c['lr']}, weight decay {c['weight_decay']}, batch {c['batch_size']}, "
            f"{c['epochs']} epochs, cosine schedule, "
            f"EMA {c['ema_decay']} (the EMA weights are shipped). Seed {c['seed']}.",
            f"- Trained in {t['train_seconds'] / 60:.1f} min (the epoch loop; rendering the data is separate and "
            f"cached) on {t['device']} ({t['threads']} threads, torch {t['torch']}); "
            "loss per epoch: " + ", ".join(f"{e['loss']:.3f}" for e in epochs) + ".",
            "",
        ]
    lines += ["## Evaluation on held-out seeds", ""]
    trained = {n: m for n, m in metrics.items() if "@" not in n}
    if len(trained) > 1:
        lines += ["Side by side on the same frames:", "", comparison_table(trained), ""]
    sized = {n: m for n, m in metrics.items() if n.split("@")[0] == "tiny"}
    if len(sized) > 1:
        order = sorted(sized, key=lambda n: _pixels(sized[n]))
        lines += [
            "### Input sizes",
            "",
            "`tiny` with the same weights at each network input, on the same frames (`flowdet eval-detector "
            "--model tiny --input-size WxH`); latency: the median of the evaluation's forward + decode at "
            f"c_th {MAP_THRESHOLD_NOTE} on this CPU, other work beside it (the calibrated costs are in "
            "`benchmarks/results/latency_profile.md`).",
            "",
            comparison_table({n: sized[n] for n in order}),
            "",
            "| input | median latency [ms] |",
            "|---|---|",
            *(f"| {n} | {sized[n]['latency_ms']['median']} |" for n in order),
            "",
        ]
    for name, m in trained.items():
        clips = ", ".join(f"{c['scenario']} seed {c['seed']}" for c in m["clips"])
        lines += [
            f"### {name}",
            "",
            f"Clips: {clips} (every frame). Command: `flowdet eval-detector --model {m['model']} ...` (see README).",
            "",
        ]
        lines += [metrics_table(m), ""]
    lines += [
        "## Limits",
        "",
        "- The world is flowdet's renderer: flat-shaded boxes with wheels, one road texture, no weather. These",
        "  weights know nothing of real images, and a new vehicle model or a new scenario family needs retraining.",
        "- mAP bands: annotations outside a band are treated as COCO crowd regions, so a detection on them is",
        "  neither a hit nor a false positive. Precision is not reported per band (a false detection has no band).",
        "- Latency is measured in ``benchmarks/bench_detectors.py``, not here.",
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=Path, default=Path(__file__).parent / "weights")
    parser.add_argument("--eval", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    out = args.out or args.weights / "MODEL_CARD.md"
    out.write_text(render_card(args.weights, args.eval))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
