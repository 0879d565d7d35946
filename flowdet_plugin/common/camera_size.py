"""A camera size given as text, ``WxH`` in pixels (``--size 320x192``), validated with a plain message."""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator

MAX_SIDE_PX = 4096  # as the scenario schema's camera width / height


def parse_camera_size(text: str) -> tuple[int, int]:
    """``'320x192'`` -> (320, 192) [px]; a ``ValueError`` in words for anything else."""
    match = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if match is None:
        raise ValueError(f"expected WIDTHxHEIGHT in pixels, e.g. 320x192, got {text!r}")
    width, height = int(match[1]), int(match[2])
    if not (1 <= width <= MAX_SIDE_PX and 1 <= height <= MAX_SIDE_PX):
        raise ValueError(f"width and height must be 1..{MAX_SIDE_PX} px, got {width}x{height}")
    return width, height


def _normalised(text: str) -> str:
    width, height = parse_camera_size(text)
    return f"{width}x{height}"


CameraSize = Annotated[str, AfterValidator(_normalised)]
