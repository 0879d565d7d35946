"""Streaming AP (sAP; Li, Wang, Ramanan, *Towards Streaming Perception*, ECCV 2020; reference code
``mtli/sAP``, ``det/streaming_eval.py``): every ground-truth frame meets the latest result the world has.

For ground-truth frame i, captured at t_i [s], the paired result is the last one whose availability
time is <= t_i - eta / fps (``eta`` [frames], default 0; a tolerance of 1e-9 s absorbs float noise,
as in timely scoring). Before any result is available the frame gets an empty prediction (a
``miss``). The pairs then go through COCO AP (faster-coco-eval) as if each frame had been answered
by its paired result. Besides AP: ``miss`` (frames with no result yet), ``in_time`` (frames paired
with the result computed on themselves) and ``mismatch`` (the sum over paired frames of
i - capture frame of its result; ``mean_lag_frames`` = mismatch / paired frames). Results computed
instantly (available at their own capture time) give sAP = the offline AP.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from flowdet_plugin.scoring.coco_format import coco_results
from flowdet_plugin.scoring.coco_map import coco_map
from flowdet_plugin.types import Detections

TIME_TOLERANCE_S = 1e-9


@dataclass(frozen=True)
class StreamedResult:
    """One output of a streaming detector: the frame it was computed on, when it was available, what it found."""

    capture_frame: int  # position in the clip of the frame it was computed on
    available_t: float  # [s]
    detections: Detections


def pair_stream(
    frame_times: Sequence[float], available_times: Sequence[float], fps: float, eta: float = 0.0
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


def streamed_coco_results(
    image_ids: Sequence[int], pairs: Sequence[int | None], results: Sequence[StreamedResult]
) -> list[dict]:
    """COCO results: ground-truth frame i (``image_ids[i]``) answered by its paired result's detections."""
    out: list[dict] = []
    for image_id, j in zip(image_ids, pairs):
        if j is not None:
            out += coco_results(image_id, results[j].detections)
    return out


def streaming_ap(
    gt: dict,
    results: Sequence[StreamedResult],
    fps: float,
    eta: float = 0.0,
    subsets: dict[str, list[int]] | None = None,
) -> dict:
    """sAP of a stream on the COCO ground truth ``gt`` of every frame (its images in clip order, with ``t``).

    Overall and on each named subset of image ids (e.g. one regime): sAP50, sAP50:95, class-agnostic
    sAP50, and the pairing statistics of the subset's frames.
    """
    images = gt["images"]
    pairs = pair_stream([im["t"] for im in images], [r.available_t for r in results], fps, eta)
    captured = [r.capture_frame for r in results]
    streamed = streamed_coco_results([im["id"] for im in images], pairs, results)
    position = {im["id"]: i for i, im in enumerate(images)}
    out = {}
    for name, ids in {"overall": [im["id"] for im in images], **(subsets or {})}.items():
        m = coco_map(gt, streamed, ids)
        agnostic = coco_map(gt, streamed, ids, class_agnostic=True)
        stats = stream_statistics([position[i] for i in ids], [pairs[position[i]] for i in ids], captured)
        out[name] = {"sAP50": m["mAP50"], "sAP50_95": m["mAP50_95"], "sAP50_class_agnostic": agnostic["mAP50"], **stats}
    return out
