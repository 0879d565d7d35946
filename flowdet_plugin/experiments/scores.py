"""Scores of every system of a shadow run, overall and per ego regime.

mAP50 (category-averaged and class-agnostic) through faster-coco-eval, and the paper's Table 5
counts from docs/design.md §4.3's greedy matching: total detections, correct, overlapped, false,
ignored (on a vehicle below the ground-truth floor: neither right nor wrong), TPR = correct /
(total - overlapped - ignored), precision and recall.
"""

from __future__ import annotations

from flowdet_plugin.common.progress import progress
from flowdet_plugin.experiments.shadow import ShadowRun
from flowdet_plugin.scoring.coco_format import coco_results
from flowdet_plugin.scoring.coco_map import coco_map
from flowdet_plugin.scoring.counts import COUNT_KEYS, counts_summary  # noqa: F401  (counts_summary: re-used by the tables)
from flowdet_plugin.scoring.matching import match_frame
from flowdet_plugin.types import Regime

SCORING_FIELDS = ("id", "image_id", "category_id", "bbox", "area", "iscrowd", "ignore")


def lean_ground_truth(gt: dict) -> dict:
    """The COCO dict with only what the evaluator reads: every mAP call copies it (no 3-D boxes)."""
    return {
        "images": [{"id": im["id"], "width": im["width"], "height": im["height"]} for im in gt["images"]],
        "annotations": [{k: a[k] for k in SCORING_FIELDS} for a in gt["annotations"]],
        "categories": gt["categories"],
    }


def regime_subsets(run: ShadowRun) -> dict[str, list[int]]:
    """Frame positions of 'overall' and of each regime present."""
    subsets = {"overall": list(range(len(run.frames)))}
    for regime in Regime:
        idx = [i for i, f in enumerate(run.frames) if f.regime == regime.value]
        if idx:
            subsets[regime.value] = idx
    return subsets


def score_system(run: ShadowRun, label: str, gt: dict, *, subsets: dict[str, list[int]]) -> dict:
    """mAP50 and Table 5 counts of one system on each subset."""
    outputs = run.outputs[label]
    results = [r for info, dets in zip(run.frames, outputs) for r in coco_results(info.image_id, dets)]
    per_frame = [
        match_frame(d.boxes, d.scores, f.required, ignore=f.ignore).counts() for f, d in zip(run.frames, outputs)
    ]
    scored = {}
    for name, idx in subsets.items():
        ids = [run.frames[i].image_id for i in idx]
        totals = {k: sum(per_frame[i][k] for i in idx) for k in COUNT_KEYS}
        scored[name] = {
            "mAP50": coco_map(gt, results, ids)["mAP50"],
            "mAP50_class_agnostic": coco_map(gt, results, ids, class_agnostic=True)["mAP50"],
            **counts_summary(totals, len(idx)),
        }
    return scored


def score_run(run: ShadowRun) -> dict:
    """Every system's scores, keyed by label, with the system's description and mean threshold."""
    gt = lean_ground_truth(run.coco.to_dict())
    subsets = regime_subsets(run)
    out = {}
    for label, system in progress(run.systems.items(), desc="score systems", unit="system"):
        hybrid = system.hybrid_label if system.ofen else None
        out[label] = {
            "model": system.model,
            "kind": system.kind,
            "ofen": system.ofen,
            "variant": system.variant,
            "mean_threshold": round(run.mean_thresholds[hybrid], 4) if hybrid in run.mean_thresholds else None,
            **score_system(run, label, gt, subsets=subsets),
        }
    return out
