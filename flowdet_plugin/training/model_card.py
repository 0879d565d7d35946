"""Write the shipped detectors' model card from their training records and evaluation metrics.

Every number in the card is read from files a rerun produces::

    python -m flowdet_plugin.training.model_card \\
        --weights flowdet_plugin/detectors/weights --eval runs/eval_tiny runs/eval_complex \\
        --figure docs/figures/detection_range.png

(``--eval`` directories hold ``metrics.json`` written by ``flowdet eval-detector``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from flowdet_plugin.detectors.architectures import DESIGNS
from flowdet_plugin.detectors.model import WEIGHTS_DIR
from flowdet_plugin.detectors.weights import read_metadata
from flowdet_plugin.training.augment import AugmentConfig
from flowdet_plugin.training.detection_range import RangeCurve
from flowdet_plugin.training.evaluate import metrics_table

AUG = AugmentConfig()  # what train.py uses
RESOLUTION_NOTE = """\
**Input resolution.** ``tiny`` reads the 640x384 camera frame as it is; ``complex`` reads it
up-sampled to 800x480. An AEB or ACC at 60-80 km/h must find a stopped car 60-90 m ahead, where a
car is 9x8 px at 640x384: the stride-8 grid then has about one cell per car, and up-sampling gives
``complex`` 1.56 times the cells on it. Both are trained on the same images (stored at 640x384,
each training view warped onto the network's input). The paper's pair (``odn``, ``hybrid``) runs
``tiny`` at 480x288 (``selection/config.py``, ``PAPER_INPUT_SIZE``): at 640x384 Hybrid's cycle is
about the paper's b ratio times ODN's, and the pair would have nothing to trade.

**Other input sizes, same weights.** The network is fully convolutional and its anchors are in input
pixels, so ``tiny`` also reads 320x192, 480x288 or 800x480 (``Detector.at_input_size``; the camera
frame is resized to it, up-sampled at 800x480): a vehicle then has the pixels it would have at that
resolution, inside the 0.5-1.6x scale range the training augmentation covers. These are the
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
FAR = "far >=50 m"


def range_table(evals: dict[str, tuple[dict, RangeCurve | None]]) -> str:
    """One row per evaluated model: accuracy on far vehicles and the range probe (``training/detection_range.py``)."""
    lines = [
        "| model | mAP50 | far mAP50 | far recall@0.5 | far recall at precision >= 0.9 (threshold) | stopped car first "
        "detected, median [m] | detected in >= 90 % of frames up to [m] |",
        "|---|---|---|---|---|---|---|",
    ]
    fmt = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    for name, (m, curve) in evals.items():
        far = m["per_distance"][FAR]
        at_p = m.get("far_recall_at_precision_0.9")
        at_p_text = "–" if at_p is None else f"{at_p['far_recall']:.3f} ({at_p['c_th']:g})"
        if curve is None:
            first = reach = "–"
        else:
            median = curve.median_first_detected_m()
            first = "not every seed" if median is None else f"{median:.1f}"
            reach = f"{curve.range_at_rate(0.9):.0f}"
        recall = far[f"recall@{m['c_th']}"]
        lines.append(
            f"| {name} | {fmt(m['overall']['mAP50'])} | {fmt(far['mAP50'])} | {fmt(recall)} | {at_p_text} | "
            f"{first} | {reach} |"
        )
    return "\n".join(lines)


def _pixels(metrics: dict) -> int:
    """Input pixels of an evaluated model named ``tiny`` (its design's input) or ``tiny@WxH``."""
    name = str(metrics["model"])
    w, h = DESIGNS["tiny"].input_size if "@" not in name else (int(v) for v in name.split("@")[1].split("x"))
    return w * h


def range_curve_table(probes: dict[str, RangeCurve]) -> str:
    """Detection rate per distance bin (rows) and model (columns): the range probe's curve."""
    bins = sorted({(lo, hi) for p in probes.values() for lo, hi, _, _ in p.bins if 40.0 <= lo < 160.0})
    lines = ["| distance [m] | " + " | ".join(probes) + " |", "|---|" + "---|" * len(probes)]
    for lo, hi in bins:
        rates = []
        for p in probes.values():
            rate = next((r for a, b, r, _ in p.bins if (a, b) == (lo, hi)), None)
            rates.append("–" if rate is None else f"{rate:.2f}")
        lines.append(f"| {lo:g}-{hi:g} | " + " | ".join(rates) + " |")
    return "\n".join(lines)


def range_figure(probes: dict[str, RangeCurve], path: Path) -> None:
    """The range probe's detection rate against distance, one line per model (PNG)."""
    from flowdet_plugin.common.plotting import plt

    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=110)
    for name, probe in probes.items():
        ax.plot(
            [(lo + hi) / 2 for lo, hi, _, _ in probe.bins], [r for _, _, r, _ in probe.bins], marker="o", label=name
        )
    ax.axvline(90.0, color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("distance to the stationary car [m]")
    ax.set_ylabel("frames detected (IoU >= 0.5)")
    ax.set_title(f"Range probe: an empty road, closed on at 80 km/h ({_seed_text(probes)})")
    ax.set_ylim(-0.03, 1.03)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _seed_text(probes: dict[str, RangeCurve]) -> str:
    counts = sorted({len(p.seeds) for p in probes.values()})
    return "/".join(map(str, counts)) + " held-out seeds"


def read_evaluations(eval_dirs: list[Path]) -> tuple[dict[str, dict], dict[str, RangeCurve | None]]:
    """Each ``eval-detector`` folder's metrics and range probe (None without ``range.json``), by model name."""
    metrics, curves = {}, {}
    for d in eval_dirs:
        m = json.loads((d / "metrics.json").read_text())
        name = Path(str(m["model"])).stem + (" (float32)" if m.get("numerics") == "native" else "")
        metrics[name] = m
        probe = d / "range.json"
        curves[name] = RangeCurve.model_validate_json(probe.read_text()) if probe.exists() else None
    return metrics, curves


def _trained_inputs(records: dict[str, dict]) -> str:
    return ", ".join(f"{n} {r['layout']['input_width']}x{r['layout']['input_height']}" for n, r in records.items())


def _machine_text(training: dict) -> str:
    machine = training.get("machine")
    return f"{machine['cpu']}, " if machine else ""


def _approach_text(config: dict) -> str:
    seeds = config.get("approach_seeds") or []
    if not seeds:
        return ""
    return (
        f"plus {len(seeds)} approach scenes (seeds {min(seeds)}-{max(seeds)}, `training/approach.py`: a stopped or "
        f"slow vehicle closed on from 120-190 m, one frame in {config['approach_frame_step']} kept): "
    )


def _init_text(config: dict) -> list[str]:
    if not config.get("init"):
        return ["- Initialised at random (seeded)."]
    return [f"- Initialised from `{config['init']}` (sha256 {config['init_sha256'][:12]}), weights of the same design."]


def render_card(weights_dir: Path, metrics: dict[str, dict], curves: dict[str, RangeCurve | None]) -> str:
    """The card from the weights' training records and ``read_evaluations``' metrics and range probes: the
    designs, each training run, the held-out evaluation (side by side, range, input sizes, per model), limits."""
    records = {p.stem: read_metadata(p) for p in sorted(weights_dir.glob("*.safetensors"))}
    trained = {n: m for n, m in metrics.items() if "@" not in n}
    lines = [*_designs_section(records), "## Training data and runs", ""]
    for name, rec in records.items():
        lines += _training_section(name, rec["training"])
    lines += ["## Evaluation on held-out seeds", ""]
    if len(trained) > 1:
        lines += ["Side by side on the same frames:", "", comparison_table(trained), ""]
    lines += _numerics_section(weights_dir, records)
    lines += _range_section(metrics, curves, records)
    lines += _input_size_section(
        {n: m for n, m in metrics.items() if n.split("@")[0] == "tiny" and m.get("numerics") != "native"}
    )
    for name, m in ((n, m) for n, m in trained.items() if n in records):
        lines += _model_section(name, m)
    lines += LIMITS
    return "\n".join(lines) + "\n"


def _designs_section(records: dict[str, dict]) -> list[str]:
    """The card's opening: what the detectors are, and a row per design."""
    return [
        "# flowdet detectors: model card",
        "",
        "YOLO-style single-stage detectors (``flowdet_plugin/detectors/network.py``), trained only on flowdet's",
        "own pybullet renders of highway-env traffic (no downloaded data or weights). Classes: "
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
    ]


def _training_section(name: str, t: dict) -> list[str]:
    """One weights file's training run, from its training record ``t``."""
    c = t["config"]
    aug = AugmentConfig(**t["augment"]) if "augment" in t else AUG  # a record without it: the current one
    return [
        f"### {name}",
        "",
        f"- Command: `{t['command']}`",
        f"- Data: scenarios {', '.join(c['scenarios'])}; seeds {min(c['seeds'])}-{max(c['seeds'])}, "
        f"{c['clip_frames']} ticks per clip, one frame in {c['frame_step']} kept; "
        + _approach_text(c)
        + f"{t['images']} images, {t['boxes']} required boxes, all seeds >= 10000 (never evaluated on). "
        "Each clip has its own seeded sun direction, shading, exposure drift, sensor noise and motion blur.",
        *_init_text(c),
        f"- Augmentation: random scale {aug.scale[0]}-{aug.scale[1]} with translation, horizontal flip (p "
        f"{aug.flip}), "
        f"brightness / contrast / saturation jitter (+-{aug.brightness} / {aug.contrast} / {aug.saturation}).",
        f"- Optimiser: AdamW lr {c['lr']}, weight decay {c['weight_decay']}, batch {c['batch_size']}, "
        f"{c['epochs']} epochs, cosine schedule, "
        f"EMA {c['ema_decay']} (the EMA weights are shipped). Seed {c['seed']}.",
        f"- Trained in {t['train_seconds'] / 60:.1f} min (the epoch loop; rendering the data is separate and "
        f"cached) on {t['device']} ({_machine_text(t)}{t['threads']} threads, torch {t['torch']}); "
        "loss per epoch: " + ", ".join(f"{e['loss']:.3f}" for e in t["history"]) + ".",
        "",
    ]


def _numerics_section(weights_dir: Path, records: dict[str, dict]) -> list[str]:
    """How each shipped network computes under exact numerics: its integer calibration and levels."""
    from flowdet_plugin.detectors.integer import IntegerConv2d
    from flowdet_plugin.detectors.model import load_detector

    lines = [
        "### Exact numerics",
        "",
        "Runs, suites and this evaluation (unless a name says float32) run each network as an integer network",
        "(``detectors/integer.py``): weights per output channel and each convolution's input quantized to as many",
        "levels as keep every sum of integer products below 2^24, where float32 is exact, so the same bytes come out",
        "on any CPU at any thread count, at float32's speed. A row ``(float32)`` is the float32 network on the same",
        "frames (``eval-detector --numerics native``): the accuracy the integer network costs.",
        "",
        "| model | calibration | weight levels | input levels |",
        "|---|---|---|---|",
    ]
    for name, rec in records.items():
        cal = rec.get("integer_calibration")
        if cal is None:
            lines.append(f"| {name} | none (native numerics only) | | |")
            continue
        convs = [m for m in load_detector(weights_dir / f"{name}.safetensors", "cpu").computed.modules()]
        convs = [m for m in convs if isinstance(m, IntegerConv2d)]
        w = [int(m.weight_levels) for m in convs]
        a = [int(m.levels) for m in convs]
        scales = ", ".join(f"{x:g}" for x in cal["input_scales"])
        lines.append(
            f"| {name} | {cal['images']} images of {cal['source']}, at {scales} x its input "
            f"| +-{min(w)} to +-{max(w)} | +-{min(a)} to +-{max(a)} |"
        )
    return [*lines, ""]


def _range_section(metrics: dict[str, dict], curves: dict[str, RangeCurve | None], records: dict) -> list[str]:
    """Every evaluated model's range table and, where probed, the range probe's detection rate by distance."""
    probed = {n: c for n, c in curves.items() if c is not None}
    thresholds = "/".join(f"{t:g}" for t in sorted({c.c_th for c in probed.values()})) or "c_th"
    lines = [
        "### Range",
        "",
        "Every evaluated model (earlier weights too) on the same frames; far = vehicles >= 50 m. The threshold for",
        "precision >= 0.9 is the lowest of 0.05, 0.10, ... whose overall precision reaches 0.9. The range probe",
        "(`flowdet eval-detector --range-seeds 1:9`): a stationary car straight ahead on an empty road, closed on at",
        f"80 km/h from 200 m, detected at c_th {thresholds} when a box overlaps it with IoU >= 0.5"
        + (f" ({_seed_text(probed)})." if probed else "."),
        "A name without @WxH is a model at its trained input (" + _trained_inputs(records) + "; other weights",
        "files at the input their own layout declares).",
        "",
        range_table({n: (metrics[n], curves[n]) for n in metrics}),
        "",
    ]
    if probed:
        lines += ["Detection rate of the range probe by distance (the curve: `docs/figures/detection_range.png`):", ""]
        lines += [range_curve_table(probed), ""]
    return lines


def _input_size_section(sized: dict[str, dict]) -> list[str]:
    """``tiny`` at each network input on the same frames (nothing when it was evaluated at one size)."""
    if len(sized) < 2:
        return []
    order = sorted(sized, key=lambda n: _pixels(sized[n]))
    return [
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


def _model_section(name: str, m: dict) -> list[str]:
    """One shipped model's clips and metrics table."""
    clips = ", ".join(f"{c['scenario']} seed {c['seed']}" for c in m["clips"])
    return [
        f"### {name}",
        "",
        f"Clips: {clips} (every frame). Command: `flowdet eval-detector --model {m['model']} ...` (docs/detectors.md).",
        "",
        metrics_table(m),
        "",
    ]


LIMITS = [
    "## Limits",
    "",
    "- The world is flowdet's renderer: flat-shaded boxes with wheels, one road texture, no weather. These",
    "  weights know nothing of real images, and a new vehicle model or a new scenario family needs retraining.",
    "- mAP bands: annotations outside a band are treated as COCO crowd regions, so a detection on them is",
    "  neither a hit nor a false positive. Precision is not reported per band (a false detection has no band).",
    "- Latency is measured in ``benchmarks/bench_detectors.py``, not here.",
]


def main() -> None:
    """The command line: writes the model card (default ``MODEL_CARD.md`` in ``--weights``) and, with ``--figure``,
    the range probe's curves."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=Path, default=WEIGHTS_DIR)
    parser.add_argument("--eval", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--figure", type=Path, help="also draw the range probe's curves into this PNG")
    args = parser.parse_args()
    out = args.out or args.weights / "MODEL_CARD.md"
    metrics, curves = read_evaluations(args.eval)
    out.write_text(render_card(args.weights, metrics, curves))
    print(f"wrote {out}")
    if args.figure:
        range_figure({n: c for n, c in curves.items() if c is not None}, args.figure)
        print(f"wrote {args.figure}")


if __name__ == "__main__":
    main()
