"""Tables 3 and 5 of the paper from a scored shadow run, with docs/design.md §4.1's controls beside them.

``table3``: mAP50 per ODN x OFEN x variant, overall and per regime, plus each OFEN's end-point
error and how well its thresholds separate object cells from the rest. ``table5``: the paper's
counts (total, correct, false, overlapped, TPR) and recall, and the paper's claims (+59.6 %
detected objects, +3.02 % accuracy) recomputed on our frames.
"""

from __future__ import annotations

import numpy as np

from flowdet_plugin.common.plotting import plt
from flowdet_plugin.experiments.shadow import ShadowRun, System
from flowdet_plugin.export.report import markdown_table

REGIMES = ("overall", "stopped", "moving", "transition")
TABLE5_KEYS = (
    "frames",
    "detections",
    "correct",
    "false",
    "overlapped",
    "ignored",
    "objects",
    "found",
    "tpr",
    "precision",
    "recall",
    "detections_per_frame",
)
REALTIME_OFEN = "dis_ultrafast"  # the paper's OFEN is the real-time one


def realtime_ofen(run: ShadowRun) -> str:
    """The OFEN the paper's comparisons use: DIS ultrafast if it ran, else the first one configured."""
    return REALTIME_OFEN if REALTIME_OFEN in run.config.estimators else run.config.estimators[0]


def _subsets(scores: dict) -> list[str]:
    any_entry = next(iter(scores.values()))
    return [r for r in REGIMES if r in any_entry]


def _ordered(run: ShadowRun, model: str, kinds: tuple[str, ...]) -> list[str]:
    """Labels of ``model``'s systems of the given kinds, in the order OFEN x variant."""
    cfg = run.config
    labels = []
    for kind in kinds:
        if kind in ("hybrid", "odn_same_mean"):
            labels += [
                System(model=model, kind=kind, ofen=e, variant=v).label for e in cfg.estimators for v in cfg.variants
            ]
        else:
            labels.append(System(model=model, kind=kind).label)
    return [label for label in labels if label in run.systems]


def _header_note(run: ShadowRun) -> str:
    clips = ", ".join(f"{c.scenario} seed {c.seed}" for c in run.config.clips)
    frames = len(run.frames)
    per_regime = {r: sum(1 for f in run.frames if f.regime == r) for r in REGIMES[1:]}
    split = ", ".join(f"{n} {r}" for r, n in per_regime.items() if n)
    return f"Held-out clips: {clips} ({frames} frames: {split}); c_th = {run.config.c_th}, NMS IoU 0.2, match IoU 0.5."


def table3(run: ShadowRun, scores: dict) -> tuple[dict, str, dict]:
    """Table 3 (mAP50) as JSON, Markdown and a bar chart of the first model's systems."""
    subsets = _subsets(scores)
    kinds = ("odn", "hybrid", "odn_uniform", "odn_same_mean", "oracle_cells", "oracle_centre_cells", "odn_ranking")
    rows, rows_agnostic = [], []
    for model in run.config.models:
        for label in _ordered(run, model, kinds):
            s = scores[label]
            head = [label, s["kind"], s["mean_threshold"]]
            rows.append(head + [s[r]["mAP50"] for r in subsets])
            rows_agnostic.append(head + [s[r]["mAP50_class_agnostic"] for r in subsets])
    header = ["system", "kind", "mean threshold"] + [f"mAP50 {r}" for r in subsets]
    md = [
        "# Table 3: mAP50 of ODN and Hybrid, from ground truth",
        "",
        _header_note(run),
        "mAP50 of each system's output (faster-coco-eval, category-averaged). Kinds: `odn` at c_th; `hybrid` = ODN + "
        "OFEN:variant;",
        "controls `odn_uniform` (ODN at c_th/(1+e)) and `odn_same_mean` (ODN at the Hybrid run's mean cell threshold);",
        "ceilings (from ground truth) `oracle_cells` (floor threshold c_th/(1+e^2) exactly in the cells with a "
        "candidate that localises a required object),",
        "`oracle_centre_cells` (floor only in cells holding an object's box centre: no ceiling for a head that also "
        "predicts from neighbouring cells) and `odn_ranking` (c = 0.01).",
        "",
        markdown_table(header, rows),
        "",
        "## Class-agnostic mAP50 (vehicle found, class ignored)",
        "",
        markdown_table(header, rows_agnostic),
        "",
        "## Flow end-point error against the renderer's flow [px]",
        "",
        flow_epe_table(run.flow_epe),
        "",
        "## Do the thresholds single out object cells? (first model's grids)",
        "",
        "Median cell threshold in cells holding a ground-truth object centre vs all other cells, and the AUC",
        "P(threshold of an object cell < threshold of another cell); 0.5 = no separation.",
        "",
        separation_table(run.separation),
    ]
    data = {
        "config": run.config.model_dump(),
        "frames": len(run.frames),
        "systems": {k: scores[k] for k in scores},
        "flow_epe": run.flow_epe,
        "separation": run.separation,
    }
    return data, "\n".join(md), {"map50": _map_bars(run, scores, subsets)}


