"""A user's Python detector class, run through the interface our own networks are called through.

The contract (``GridModel``'s backend hook, so a class is a drop-in for ODN's network):

- **constructor**: ``Class(device=DEVICE)`` when it has a ``device`` parameter (``"cpu"`` or ``"cuda"``: where
  the run puts its networks), else ``Class()``; built once per run and detector;
- ``layout``: a ``DenseLayout`` (``layout.py``: network input size [px], class names, strides, anchors), or its
  fields as a dict;
- ``raw_outputs(batch)``: ``batch`` is a ``(B, h, w, 3)`` uint8 RGB array already resized to the layout's input
  (``h = input_height``, ``w = input_width``; B = 1 per frame in a run); it returns one raw grid per layout grid,
  finest first, each ``(B, K * (5 + C), rows, cols)`` (anything ``np.asarray`` reads: numpy, a CPU tensor), in
  the channel order of ``layout.py`` (raw logits, YOLOv5 box encoding).

- optional ``at_input_size((w, h))``: the same detector reading another input size (an object keeping this
  contract, its ``layout`` at that size), as our fully convolutional networks do; without it the class reads
  its declared input size only, and an action at another size is refused.

Everything after that is ours, as for our own networks: decoding, the scalar or per-cell thresholds (Hybrid's
flow), NMS and the ranked list.
"""

from __future__ import annotations

import numpy as np
from pydantic import ValidationError

from flowdet_plugin.detectors.layout import DenseLayout
from flowdet_plugin.detectors.model import GridModel


def _layout_of(instance, name: str) -> DenseLayout:
    layout = getattr(instance, "layout", None)
    if isinstance(layout, DenseLayout):
        return layout
    if isinstance(layout, dict):
        try:
            return DenseLayout.model_validate(layout)
        except ValidationError as exc:
            err = exc.errors()[0]
            raise ValueError(f"detector: {name}: layout.{'.'.join(str(p) for p in err['loc'])}: {err['msg']}") from None
    raise ValueError(
        f"detector: {name}: layout must be a DenseLayout or its fields as a dict, got {type(layout).__name__}"
    )


class PythonDetector(GridModel):
    """A user's class instance (``instance``) behind our preprocessing and decoding; ``name`` labels its results."""

    def __init__(self, instance, name: str) -> None:
        self.instance, self.label = instance, name
        self.name = f"{name} (Python)"  # never mistaken for the shipped network it may wrap
        self.layout = _layout_of(instance, name)

    def at_input_size(self, size: tuple[int, int] | None) -> GridModel:
        """This detector at input ``size`` (w, h) [px]: through the class's own ``at_input_size`` where it has one,
        else only its declared size."""
        if size is None or tuple(size) == (self.layout.input_width, self.layout.input_height):
            return self
        if not callable(getattr(self.instance, "at_input_size", None)):
            raise ValueError(
                f"{self.name}: a Python detector without at_input_size reads only its declared input "
                f"{self.layout.input_width}x{self.layout.input_height}, not {size[0]}x{size[1]}"
            )
        resized = PythonDetector(self.instance.at_input_size(tuple(size)), f"{self.label}@{size[0]}x{size[1]}")
        if (resized.layout.input_width, resized.layout.input_height) != tuple(size):
            raise ValueError(f"{self.name}: at_input_size({size}) gave a layout of another input size")
        return resized

    def raw_outputs(self, batch: np.ndarray) -> list[np.ndarray]:
        """The class's raw grids as float32 arrays, each checked against the declared layout's shape."""
        outputs = list(self.instance.raw_outputs(batch))
        if len(outputs) != len(self.layout.grids):
            raise ValueError(
                f"{self.name}: raw_outputs returned {len(outputs)} grids, the layout declares {len(self.layout.grids)}"
            )
        arrays = []
        for g, out in enumerate(outputs):
            array = np.asarray(out, dtype=np.float32)
            expected = (len(batch), self.layout.channels(g), *self.layout.grid_shape(g))
            if array.shape != expected:
                raise ValueError(f"{self.name}: grid {g} has shape {array.shape}, the declared layout needs {expected}")
            arrays.append(array)
        return arrays
