"""Frames read back from a folder that ``flowdet render`` wrote: the same Frames the live render gave.

A clip folder holds ``scenario.json`` (the spec and seed), ``frames.jsonl`` (one record per frame:
time, regime, ego, camera, objects, the image's file) and ``frames/NNNNNN.png`` (the images after
sensor effects, lossless), with ``flow/`` and ``depth/`` when it was rendered with them. Perception,
switching and every score then run on it as on the live render, without rendering.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
from pydantic import ValidationError

from flowdet_plugin.common.stage_clock import StageClock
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
    return CameraModel(**{**record, "camera_to_world": np.array(record["camera_to_world"], float)})


def object_of(record: dict) -> GroundTruthObject:
    box = lambda b: None if b is None else tuple(float(v) for v in b)  # noqa: E731
    b3 = record["box3d"]
    return GroundTruthObject(
        track_id=int(record["track_id"]),
        category=record["category"],
        visible_box=box(record["visible_box"]),
        amodal_box=box(record["amodal_box"]),
        visible_pixels=int(record["visible_pixels"]),
        truncation=float(record["truncation"]),
        visible_fraction=float(record["visible_fraction"]),
        distance=float(record["distance"]),
        range_rate=float(record["range_rate"]),
        relative_velocity=tuple(float(v) for v in record["relative_velocity"]),
        ignore=bool(record["ignore"]),
        box3d=Box3D(tuple(b3["center"]), tuple(b3["size"]), float(b3["yaw"])),
    )


class RecordedClip:
    """The frames of a rendered clip folder, in order (``frames``: only the first so many).

    ``spec`` and ``seed`` are the clip's own (from ``scenario.json``); ``with_flow`` / ``with_depth``
    load the ground-truth flow / depth where the clip has them (else those stay None, as a live clip
    without them). Frames are read as they are asked for; a missing or corrupt image, or one whose
    size is not the camera's, is a ``SourceError`` naming the file.
    """

    def __init__(self, folder: Path, frames: int | None = None, with_flow: bool = False, with_depth: bool = False):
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
        self.with_flow, self.with_depth = with_flow, with_depth
        self.clock = StageClock()

    @staticmethod
    def _scenario(path: Path) -> tuple[ScenarioSpec, int]:
        try:
            meta = json.loads(path.read_text())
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
                rec = json.loads(line)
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
        return len(self.records)

    def __iter__(self) -> Iterator[Frame]:
        for number, rec in enumerate(self.records, 1):
            with self.clock("read_clip"):
                frame = self._frame(rec, number)
            yield frame

    def _frame(self, rec: dict, number: int) -> Frame:
        try:
            image = self.folder / rec["file_name"]
            fields = {
                "index": int(rec["index"]),
                "t": float(rec["t"]),
                "scenario": str(rec["scenario"]),
                "seed": int(rec["seed"]),
                "camera": camera_of(rec["camera"]),
                "ego": EgoState(**rec["ego"]),
                "objects": [object_of(o) for o in rec["objects"]],
                "regime": Regime(rec["regime"]),
            }
        except (KeyError, TypeError, ValueError) as exc:
            raise SourceError(f"{self.folder / 'frames.jsonl'}: line {number}: {type(exc).__name__}: {exc}") from None
        rgb, camera = read_rgb(image), fields["camera"]
        if rgb.shape[:2] != (camera.height, camera.width):
            raise SourceError(
                f"{image}: {rgb.shape[1]}x{rgb.shape[0]} px, but its record's camera is {camera.width}x{camera.height}"
            )
        return Frame(
            **fields,
            rgb=rgb,
            depth=self._array(rec, "depth_file") if self.with_depth else None,
            instance_ids=None,
            flow=self._array(rec, "flow_file") if self.with_flow else None,
            extras={k: v for k, v in rec.items() if k not in (*RECORD_KEYS, *FILE_KEYS)},
        )

    def _array(self, rec: dict, key: str) -> np.ndarray | None:
        if key not in rec:
            return None
        path = self.folder / rec[key]
        try:
            return np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise SourceError(f"{path}: cannot be read ({exc})") from None
