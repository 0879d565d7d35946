"""Frames read back from a folder that ``flowdet render`` wrote: the same Frames the live render gave.

A clip folder holds ``scenario.json`` (the spec and seed), ``frames.jsonl`` (one record per frame:
time, regime, ego, camera, objects, the image's file) and ``frames/NNNNNN.png`` (the images after
sensor effects, lossless), with ``flow/`` and ``depth/`` when it was rendered with them. Perception,
switching and every score then run on it as on the live render, without rendering.

Opening a clip checks it against itself (``clip_checks.py``): every record is parsed, in frame order at
the clip's rate, with finite boxes and file names inside the clip, and every PNG's header has the
camera's size. Images are decoded only as frames are asked for.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from pydantic import ValidationError

from flowdet_plugin.common.stage_clock import StageClock
from flowdet_plugin.sources.clip_checks import box_of, inside, order_problem, png_size, strict_constant
from flowdet_plugin.types import Box3D, CameraModel, EgoState, Frame, GroundTruthObject, Regime
from scenarios.spec import ScenarioSpec

RECORD_KEYS = ("index", "t", "scenario", "seed", "regime", "ego", "camera", "objects")
FILE_KEYS = ("file_name", "flow_file", "depth_file")


class SourceError(ValueError):
    """A frame source cannot be read; the message names the file (and the line or field)."""


def read_rgb(path: Path) -> np.ndarray:
    """An image file as HxWx3 uint8 RGB; a ``SourceError`` naming it when it is missing or cannot be decoded."""
    if not path.is_file():
        raise SourceError(f"{path}: missing")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SourceError(f"{path}: not a readable image (corrupt or not an image)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def camera_of(record: dict) -> CameraModel:
    """The ``CameraModel`` of a frame record's ``camera`` entry."""
    return CameraModel(**{**record, "camera_to_world": np.array(record["camera_to_world"], float)})


def object_of(record: dict) -> GroundTruthObject:
    """The ``GroundTruthObject`` of one entry of a frame record's ``objects`` (boxes checked finite)."""
    visible = record["visible_box"]
    b3 = record["box3d"]
    return GroundTruthObject(
        track_id=int(record["track_id"]),
        category=record["category"],
        visible_box=None if visible is None else box_of(visible, "visible_box"),
        amodal_box=box_of(record["amodal_box"], "amodal_box"),
        visible_pixels=int(record["visible_pixels"]),
        truncation=float(record["truncation"]),
        visible_fraction=float(record["visible_fraction"]),
        distance=float(record["distance"]),
        range_rate=float(record["range_rate"]),
        relative_velocity=tuple(float(v) for v in record["relative_velocity"]),
        ignore=bool(record["ignore"]),
        box3d=Box3D(tuple(b3["center"]), tuple(b3["size"]), float(b3["yaw"])),
    )


def frame_fields(record: dict) -> dict:
    """A frame record's Frame fields other than its images and extras."""
    return {
        "index": int(record["index"]),
        "t": float(record["t"]),
        "scenario": str(record["scenario"]),
        "seed": int(record["seed"]),
        "camera": camera_of(record["camera"]),
        "ego": EgoState(**record["ego"]),
        "objects": [object_of(o) for o in record["objects"]],
        "regime": Regime(record["regime"]),
    }