def flow_epe_table(epe: dict) -> str:
    """Markdown table of each OFEN's EPE [px] overall, on vehicles, on background, per regime and per
    ground-truth magnitude band, with each band's pixel share below."""
    if not epe:
        return "(no flow estimators)"
    any_entry = next(iter(epe.values()))
    regimes = sorted(any_entry["per_regime"])
    bands = list(any_entry["per_magnitude"])
    header = (
        ["OFEN", "overall", "vehicle px", "background px"] + [f"{r}" for r in regimes] + [f"truth {b}" for b in bands]
    )
    rows = []
    for name, e in epe.items():
        rows.append(
            [name, e["overall"]["epe_px"], e["vehicle"]["epe_px"], e["background"]["epe_px"]]
            + [e["per_regime"].get(r, {}).get("epe_px") for r in regimes]
            + [e["per_magnitude"][b]["epe_px"] for b in bands]
        )
    share = {b: any_entry["per_magnitude"][b]["pixels"] / max(any_entry["overall"]["pixels"], 1) for b in bands}
    note = (
        "Pixel share per ground-truth magnitude band: "
        + ", ".join(f"{b} {100 * v:.0f}%" for b, v in share.items())
        + "."
    )
    return markdown_table(header, rows) + "\n\n" + note


def separation_table(separation: dict) -> str:
    """Markdown table of threshold separation per OFEN:variant and regime: median thresholds of object /
    other cells and the AUC (``SeparationStats``)."""
    regimes = [r for r in REGIMES if any(r in v for v in separation.values())]
    header = ["OFEN:variant"] + [f"{r} {k}" for r in regimes for k in ("obj / other", "AUC")]
    rows = []
    for key, per in separation.items():
        row = [key]
        for r in regimes:
            e = per.get(r, {})
            row += [
                f"{e.get('median_threshold_object')} / {e.get('median_threshold_other')}",
                e.get("auc_object_lower"),
            ]
        rows.append(row)
    return markdown_table(header, rows)


