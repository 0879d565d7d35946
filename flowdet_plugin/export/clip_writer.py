"""Writes a rendered clip to a directory: frames/, frames.jsonl, annotations.coco.json, preview.mp4,
and optionally flow/ and depth/ (float32 .npy) and YOLO labels."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from flowdet_plugin.common.progress import progress
from flowdet_plugin.common.writing import naming, write_image
from flowdet_plugin.export.preview import PreviewWriter
from flowdet_plugin.scoring.coco_format import CocoBuilder, yolo_lines
from flowdet_plugin.types import Frame


class ClipWriter:
    """Incremental writer into ``folder`` (normally a staging folder, see staging.py)."""

    def __init__(
        self,
        folder: Path,
        fps: float,
        description: str,
        *,
        flow: bool = False,
        depth: bool = False,
        preview: bool = True,
        yolo: bool = False,
        prefix: str = "",
    ) -> None:
        self.folder = Path(folder)
        self.prefix = prefix
        self.flow, self.depth, self.yolo = flow, depth, yolo
        for sub, wanted in (("frames", True), ("flow", flow), ("depth", depth), ("labels", yolo)):
            if wanted:
                (self.folder / sub).mkdir(parents=True, exist_ok=True)
        self._jsonl = open(self.folder / "frames.jsonl", "a", encoding="utf-8")
        self.coco = CocoBuilder(description)
        self._preview = PreviewWriter(self.folder / "preview.mp4", fps) if preview else None

    def add(self, frame: Frame) -> None:
        """Write ``frame``'s files and records; an ``OSError`` names the file it could not write (a full disk)."""
        stem = f"{self.prefix}{frame.index:06d}"
        file_name = f"frames/{stem}.png"
        write_image(self.folder / file_name, cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        record = frame.to_record()
        record["file_name"] = file_name
        if self.flow and frame.flow is not None:
            record["flow_file"] = self._save(f"flow/{stem}.npy", frame.flow)
        if self.depth:
            record["depth_file"] = self._save(f"depth/{stem}.npy", frame.depth)
        if self.yolo:
            with naming(labels := self.folder / "labels" / f"{stem}.txt"):
                labels.write_text("\n".join(yolo_lines(frame)) + "\n", encoding="utf-8")
        with naming(self.folder / "frames.jsonl"):
            self._jsonl.write(json.dumps(record) + "\n")
        self.coco.add(frame, file_name)
        if self._preview is not None:
            with naming(self._preview.path):
                self._preview.add(frame)

    def _save(self, name: str, array: np.ndarray) -> str:
        """``array`` as the .npy file ``name`` in the clip; ``name``."""
        with naming(self.folder / name):
            np.save(self.folder / name, array)
        return name

    def close(self) -> None:
        """Closes frames.jsonl and the preview and writes annotations.coco.json; an ``OSError`` names the file."""
        with naming(self.folder / "frames.jsonl"):
            self._jsonl.close()
        if self._preview is not None:
            with naming(self._preview.path):
                self._preview.close()
        with naming(coco := self.folder / "annotations.coco.json"):
            coco.write_text(json.dumps(self.coco.to_dict()), encoding="utf-8")


def write_frames(writer: ClipWriter, frames: Iterable[Frame], *, total: int, label: str) -> int:
    """Every frame into ``writer``, with progress under ``label`` (``total`` expected), then close it; how many."""
    n = 0
    for frame in progress(frames, total=total, desc=label, unit="frame"):
        writer.add(frame)
        n += 1
    writer.close()
    return n
