"""pybullet, imported without the build-time banner its C module writes to stderr.

The banner ("pybullet build time: ...") is written by C stdio, so Python's ``sys.stderr`` cannot catch
it: file descriptors 1 and 2 point at the null device while the module loads, and C's buffers are
flushed before they are restored. An import error still raises as usual.
"""

from __future__ import annotations

import ctypes
import importlib
import os
import sys
from types import ModuleType

STREAMS = (1, 2)  # stdout, stderr


def import_pybullet() -> ModuleType:
    """The ``pybullet`` module; the first import prints nothing."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in STREAMS]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in STREAMS:
            os.dup2(null, fd)
        module = importlib.import_module("pybullet")
        ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in zip(STREAMS, saved):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)
    return module
