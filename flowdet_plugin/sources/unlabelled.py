"""Frames without ground truth: a video file or a folder of images, from any camera.

Each Frame carries only its index, time (index / fps) [s] and image; camera, ego, objects and regime
are None, so a run on them detects, switches and writes its queue and video but scores nothing.
Frames must all have the first one's size; a frame that cannot be read is a ``SourceError`` naming
the file (and the frame).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from flowdet_plugin.common.camera_size import check_frame_size
from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.sources.clip_folder import SourceError, read_rgb
from flowdet_plugin.types import Frame

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def unlabelled_frame(index: int, fps: float, rgb: np.ndarray, *, source: str) -> Frame:
    """A Frame with an image and its time only: no camera model, ego state, objects or regime."""
    return Frame(
        index=index,
        t=index / fps,
        scenario=source,
        seed=None,
        rgb=rgb,
        depth=None,
        instance_ids=None,
        camera=None,
        ego=None,
        objects=None,
        regime=None,
    )


class _Unlabelled:
    """What a run needs of a source besides its frames: name, rate [frames/s], size [px], count."""

    spec = None
    seed = None

    def __init__(self, name: str, fps: float, width: int, height: int, count: int | None, *, where: str) -> None:
        """``where`` names the source in errors (frames too small to run on)."""
        try:
            check_frame_size(width, height)
        except ValueError as exc:
            raise SourceError(f"{where}: {exc}") from None
        self.name, self.fps, self.width, self.height = name, float(fps), int(width), int(height)
        self.rendered_count = count
        self.clock = StageClock()

    def identity(self) -> dict:
        return {"name": self.name, "seed": None, "camera": f"{self.width}x{self.height}", "fps": self.fps}

    def _checked(self, rgb: np.ndarray, where: str) -> np.ndarray:
        if rgb.shape[:2] != (self.height, self.width):
            raise SourceError(
                f"{where}: {rgb.shape[1]}x{rgb.shape[0]} px, but the first frame is {self.width}x{self.height}; "
                "frames of changing size cannot be run as one clip"
            )
        return rgb


def _fps_given(fps: float | None, what: str) -> float:
    if fps is None:
        raise SourceError(f"{what} has no frame rate: give --fps")
    if not fps > 0:
        raise SourceError(f"--fps: expected > 0, got {fps}")
    return float(fps)


class ImageFolder(_Unlabelled):
    """The images of ``folder`` (png, jpg, bmp) in name order at ``fps``; the first ``frames`` of them."""

    def __init__(self, folder: Path, fps: float | None, frames: int | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"--images {self.folder}: no such folder")
        self.paths = sorted(p for p in self.folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not self.paths:
            raise SourceError(f"--images {self.folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
        self.paths = self.paths[:frames]
        first = read_rgb(self.paths[0])
        super().__init__(
            self.folder.name,
            _fps_given(fps, f"--images {self.folder}"),
            first.shape[1],
            first.shape[0],
            len(self.paths),
            where=str(self.paths[0]),
        )

    def __iter__(self) -> Iterator[Frame]:
        for index, path in enumerate(self.paths):
            with self.clock("read_images"):
                rgb = self._checked(read_rgb(path), str(path))
            yield unlabelled_frame(index, self.fps, rgb, source=self.name)


class VideoFile(_Unlabelled):
    """The frames of a video file (any container and codec OpenCV's FFmpeg reads) at the container's rate,
    or ``fps`` where given; the first ``frames`` of them."""

    def __init__(self, path: Path, fps: float | None, frames: int | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise SourceError(f"--video {self.path}: no such file")
        capture = cv2.VideoCapture(str(self.path))
        try:
            ok, bgr = capture.read() if capture.isOpened() else (False, None)
            if not ok:
                raise SourceError(f"--video {self.path}: cannot be decoded (not a video OpenCV's FFmpeg reads)")
            stated = capture.get(cv2.CAP_PROP_FPS)
            count = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        finally:
            capture.release()
        rate = fps if fps is not None else (stated if stated and stated > 0 else None)
        self.container_count = count if count > 0 else None  # None: the container does not say (a raw stream)
        count = self.container_count
        if frames is not None:
            count = frames if count is None else min(count, frames)
        self.frames = frames
        super().__init__(
            self.path.name,
            _fps_given(rate, f"--video {self.path}"),
            bgr.shape[1],
            bgr.shape[0],
            count,
            where=f"--video {self.path}",
        )

    def __iter__(self) -> Iterator[Frame]:
        capture = cv2.VideoCapture(str(self.path))
        try:
            index = 0
            while self.frames is None or index < self.frames:
                with self.clock("read_video"):
                    ok, bgr = capture.read()
                if not ok:
                    self._check_ended(index)
                    break
                rgb = self._checked(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), f"{self.path} frame {index}")
                yield unlabelled_frame(index, self.fps, rgb, source=self.name)
                index += 1
        finally:
            capture.release()

    def _check_ended(self, index: int) -> None:
        """The stream ended after ``index`` frames: a ``SourceError`` when the container or ``--frames`` said more."""
        if self.rendered_count is None or index >= self.rendered_count:
            return
        if self.container_count is None:  # the count was --frames alone
            raise SourceError(f"--frames {self.frames}: {self.path} holds {index} frames")
        raise SourceError(
            f"{self.path} frame {index}: cannot be decoded (the container holds {self.container_count}); "
            "the file is damaged or cut short"
        )
