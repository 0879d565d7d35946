"""mAP through faster-coco-eval (a maintained COCO evaluator; no hand-written AP).

``coco_map(gt, results)`` takes a COCO instances dict and a COCO results list. Subsets: images by
id (e.g. one regime), and object bands: annotations outside a band are turned into crowd /
ignore regions, so detections on them count neither as hits nor as false positives, while the
in-band objects must be found (COCO's own way of scoring an area range).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable

from faster_coco_eval import COCO, COCOeval_faster

logging.getLogger("faster_coco_eval").setLevel(logging.WARNING)


def _quiet(*_args, **_kwargs) -> None:
    return None


def _writable_copy(gt: dict) -> dict:
    """A copy the evaluator may write into: new image / annotation / category dicts and boxes.

    Nested records (3-D boxes and the like) are shared, not copied: the evaluator never reads
    them, and a deep copy of a large ground truth costs more than the evaluation itself.
    """
    return {
        **gt,
        "images": [dict(im) for im in gt["images"]],
        "annotations": [{**a, "bbox": list(a["bbox"])} for a in gt["annotations"]],
        "categories": [dict(c) for c in gt["categories"]],
    }


def coco_map(
    gt: dict,
    results: list[dict],
    image_ids: Iterable[int] | None = None,
    *,
    keep: Callable[[dict], bool] | None = None,
    keep_results: Callable[[dict], bool] | None = None,
    class_agnostic: bool = False,
) -> dict:
    """mAP50 and mAP50:95 of ``results`` on ``gt``; optional image subset, in-band predicate ``keep`` on the
    annotations (those outside are ignored) and ``keep_results`` on the results (those outside are left out)."""
    gt = _writable_copy(gt)
    ids = sorted(set(image_ids)) if image_ids is not None else [im["id"] for im in gt["images"]]
    if keep is not None:
        for ann in gt["annotations"]:
            if not keep(ann):
                ann["iscrowd"] = ann["ignore"] = 1
    wanted = set(ids)
    results = [
        {**r, "bbox": list(r["bbox"])}
        for r in results
        if r["image_id"] in wanted and (keep_results is None or keep_results(r))
    ]  # the evaluator writes into what it is given
    if class_agnostic:
        gt["categories"] = [{"id": 1, "name": "vehicle", "supercategory": "vehicle"}]
        for ann in gt["annotations"]:
            ann["category_id"] = 1
        results = [{**r, "category_id": 1} for r in results]
    required = sum(1 for a in gt["annotations"] if a["image_id"] in wanted and not a.get("iscrowd", 0))
    summary = {"images": len(ids), "objects": required, "detections": len(results)}
    if not required:
        return {**summary, "mAP50": None, "mAP50_95": None}
    if not results:
        return {**summary, "mAP50": 0.0, "mAP50_95": 0.0}
    coco_gt = COCO(gt, print_function=_quiet)
    coco_dt = coco_gt.loadRes(results)
    ev = COCOeval_faster(coco_gt, coco_dt, "bbox", print_function=_quiet)
    ev.params.imgIds = ids
    ev.evaluate()
    ev.accumulate()
    ev.summarize()
    stats = ev.stats
    return {**summary, "mAP50": round(float(max(stats[1], 0.0)), 4), "mAP50_95": round(float(max(stats[0], 0.0)), 4)}
