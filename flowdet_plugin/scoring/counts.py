"""The paper's Table 5 counts, summed over frames: detections, correct, overlapped, false, ignored, objects, found.

TPR = correct / (detections - overlapped - ignored); precision and recall as in ``matching.py``.
"""

from __future__ import annotations

from flowdet_plugin.scoring.matching import precision_recall

COUNT_KEYS = ("detections", "correct", "overlapped", "false", "ignored", "objects", "found")


def counts_summary(counts: dict[str, int], frames: int) -> dict:
    """Table 5 entry from summed match counts over ``frames`` frames."""
    judged = counts["detections"] - counts["overlapped"] - counts["ignored"]
    return {
        **counts,
        "frames": frames,
        "tpr": round(counts["correct"] / judged, 4) if judged else None,
        **precision_recall(counts),
        "detections_per_frame": round(counts["detections"] / frames, 3) if frames else None,
    }
