"""Held-out evaluation of a detector against simulator ground truth (seeds < 10000).

Runs the detector on every frame of the requested clips (model time measured apart from
evaluation), writes COCO ground truth and results, and scores: mAP50 and mAP50:95 (faster-coco-eval)
plus precision / recall at c_th, each overall, per ego regime, per distance band, per
visibility band and per KITTI difficulty (recall only for bands: a false detection has no distance or visibility, so
band precision is undefined; mAP per band treats out-of-band objects as crowd regions). Detections
are decoded once at ``MAP_THRESHOLD`` (COCO wants the low-confidence
tail); precision / recall keep those >= c_th, which NMS makes identical to decoding at c_th.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flowdet_plugin.common.progress import progress
from flowdet_plugin.detectors.model import GridModel
from flowdet_plugin.scoring.coco_format import CocoBuilder, coco_results
from flowdet_plugin.scoring.coco_map import coco_map
from flowdet_plugin.scoring.matching import match_frame, precision_recall
from flowdet_plugin.scoring.subsets import (
    DISTANCE_BANDS,
    VISIBILITY_BANDS,
    Subset,
    band,
    difficulties,
    distance_bands,
)
from flowdet_plugin.sources.clip import SimulatedClip
from flowdet_plugin.types import Detections, Frame, Regime
from scenarios.seeds import EVAL_SEED_MAX
from scenarios.spec import ScenarioSpec

MAP_THRESHOLD = 0.01
TARGET_PRECISION = 0.9  # the far-range operating point: the lowest threshold with this overall precision
THRESHOLD_GRID = tuple(round(0.05 * i, 2) for i in range(1, 20))  # thresholds searched for it


@dataclass(kw_only=True)
class EvalRecord:
    """Everything needed to score: COCO ground truth, results, and per-frame boxes for matching."""

    coco: CocoBuilder = field(default_factory=lambda: CocoBuilder("flowdet detector evaluation"))
    results: list[dict] = field(default_factory=list)
    frames: list[dict] = field(default_factory=list)
    latency_ms: list[float] = field(default_factory=list)

    def add(self, frame: Frame, dets: Detections, latency_ms: float) -> None:
        """Adds one frame: its COCO image and ground truth, the detections as results, and their latency [ms]."""
        image_id = self.coco.add(
            frame, f"{frame.scenario}_s{frame.seed}/{frame.index:06d}.png", image_id=len(self.coco.images) + 1
        )
        self.results.extend(coco_results(image_id, dets))
        self.frames.append(
            {
                "image_id": image_id,
                "regime": frame.regime.value,
                "boxes": dets.boxes.copy(),
                "scores": dets.scores.copy(),
            }
        )
        self.latency_ms.append(latency_ms)


def _pr_at(record: EvalRecord, c_th: float, image_ids: set[int], keep: Callable[[dict], bool] | None) -> dict:
    by_image: dict[int, list[dict]] = {}
    for ann in record.coco.annotations:
        by_image.setdefault(ann["image_id"], []).append(ann)
    totals = {"detections": 0, "correct": 0, "overlapped": 0, "false": 0, "ignored": 0, "objects": 0, "found": 0}
    for fr in record.frames:
        if fr["image_id"] not in image_ids:
            continue
        anns = by_image.get(fr["image_id"], [])
        xyxy = lambda a: [a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2], a["bbox"][1] + a["bbox"][3]]  # noqa: E731
        required = [xyxy(a) for a in anns if not a["iscrowd"] and (keep is None or keep(a))]
        ignore = [xyxy(a) for a in anns if a["iscrowd"] or (keep is not None and not keep(a))]
        sel = fr["scores"] >= c_th
        counts = match_frame(
            fr["boxes"][sel],
            fr["scores"][sel],
            np.array(required).reshape(-1, 4),
            ignore=np.array(ignore).reshape(-1, 4),
        ).counts()
        for k in totals:
            totals[k] += counts[k]
    return {**precision_recall(totals), "counts": totals}


def far_recall_at_precision(record: EvalRecord, target: float = TARGET_PRECISION) -> dict | None:
    """Recall on vehicles >= 50 m at the lowest threshold (of ``THRESHOLD_GRID``) whose overall
    precision reaches ``target``: the range a consumer gets without more false alarms than that.
    None when no threshold reaches it."""
    all_ids = {im["id"] for im in record.coco.images}
    lo, hi = DISTANCE_BANDS["far >=50 m"]
    for c_th in THRESHOLD_GRID:
        overall = _pr_at(record, c_th, all_ids, None)
        if overall["precision"] is not None and overall["precision"] >= target:
            far = _pr_at(record, c_th, all_ids, band("distance", lo, hi))
            return {"c_th": c_th, "precision": overall["precision"], "far_recall": far["recall"]}
    return None


def score(record: EvalRecord, c_th: float = 0.5) -> dict:
    """Metrics overall, per regime, per distance band and per visibility band."""
    gt = record.coco.to_dict()
    all_ids = {im["id"] for im in gt["images"]}

    def entry(image_ids: set[int], subset: Subset | None = None) -> dict:
        keep, counted = (None, None) if subset is None else (subset.objects, subset.detections)
        m = coco_map(gt, record.results, image_ids, keep=keep, keep_results=counted)
        m["mAP50_class_agnostic"] = coco_map(
            gt, record.results, image_ids, keep=keep, keep_results=counted, class_agnostic=True
        )["mAP50"]
        pr = {f"{k}@{c_th}": v for k, v in _pr_at(record, c_th, image_ids, keep).items()}
        if keep is not None:  # a false detection belongs to no band: band precision is undefined
            pr[f"precision@{c_th}"] = None
        return {**m, **pr}

    regimes = {r.value: {im["id"] for im in gt["images"] if im["regime"] == r.value} for r in Regime}
    lat = np.array(record.latency_ms)
    return {
        "c_th": c_th,
        "overall": entry(all_ids),
        "per_regime": {name: entry(ids) for name, ids in regimes.items() if ids},
        "per_distance": {name: entry(all_ids, subset) for name, subset in distance_bands().items()},
        "per_visibility": {
            name: entry(all_ids, Subset(band("visible_fraction", lo, hi)))
            for name, (lo, hi) in VISIBILITY_BANDS.items()
        },
        "per_difficulty": {
            name: entry(all_ids, keep)
            for name, keep in difficulties(gt["images"][0]["height"] if gt["images"] else 375).items()
        },
        f"far_recall_at_precision_{TARGET_PRECISION}": far_recall_at_precision(record),
        "latency_ms": {
            "median": round(float(np.median(lat)), 2),
            "p95": round(float(np.percentile(lat, 95)), 2),
            "frames": int(lat.size),
        }
        if lat.size
        else None,
    }


def run_detector(detector: GridModel, clips: list[tuple[ScenarioSpec, int]], frames: int | None) -> EvalRecord:
    """Detections of ``detector`` on every frame of each (spec, seed) clip (held-out seeds only)."""
    return run_detectors([detector], clips, frames)[0]


def run_detectors(
    detectors: list[GridModel], clips: list[tuple[ScenarioSpec, int]], frames: int | None
) -> list[EvalRecord]:
    """Each detector's detections on every frame of each (spec, seed) clip, rendered once (held-out seeds only)."""
    records = [EvalRecord() for _ in detectors]
    for spec, seed in clips:
        if seed > EVAL_SEED_MAX:
            raise ValueError(
                f"--seed: evaluation uses held-out seeds < {EVAL_SEED_MAX + 1} (docs/design.md §3), got {seed}"
            )
        clip = SimulatedClip(spec, seed=seed, frames=frames)
        for frame in progress(
            clip,
            total=clip.rendered_count,
            desc=f"eval {', '.join(d.name for d in detectors)} on {spec.name} s{seed}",
            unit="frame",
        ):
            for detector, record in zip(detectors, records):
                t0 = time.perf_counter()
                grids = detector.dense(frame.rgb)
                dets = detector.decode(grids, MAP_THRESHOLD)
                record.add(frame, dets, (time.perf_counter() - t0) * 1e3)
    return records


def write_evaluation(record: EvalRecord, metrics: dict, out: Path) -> None:
    """DIR/annotations.coco.json, DIR/detections.coco.json, DIR/metrics.json."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "annotations.coco.json").write_text(json.dumps(record.coco.to_dict()))
    (out / "detections.coco.json").write_text(json.dumps(record.results))
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))


def metrics_table(metrics: dict) -> str:
    """Markdown table of a metrics.json (rows: overall, regimes, bands)."""
    c = metrics["c_th"]
    lines = [
        f"| subset | images | objects | mAP50 | mAP50:95 | mAP50 class-agnostic | precision@{c} | recall@{c} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    rows = [("overall", metrics["overall"])]
    for group in ("per_regime", "per_distance", "per_visibility", "per_difficulty"):
        rows += list(metrics.get(group, {}).items())
    fmt = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    for name, m in rows:
        lines.append(
            f"| {name} | {m['images']} | {m['objects']} | {fmt(m['mAP50'])} | {fmt(m['mAP50_95'])} | "
            f"{fmt(m['mAP50_class_agnostic'])} | {fmt(m[f'precision@{c}'])} | {fmt(m[f'recall@{c}'])} |"
        )
    return "\n".join(lines)
