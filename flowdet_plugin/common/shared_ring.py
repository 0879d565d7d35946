"""Fixed-shape numpy arrays handed from one process to another through a ring of shared-memory slots.

A 640x384 render (image, depth, ids: 2.7 MB) sent through a pipe is pickled, written, read and
unpickled: four copies and ~3 ms a frame on each side. Here the producer copies it into a free
slot and sends only the slot's number; the consumer copies it out and frees the slot. ``slots``
bounds how far the producer runs ahead (it waits for a free slot). The ring is made by the
consumer before the producer is forked, and unlinked by it in ``close``.
"""

from __future__ import annotations

from multiprocessing import shared_memory

import numpy as np


class SharedRing:
    """``slots`` shared buffers, each holding one array per ``fields`` entry (name -> (shape, dtype))."""

    def __init__(self, context, fields: dict[str, tuple[tuple[int, ...], str]], slots: int) -> None:
        self.fields = {name: (tuple(shape), np.dtype(dtype)) for name, (shape, dtype) in fields.items()}
        self._offsets, size = {}, 0
        for name, (shape, dtype) in self.fields.items():
            self._offsets[name] = size
            size += int(np.prod(shape)) * dtype.itemsize
        self._memory = [shared_memory.SharedMemory(create=True, size=max(1, size)) for _ in range(slots)]
        self._free = context.Queue()
        for slot in range(slots):
            self._free.put(slot)

    def _view(self, slot: int, name: str) -> np.ndarray:
        shape, dtype = self.fields[name]
        return np.ndarray(shape, dtype, buffer=self._memory[slot].buf, offset=self._offsets[name])

    def put(self, arrays: dict[str, np.ndarray]) -> int:
        """Producer: copy ``arrays`` (exactly ``fields``) into a free slot (waiting for one); its number."""
        for name, array in arrays.items():
            shape, dtype = self.fields[name]
            if array.shape != shape or array.dtype != dtype:
                raise ValueError(f"shared ring: {name} is {array.dtype} {array.shape}, the ring holds {dtype} {shape}")
        slot = self._free.get()
        for name, array in arrays.items():
            np.copyto(self._view(slot, name), array)
        return slot

    def take(self, slot: int) -> dict[str, np.ndarray]:
        """Consumer: the arrays of ``slot``, copied out; the slot is free again."""
        arrays = {name: self._view(slot, name).copy() for name in self.fields}
        self._free.put(slot)
        return arrays

    def close(self) -> None:
        """Consumer: release and unlink every slot."""
        for memory in self._memory:
            memory.close()
            memory.unlink()
        self._free.close()
        self._free.cancel_join_thread()
