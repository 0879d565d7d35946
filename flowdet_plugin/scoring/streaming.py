"""Streaming AP (sAP; Li, Wang, Ramanan, *Towards Streaming Perception*, ECCV 2020; reference code
``mtli/sAP``, ``det/streaming_eval.py``): every ground-truth frame meets the latest result the world has.

For ground-truth frame i, captured at t_i [s], the paired result is the newest one (by capture) whose
availability time is <= t_i - eta / fps (``eta`` [frames], default 0; a tolerance of 1e-9 s absorbs
float noise, as in timely scoring). The reference pairs each frame with the result that *arrived*
last; the two agree whenever results arrive in capture order, and differ only on out-of-order
streams (a short cycle after a long one, ``selection/schedulers.py``), where the newest capture is the
better answer and the one a consumer keeps. Before any result is available the frame gets an empty
prediction (a ``miss``). The pairs then go through COCO AP (faster-coco-eval) as if each frame had
been answered by its paired result.

What is scored: each result's ranked list (every candidate >= 0.05 through NMS, at most 100,
COCO's convention: ``Detections.ranked``), so that AP measures the detector's ranking and not where
a threshold cut it; ``sAP50_at_threshold`` scores the operating detections (what the consumer sees)
beside it. Besides AP: ``miss`` (frames with no result yet), ``in_time`` (frames paired with the
result computed on themselves) and ``mismatch`` (the sum over paired frames of i - capture frame of
its result; ``mean_lag_frames`` = mismatch / paired frames). Results computed instantly (available at
their own capture time) give sAP = the offline AP.

KITTI difficulties (``subsets.py``) are scored as KITTI's devkit does: objects outside a level are
ignored, and so are detections lower than the level's minimum box height (they count neither way).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flowdet_plugin.common.frame_time import TIME_TOLERANCE_S
from flowdet_plugin.scoring.coco_format import coco_results
from flowdet_plugin.scoring.coco_map import coco_map
from flowdet_plugin.scoring.subsets import KITTI_IMAGE_HEIGHT_PX, Subset, difficulties, distance_bands
from flowdet_plugin.types import Detections


@dataclass(frozen=True)
class StreamedResult:
    """One output of a streaming detector: the frame it was computed on, when it was available, what it found."""

    capture_frame: int  # position in the clip of the frame it was computed on
    available_t: float  # [s]
    detections: Detections


def pair_stream(
    frame_times: Sequence[float], available_times: Sequence[float], fps: float, *, eta: float = 0.0
) -> list[int | None]:
    """Per ground-truth frame, the index of the newest result (in output order) available by t_i - eta / fps.

    None: no result yet. With availability times in output order (a stream's usual case) this is
    the reference's "last result whose timestamp <= t"; where a later output became available
    earlier, the newest one available wins.
    """
    avail = np.asarray(available_times, np.float64)
    order = np.argsort(avail, kind="stable")
    newest = np.maximum.accumulate(order) if order.size else order  # newest output among the k earliest available
    deadline = np.asarray(frame_times, np.float64) - eta / fps + TIME_TOLERANCE_S
    count = np.searchsorted(avail[order], deadline, side="right")
    return [int(newest[c - 1]) if c else None for c in count]


def stream_statistics(positions: Sequence[int], pairs: Sequence[int | None], capture_frames: Sequence[int]) -> dict:
    """``miss``, ``in_time``, ``mismatch`` and ``mean_lag_frames`` of the ground-truth frames at clip ``positions``
    paired with results ``pairs`` (indices into ``capture_frames``, the clip positions the results were computed on)."""
    lags = [i - capture_frames[j] for i, j in zip(positions, pairs) if j is not None]
    return {
        "frames": len(pairs),
        "miss": sum(1 for j in pairs if j is None),
        "in_time": sum(1 for lag in lags if lag == 0),
        "mismatch": int(sum(lags)),
        "mean_lag_frames": round(sum(lags) / len(lags), 4) if lags else None,
    }


def stream_records(results: Sequence[StreamedResult], image_ids: Sequence[int]) -> list[dict]:
    """The stream as written to ``results.stream.json``: per output, in output order, the image id of the
    frame it was computed on, its availability time [s], its ranked list (``detections``, COCO results:
    xywh [px], category, score) and its operating detections (``operating``: what the consumer sees), so
    that anyone can pair and score it again with their own evaluator."""
    return [
        {
            "capture_image_id": int(image_ids[r.capture_frame]),
            "available_t": r.available_t,
            "detections": coco_results(image_ids[r.capture_frame], r.detections.ranked),
            "operating": coco_results(image_ids[r.capture_frame], r.detections),
        }
        for r in results
    ]


Answer = Callable[[int, int], Detections]  # (ground-truth frame position i, output index j) -> what frame i gets
STREAM_KEYS = ("detections", "operating")  # a stream record's ranked list, then its operating detections


def streamed_coco_results(
    image_ids: Sequence[int], pairs: Sequence[int | None], stream: Sequence[dict], *, answer: Answer | None = None
) -> dict[str, list[dict]]:
    """COCO results per ``STREAM_KEYS`` entry found in the stream: ground-truth frame i (``image_ids[i]``)
    answered by its paired output, or by ``answer(i, j)`` (e.g. the output forecast to frame i's time,
    its ranked list under ``detections``; called once per frame, in frame order)."""
    keys = [k for k in STREAM_KEYS if all(k in r for r in stream)]
    out: dict[str, list[dict]] = {k: [] for k in keys}
    for i, (image_id, j) in enumerate(zip(image_ids, pairs)):
        if j is None:
            continue
        if answer is None:
            for k in keys:
                out[k] += [{**d, "image_id": int(image_id)} for d in stream[j][k]]
            continue
        shown = answer(i, j)
        for k, dets in zip(STREAM_KEYS, (shown.ranked, shown)):
            if k in out:
                out[k] += coco_results(int(image_id), dets)
    return out


def streaming_ap(
    gt: dict,
    stream: Sequence[dict],
    fps: float,
    *,
    eta: float = 0.0,
    subsets: dict[str, list[int]] | None = None,
    objects: dict[str, dict[str, Subset]] | None = None,
    answer: Answer | None = None,
) -> dict:
    """sAP of ``stream`` (``stream_records``) on the COCO ground truth ``gt`` (every frame, in clip order, with ``t``).

    Overall and on each named subset of image ids (e.g. one regime): sAP50, sAP50:95, class-agnostic
    sAP50 (of the ranked lists), overall sAP50 at the operating threshold (where the stream has its
    operating detections) and the pairing statistics of the subset's frames. ``objects``: groups of object subsets
    (e.g. ``{"per_distance": {...}, "per_difficulty": {...}}``, ``subsets.Subset``) scored on every
    frame, each under its group. ``answer``: what each frame gets from its paired output
    instead of the output's own detections (a forecast of them to the frame's time).
    """
    images = gt["images"]
    position = {im["id"]: i for i, im in enumerate(images)}
    pairs = pair_stream([im["t"] for im in images], [r["available_t"] for r in stream], fps, eta=eta)
    captured = [position[r["capture_image_id"]] for r in stream]
    streamed = streamed_coco_results([im["id"] for im in images], pairs, stream, answer=answer)
    ranked, operating = streamed["detections"], streamed.get("operating")
    out = {}
    for name, ids in {"overall": [im["id"] for im in images], **(subsets or {})}.items():
        m = coco_map(gt, ranked, ids)
        agnostic = coco_map(gt, ranked, ids, class_agnostic=True)
        stats = stream_statistics([position[i] for i in ids], [pairs[position[i]] for i in ids], captured)
        cut = (  # the operating cut, overall only (one evaluation more per stream)
            {"sAP50_at_threshold": coco_map(gt, operating, ids)["mAP50"]}
            if operating is not None and name == "overall"
            else {}
        )
        out[name] = {
            "sAP50": m["mAP50"],
            "sAP50_95": m["mAP50_95"],
            "sAP50_class_agnostic": agnostic["mAP50"],
            **cut,
            **stats,
        }
    every = [im["id"] for im in images]
    for group, keeps in (objects or {}).items():
        out[group] = {}
        for name, keep in keeps.items():
            m = coco_map(gt, ranked, every, keep=keep.objects, keep_results=keep.detections)
            out[group][name] = {"objects": m["objects"], "sAP50": m["mAP50"], "sAP50_95": m["mAP50_95"]}
    return out


def object_subsets(gt: dict) -> dict[str, dict[str, Subset]]:
    """Distance bands and KITTI difficulties for ``gt``'s image height (``subsets.py``)."""
    height = gt["images"][0]["height"] if gt["images"] else KITTI_IMAGE_HEIGHT_PX
    return {"per_distance": distance_bands(), "per_difficulty": difficulties(height)}


