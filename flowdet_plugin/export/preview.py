"""Preview video with ground-truth boxes drawn (H.264 through imageio-ffmpeg)."""

from __future__ import annotations

from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

from flowdet_plugin.types import Frame

COLOURS = {"car": (60, 220, 60), "truck": (255, 170, 40), "bus": (80, 160, 255)}
IGNORED = (150, 150, 150)


def draw_ground_truth(frame: Frame) -> np.ndarray:
    """RGB image with visible boxes (ignored ones grey), track ids and a status line."""
    image = frame.rgb.copy()
    for obj in frame.objects:
        if obj.visible_box is None:
            continue
        x0, y0, x1, y1 = (int(round(v)) for v in obj.visible_box)
        colour = IGNORED if obj.ignore else COLOURS[obj.category]
        cv2.rectangle(image, (x0, y0), (x1 - 1, y1 - 1), colour, 1)
        if not obj.ignore:
            cv2.putText(image, str(obj.track_id), (x0, max(10, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1, cv2.LINE_AA)
    status = f"t={frame.t:5.1f}s  ego {frame.ego.speed:5.1f} m/s  {frame.regime.value}  objects {sum(not o.ignore for o in frame.objects)}"
    cv2.rectangle(image, (0, 0), (image.shape[1], 16), (0, 0, 0), -1)
    cv2.putText(image, status, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image


class PreviewWriter:
    """Writes frames to an MP4 file as they come."""

    def __init__(self, path: Path, fps: float) -> None:
        self._writer = imageio.get_writer(str(path), fps=fps, codec="libx264", quality=7, macro_block_size=16, ffmpeg_log_level="error")

    def add(self, frame: Frame) -> None:
        self._writer.append_data(draw_ground_truth(frame))

    def add_image(self, rgb: np.ndarray) -> None:
        self._writer.append_data(rgb)

    def close(self) -> None:
        self._writer.close()
