"""Errors of a write that name the file being written."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np


@contextmanager
def naming(path: Path) -> Iterator[None]:
    """Name ``path`` in an ``OSError`` raised while writing it that names no file (a full disk's
    "No space left on device", numpy's "245760 requested and 207840 written")."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def write_image(path: Path, bgr: np.ndarray) -> None:
    """``cv2.imwrite`` of the HxWx3 uint8 BGR image, raising an ``OSError`` naming ``path`` where it fails."""
    with naming(path):
        if not cv2.imwrite(str(path), bgr):
            raise OSError(None, "the image could not be written (disk full?)")
