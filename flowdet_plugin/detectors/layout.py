"""The declared layout of a dense-grid detector output (what ODN hands to decoding and Hybrid).

A detector's forward pass returns one raw tensor per output grid, shaped
``(batch, K * (5 + C), H, W)`` with ``H = input_height / stride`` and ``W = input_width / stride``.
Channels are grouped by anchor slot ``k``; within a slot they are
``[tx, ty, tw, th, objectness, class_0 ... class_{C-1}]``, all raw (pre-sigmoid) logits.
This is the paper's B_{M,N,K}: every cell's every box, before any threshold.

Box encoding ``yolov5`` (with ``s`` = sigmoid, cell (row i, col j), stride ``S`` [px],
anchor ``(aw, ah)`` [px] at the network input)::

    cx = (2 s(tx) - 0.5 + j) * S        w = (2 s(tw))^2 * aw
    cy = (2 s(ty) - 0.5 + i) * S        h = (2 s(th))^2 * ah
    confidence = s(objectness) * max_c s(class_c)

A model of another origin plugs in through the ONNX adapter by declaring this layout in JSON.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

BOX_FIELDS = 5  # tx, ty, tw, th, objectness


class GridSpec(BaseModel):
    """One output grid: its ``stride`` [px of network input] and anchor boxes ``(w, h)`` [px]."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    stride: int = Field(..., gt=0)
    anchors: tuple[tuple[float, float], ...] = Field(..., min_length=1)

    @model_validator(mode="after")
    def _check(self) -> GridSpec:
        if any(w <= 0 or h <= 0 for w, h in self.anchors):
            raise ValueError("anchors: widths and heights must be positive [px]")
        return self

    @property
    def num_anchors(self) -> int:
        """Number of anchor slots per cell (K)."""
        return len(self.anchors)


class DenseLayout(BaseModel):
    """Network input size [px], class names, box encoding and output grids (finest first)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)

    input_width: int = Field(..., gt=0)
    input_height: int = Field(..., gt=0)
    class_names: tuple[str, ...] = Field(..., min_length=1)
    box_encoding: Literal["yolov5"] = "yolov5"
    grids: tuple[GridSpec, ...] = Field(..., min_length=1)

    @model_validator(mode="after")
    def _check(self) -> DenseLayout:
        for g in self.grids:
            if self.input_width % g.stride or self.input_height % g.stride:
                raise ValueError(
                    f"grids: stride {g.stride} does not divide the input {self.input_width}x{self.input_height}"
                )
        return self

    @property
    def num_classes(self) -> int:
        """Number of classes (C)."""
        return len(self.class_names)

    def grid_shape(self, index: int) -> tuple[int, int]:
        """(rows, cols) of output grid ``index``."""
        s = self.grids[index].stride
        return self.input_height // s, self.input_width // s

    def channels(self, index: int) -> int:
        """Raw channels of output grid ``index``: K * (5 + C)."""
        return self.grids[index].num_anchors * (BOX_FIELDS + self.num_classes)