def _map_bars(run: ShadowRun, scores: dict, subsets: list[str]):
    model = run.config.models[0]
    wanted = [System(model=model, kind="odn"), System(model=model, kind="odn_uniform")]
    wanted += [
        System(model=model, kind="hybrid", ofen=e, variant=v)
        for e in (realtime_ofen(run), "ground_truth")
        for v in run.config.variants
    ]
    wanted += [System(model=model, kind="oracle_cells"), System(model=model, kind="odn_ranking")]
    labels = [s.label for s in wanted if s.label in scores]
    fig, ax = plt.subplots(figsize=(10, 4))
    width = 0.8 / max(len(labels), 1)
    x = np.arange(len(subsets))
    for i, label in enumerate(labels):
        ax.bar(x + i * width, [scores[label][r]["mAP50"] or 0.0 for r in subsets], width, label=label)
    ax.set_xticks(x + 0.4 - width / 2, subsets)
    ax.set_ylabel("mAP50")
    ax.set_title(f"Table 3: mAP50 per regime ({model}; held-out frames)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(axis="y", alpha=0.3)
    return fig


def table5(run: ShadowRun, scores: dict) -> tuple[dict, str, dict]:
    """Table 5 (counts, TPR, recall) per regime, the paper's claims recomputed, and a P-R scatter."""
    subsets = _subsets(scores)
    md = [
        "# Table 5: detection counts of ODN and Hybrid, from ground truth",
        "",
        _header_note(run),
        "total = all detections; correct = first match of a ground-truth box (IoU >= 0.5); overlapped = a further "
        "detection on a matched box;",
        "ignored = on a vehicle below the ground-truth size / visibility floor (neither right nor wrong); false = the "
        "rest;",
        "TPR = correct / (total - overlapped - ignored) (the paper's, with ignored ones set aside); recall = matched "
        "boxes / required boxes.",
        "",
    ]
    for regime in subsets:
        md += [f"## {regime}", "", markdown_table(TABLE5_HEADER, _count_rows(run, scores, regime)), ""]
    claims = paper_claims(run, scores, subsets)
    md += [
        f"## The paper's claims, recomputed (Hybrid with {realtime_ofen(run)} vs ODN at the same c_th)",
        "",
        claims_table(claims),
    ]
    data = {
        "config": run.config.model_dump(),
        "frames": len(run.frames),
        "counts": {k: {r: {key: v[r][key] for key in TABLE5_KEYS} for r in subsets} for k, v in scores.items()},
        "claims": claims,
    }
    return data, "\n".join(md), {"precision_recall": _pr_scatter(run, scores, subsets)}


TABLE5_SYSTEMS = ("odn", "hybrid", "odn_uniform", "odn_same_mean", "oracle_cells", "oracle_centre_cells")
TABLE5_HEADER = [
    "system",
    "frames",
    "total",
    "correct",
    "false",
    "overlapped",
    "ignored",
    "TPR",
    "precision",
    "recall",
    "detections / frame",
]


def _count_rows(run: ShadowRun, scores: dict, regime: str) -> list[list]:
    """Table 5's rows of one regime: each model's systems, Hybrid and its same-mean control only with the
    real-time and the oracle OFEN (the JSON has all)."""
    rows = []
    for model in run.config.models:
        for label in _ordered(run, model, TABLE5_SYSTEMS):
            if scores[label]["kind"] in ("hybrid", "odn_same_mean") and scores[label]["ofen"] not in (
                realtime_ofen(run),
                "ground_truth",
            ):
                continue
            e = scores[label][regime]
            keys = ("frames", "detections", "correct", "false", "overlapped", "ignored", "tpr", "precision", "recall")
            rows.append([label, *(e[k] for k in keys), e["detections_per_frame"]])
    return rows


def _change(new, old, relative: bool):
    if new is None or old is None:
        return None
    if relative:
        return round(100.0 * (new / old - 1.0), 2) if old else None
    return round(100.0 * (new - old), 2)


def paper_claims(run: ShadowRun, scores: dict, subsets: list[str]) -> list[dict]:
    """Per model, variant and regime: Hybrid (real-time OFEN) against ODN, in the paper's terms."""
    claims = []
    for model in run.config.models:
        odn = scores[System(model=model, kind="odn").label]
        for variant in run.config.variants:
            label = System(model=model, kind="hybrid", ofen=realtime_ofen(run), variant=variant).label
            if label not in scores:
                continue
            h = scores[label]
            for r in subsets:
                claims.append(
                    {
                        "model": model,
                        "variant": variant,
                        "regime": r,
                        "detections_change_pct": _change(
                            h[r]["detections"], odn[r]["detections"], True
                        ),  # paper: +59.6 %
                        "correct_change_pct": _change(h[r]["correct"], odn[r]["correct"], True),
                        "tpr_change_points": _change(h[r]["tpr"], odn[r]["tpr"], False),  # paper: +3.02 % accuracy
                        "recall_change_points": _change(h[r]["recall"], odn[r]["recall"], False),
                        "precision_change_points": _change(h[r]["precision"], odn[r]["precision"], False),
                        "map50_change": None
                        if h[r]["mAP50"] is None or odn[r]["mAP50"] is None
                        else round(h[r]["mAP50"] - odn[r]["mAP50"], 4),
                    }
                )
    return claims


def claims_table(claims: list[dict]) -> str:
    """Markdown table of the paper's claims recomputed (``paper_claims``): changes in %, points and mAP50."""
    header = [
        "model",
        "variant",
        "regime",
        "detections (paper +59.6%)",
        "correct",
        "TPR, points (paper +3.02%)",
        "recall, points",
        "precision, points",
        "mAP50 change",
    ]
    pct = lambda v: None if v is None else f"{v:+.1f}%"  # noqa: E731
    pts = lambda v: None if v is None else f"{v:+.1f}"  # noqa: E731
    rows = [
        [
            c["model"],
            c["variant"],
            c["regime"],
            pct(c["detections_change_pct"]),
            pct(c["correct_change_pct"]),
            pts(c["tpr_change_points"]),
            pts(c["recall_change_points"]),
            pts(c["precision_change_points"]),
            None if c["map50_change"] is None else f"{c['map50_change']:+.3f}",
        ]
        for c in claims
    ]
    return markdown_table(header, rows)


def _pr_scatter(run: ShadowRun, scores: dict, subsets: list[str]):
    model = run.config.models[0]
    shown = [
        System(model=model, kind="odn"),
        System(model=model, kind="odn_uniform"),
        System(model=model, kind="oracle_cells"),
    ]
    shown += [
        System(model=model, kind="hybrid", ofen=e, variant=v)
        for e in (realtime_ofen(run), "ground_truth")
        for v in run.config.variants
    ]
    shown += [
        System(model=model, kind="odn_same_mean", ofen=realtime_ofen(run), variant=v) for v in run.config.variants
    ]
    regimes = [r for r in subsets if r != "overall"] or subsets
    fig, axes = plt.subplots(1, len(regimes), figsize=(5 * len(regimes), 4.2), squeeze=False)
    markers = {"odn": "s", "odn_uniform": "D", "oracle_cells": "*", "hybrid": "o", "odn_same_mean": "x"}
    for ax, regime in zip(axes[0], regimes):
        for s in shown:
            if s.label not in scores:
                continue
            e = scores[s.label][regime]
            if e["recall"] is None or e["precision"] is None:
                continue
            ax.scatter(
                e["recall"],
                e["precision"],
                marker=markers[s.kind],
                s=60 if s.kind != "oracle_cells" else 140,
                label=s.label,
            )
        ax.set_xlabel("recall")
        ax.set_ylabel("precision")
        ax.set_title(f"{regime} ({model})")
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=6, loc="lower left")
    fig.suptitle("Table 5: what each system's extra detections cost in precision (held-out frames)")
    return fig