def stream_of(records: Sequence[dict], detections: Sequence[Detections]) -> list[StreamedResult]:
    """The results of a run's per-frame records (one per frame, in clip order) as a stream.

    Each processed frame's decision says when its result is available (``available_t``, the
    scheduler's compute model); a skipped frame has no result.
    """
    return [
        StreamedResult(i, r["decision"]["available_t"], d)
        for i, (r, d) in enumerate(zip(records, detections))
        if r["decision"]["available_t"] is not None
    ]


def regime_subsets(gt: dict) -> dict[str, list[int]]:
    """Image ids per ego regime present (from the ground truth's ``regime`` image field)."""
    subsets: dict[str, list[int]] = {}
    for im in gt["images"]:
        subsets.setdefault(im["regime"], []).append(im["id"])
    return {k: subsets[k] for k in ("stopped", "moving", "transition") if k in subsets}


def run_streaming_ap(
    gt: dict, records: Sequence[dict], detections: Sequence[Detections], *, fps: float
) -> tuple[list[dict], dict]:
    """A run's stream (``stream_records``) and its sAP overall and per regime."""
    stream = stream_records(stream_of(records, detections), [im["id"] for im in gt["images"]])
    return stream, streaming_ap(gt, stream, fps, subsets=regime_subsets(gt), objects=object_subsets(gt))


def write_stream_files(folder: Path, gt: dict, stream: Sequence[dict]) -> None:
    """``ground_truth.coco.json`` (every frame, with its time ``t`` [s]) and ``results.stream.json`` into ``folder``."""
    (folder / "ground_truth.coco.json").write_text(json.dumps(gt))
    (folder / "results.stream.json").write_text(json.dumps(list(stream)))


def streaming_ap_of_folder(folder: Path, fps: float, eta: float = 0.0) -> dict:
    """sAP recomputed from the two files a run wrote: the results as delivered, what ``summary.json``
    reports under ``streaming_as_delivered`` (under ``streaming`` when the run had ``--forecast none``)."""
    folder = Path(folder)
    gt = json.loads((folder / "ground_truth.coco.json").read_text())
    stream = json.loads((folder / "results.stream.json").read_text())
    return streaming_ap(gt, stream, fps, eta=eta, subsets=regime_subsets(gt), objects=object_subsets(gt))
