"""A recorded clip checked against itself when it is opened: strict JSON records, frames in order at the
clip's rate, finite 4-number boxes, file names inside the clip, and images of the clip's camera size.

The checks read only the records and each PNG's header (its first 24 bytes), never a whole image.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path, PurePosixPath, PureWindowsPath

from flowdet_plugin.types import BoxXYXY

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
CLOCK_TOLERANCE_S = 1e-6  # a frame's recorded time may differ from index / fps by float noise only [s]


def strict_constant(name: str) -> float:
    """``json.loads(..., parse_constant=strict_constant)``: NaN and Infinity are not JSON numbers."""
    raise ValueError(f"{name} is not a number strict JSON allows")


def box_of(values, name: str) -> BoxXYXY:
    """``[x0, y0, x1, y1]`` [px] as four finite floats; a ``ValueError`` naming ``name`` otherwise."""
    if not isinstance(values, list | tuple) or len(values) != 4:
        raise ValueError(f"{name}: expected 4 numbers [x0, y0, x1, y1], got {values!r}")
    box = tuple(float(v) for v in values)
    if not all(math.isfinite(v) for v in box):
        raise ValueError(f"{name}: expected finite numbers, got {values!r}")
    return box


def inside(folder: Path, name, key: str) -> Path:
    """``folder / name`` for a file name a record gives (``key``): relative and without ``..``, so inside
    the clip; a ``ValueError`` otherwise."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"{key}: expected a file name inside the clip, got {name!r}")
    posix, windows = PurePosixPath(name), PureWindowsPath(name)
    if posix.is_absolute() or windows.is_absolute() or windows.drive or ".." in windows.parts:
        raise ValueError(f"{key} {name!r}: not inside the clip (absolute, or through '..')")
    return folder / posix


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) [px] of a PNG file from its header alone; a ``ValueError`` naming it otherwise."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(24)
    except FileNotFoundError:
        raise ValueError(f"{path}: missing") from None
    except OSError as exc:
        raise ValueError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if len(head) < 24 or head[:8] != PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a readable image (no PNG header)")
    width, height = struct.unpack(">II", head[16:24])
    return int(width), int(height)


def order_problem(index: int, t: float, number: int, *, fps: float) -> str | None:
    """What is wrong with the frame ``index`` at ``t`` [s] on line ``number`` of a clip at ``fps``
    [frames/s] (line n holds frame n - 1, at (n - 1) / fps), or None."""
    expected = number - 1
    if index < expected:
        return f"frame {index} where frame {expected} belongs (a line repeated or out of order)"
    if index > expected:
        return f"frame {index} where frame {expected} belongs (a line missing or out of order)"
    if not abs(t - index / fps) <= CLOCK_TOLERANCE_S:
        return f"t = {t} s, but frame {index} at the clip's {fps:g} frames/s is at {index / fps:.6f} s"
    return None
