"""One frame of a run's annotated video: its detections, ground truth where known, and a status line."""

from __future__ import annotations

import cv2
import numpy as np

from flowdet_plugin.scoring.matching import frame_boxes
from flowdet_plugin.types import Detections, Frame


def annotate(frame: Frame, dets: Detections, decision: dict) -> np.ndarray:
    """RGB image with detections (magenta), ground truth where known (green) and a status line."""
    image = frame.rgb.copy()
    if frame.objects is not None:
        required, _ = frame_boxes(frame)
        for x0, y0, x1, y1 in required.astype(int):
            cv2.rectangle(image, (x0, y0), (x1, y1), (60, 220, 60), 1)
    for x0, y0, x1, y1 in dets.boxes.astype(int):
        cv2.rectangle(image, (x0, y0), (x1, y1), (255, 0, 255), 1)
    ego = "" if frame.ego is None else f"{frame.ego.speed:4.1f} m/s "
    regime = "no ground truth" if frame.regime is None else frame.regime.value
    status = f"t={frame.t:5.1f}s {ego}{regime:10s} {decision['action']:7s} Q={decision['backlog_after']:6.1f}"
    cv2.rectangle(image, (0, 0), (image.shape[1], 16), (0, 0, 0), -1)
    cv2.putText(image, status, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image
