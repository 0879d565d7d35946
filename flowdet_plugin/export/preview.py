"""Preview video with ground-truth boxes drawn (H.264 through imageio-ffmpeg)."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import imageio.v2 as imageio
import numpy as np

from flowdet_plugin.types import Frame

COLOURS = {"car": (60, 220, 60), "truck": (255, 170, 40), "bus": (80, 160, 255)}
IGNORED = (150, 150, 150)
X264_PARAMS = ["-preset", "ultrafast", "-crf", "23"]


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
            cv2.putText(
                image, str(obj.track_id), (x0, max(10, y0 - 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, colour, 1, cv2.LINE_AA
            )
    objects = sum(not o.ignore for o in frame.objects)
    status = f"t={frame.t:5.1f}s  ego {frame.ego.speed:5.1f} m/s  {frame.regime.value}  objects {objects}"
    cv2.rectangle(image, (0, 0), (image.shape[1], 16), (0, 0, 0), -1)
    cv2.putText(image, status, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image


def pad_to_even(rgb: np.ndarray) -> np.ndarray:
    """``rgb`` with one black column / row added at the right / bottom where a side is odd
    (H.264 in yuv420p needs even sides); pixels are never resampled."""
    h, w = rgb.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return rgb
    return np.pad(rgb, ((0, h % 2), (0, w % 2), (0, 0)))


class PreviewWriter:
    """Writes frames to an MP4 file as they come, pixel for pixel (an odd side padded by one black line, said once)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = Path(path)
        # x264's default preset costs ~38 ms of CPU a frame at 640x384 (measured): a second core's worth
        # beside a 15 fps loop. ultrafast at CRF 23 costs 2.7 ms and writes smaller files for these noisy frames.
        self._writer = imageio.get_writer(
            str(path),
            fps=fps,
            codec="libx264",
            quality=None,
            macro_block_size=1,
            ffmpeg_log_level="error",
            ffmpeg_params=X264_PARAMS,
        )
        self._told = False

    def add(self, frame: Frame) -> None:
        """Appends ``frame`` with its ground-truth boxes drawn."""
        self.add_image(draw_ground_truth(frame))

    def add_image(self, rgb: np.ndarray) -> None:
        """Appends an RGB image, padded to even sides where needed (said once on stderr)."""
        padded = pad_to_even(rgb)
        if padded is not rgb and not self._told:
            print(
                f"flowdet: {self.path.name}: {rgb.shape[1]}x{rgb.shape[0]} padded to "
                f"{padded.shape[1]}x{padded.shape[0]} (H.264 needs even sides)",
                file=sys.stderr,
            )
            self._told = True
        self._writer.append_data(padded)

    def close(self) -> None:
        """Finishes and closes the video file."""
        self._writer.close()
