"""The two registered detector designs: ``tiny`` (real-time ODN, YOLOv3-tiny's role) and ``complex``
(the accurate one, YOLOv3's role). Both read 480x288 RGB (0.75 of the 640x384 camera) and predict
on strides 8, 16 and 32 with three anchors per cell; anchors are fitted to the training boxes.
"""

from __future__ import annotations

from dataclasses import dataclass

from flowdet_plugin.detectors.network import ArchSpec

INPUT_SIZE = (480, 288)  # (w, h) [px]
STRIDES = (8, 16, 32)
ANCHORS_PER_CELL = 3


@dataclass(frozen=True)
class Design:
    arch: ArchSpec
    input_size: tuple[int, int] = INPUT_SIZE
    strides: tuple[int, ...] = STRIDES


DESIGNS = {
    "tiny": Design(ArchSpec(widths=(8, 16, 32, 96, 192), depths=(0, 0, 1, 1, 1), neck=48)),
    "complex": Design(ArchSpec(widths=(16, 32, 80, 160, 320), depths=(0, 1, 2, 2, 1), neck=96)),
}
