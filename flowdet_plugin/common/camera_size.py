"""A camera size given as text, ``WxH`` in pixels (``--size 320x192``), validated with a plain message, and the
smallest frames flowdet runs on."""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator

MAX_SIDE_PX = 4096  # as the scenario schema's camera width / height
# The smallest frames the consumer's optical flow runs on: OpenCV's DIS on half-size frames needs 8 px
# a side and 12 px on one of them, so a frame needs 15 px a side and 23 px on one of them (round(x / 2)).
MIN_SIDE_PX = 15
MIN_LONG_SIDE_PX = 23


def check_frame_size(width: int, height: int) -> None:
    """A ``ValueError`` in words when frames of ``width`` x ``height`` [px] are too small to run on."""
    if min(width, height) < MIN_SIDE_PX or max(width, height) < MIN_LONG_SIDE_PX:
        raise ValueError(
            f"{width}x{height} px is too small: frames need {MIN_SIDE_PX} px a side and {MIN_LONG_SIDE_PX} px on "
            "one of them (the optical flow runs on half-size frames)"
        )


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
    check_frame_size(width, height)
    return f"{width}x{height}"


CameraSize = Annotated[str, AfterValidator(_normalised)]