class ClipFolder:
    """The frames of a rendered clip folder, in order (``frames``: only the first so many).

    ``spec`` and ``seed`` are the clip's own (from ``scenario.json``); ``with_flow`` / ``with_depth``
    load the ground-truth flow / depth where the clip has them (else those stay None, as a live clip
    without them). The records and image sizes are checked when the clip is opened; the images are
    read as frames are asked for. Anything wrong is a ``SourceError`` naming the file (and line).
    """

    def __init__(self, folder: Path, frames: int | None = None, with_flow: bool = False, *, with_depth: bool = False):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SourceError(f"--clip {self.folder}: no such folder")
        for name in ("scenario.json", "frames.jsonl"):
            if not (self.folder / name).is_file():
                raise SourceError(
                    f"--clip {self.folder}: not a clip (no {name}); a clip is the folder `flowdet render` writes"
                )
        self.spec, self.seed = self._scenario(self.folder / "scenario.json")
        self.records = self._records(self.folder / "frames.jsonl")
        if frames is not None:
            if frames > len(self.records):
                raise SourceError(f"--frames {frames}: the clip {self.folder} has {len(self.records)} frames")
            self.records = self.records[:frames]
        self.entries = [self._entry(rec, number) for number, rec in enumerate(self.records, 1)]
        self.with_flow, self.with_depth = with_flow, with_depth
        self.clock = StageClock()

    @staticmethod
    def _scenario(path: Path) -> tuple[ScenarioSpec, int]:
        try:
            meta = json.loads(path.read_text(encoding="utf-8"), parse_constant=strict_constant)
            return ScenarioSpec.model_validate(meta["spec"]), int(meta["seed"])
        except (ValueError, KeyError, TypeError, ValidationError) as exc:
            raise SourceError(f"{path}: not a clip's scenario record ({type(exc).__name__}: {exc})") from None

    @staticmethod
    def _records(path: Path) -> list[dict]:
        records = []
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            raise SourceError(f"{path}: cannot be read as text ({exc})") from None
        for number, line in enumerate(lines, 1):
            try:
                rec = json.loads(line, parse_constant=strict_constant)
            except ValueError as exc:
                raise SourceError(f"{path}: line {number} is not JSON ({exc})") from None
            if not isinstance(rec, dict):
                raise SourceError(f"{path}: line {number} is not a frame record (a JSON object)")
            missing = [k for k in (*RECORD_KEYS, "file_name") if k not in rec]
            if missing:
                raise SourceError(f"{path}: line {number} has no {', '.join(missing)}")
            records.append(rec)
        if not records:
            raise SourceError(f"{path}: no frames")
        return records

    @property
    def rendered_count(self) -> int:
        """Frames this clip yields."""
        return len(self.records)

    def _entry(self, rec: dict, number: int) -> tuple[dict, dict[str, Path]]:
        """Line ``number``'s Frame fields and its files (by record key), checked against the clip."""
        try:
            fields = frame_fields(rec)
            files = {key: inside(self.folder, rec[key], key) for key in FILE_KEYS if key in rec}
        except (KeyError, TypeError, ValueError) as exc:
            raise self._line_error(number, f"{type(exc).__name__}: {exc}") from None
        problem = order_problem(fields["index"], fields["t"], number, fps=self.spec.camera.fps)
        problem = problem or self._camera_problem(fields["camera"])
        if problem is not None:
            raise self._line_error(number, problem)
        self._check_image(files["file_name"])
        return fields, files

    def _line_error(self, number: int, problem: str) -> SourceError:
        return SourceError(f"{self.folder / 'frames.jsonl'}: line {number}: {problem}")

    def _camera_problem(self, recorded: CameraModel) -> str | None:
        own, camera = f"{recorded.width}x{recorded.height}", self.spec.camera
        if own == f"{camera.width}x{camera.height}":
            return None
        return f"its camera is {own}, but scenario.json's is {camera.width}x{camera.height}"

    def _check_image(self, image: Path) -> None:
        """The PNG's header says the camera's size (the image itself is decoded when its frame is read)."""
        camera = self.spec.camera
        try:
            width, height = png_size(image)
        except ValueError as exc:
            raise SourceError(str(exc)) from None
        if (width, height) != (camera.width, camera.height):
            raise SourceError(
                f"{image}: {width}x{height} px, but the clip's camera (scenario.json) is {camera.width}x{camera.height}"
            )

    def __iter__(self) -> Iterator[Frame]:
        for (fields, files), rec in zip(self.entries, self.records):
            with self.clock("read_clip"):
                frame = self._frame(fields, files, rec)
            yield frame

    def _frame(self, fields: dict, files: dict[str, Path], rec: dict) -> Frame:
        return Frame(
            **fields,
            rgb=read_rgb(files["file_name"]),
            depth=self._array(files.get("depth_file")) if self.with_depth else None,
            instance_ids=None,
            flow=self._array(files.get("flow_file")) if self.with_flow else None,
            extras={k: v for k, v in rec.items() if k not in (*RECORD_KEYS, *FILE_KEYS)},
        )

    @staticmethod
    def _array(path: Path | None) -> np.ndarray | None:
        if path is None:
            return None
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise SourceError(f"{path}: cannot be read ({exc})") from None
