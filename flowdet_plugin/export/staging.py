"""Output directories that appear only when complete: staged beside the target, renamed at the end."""

from __future__ import annotations

import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path


class OutputDirError(ValueError):
    """The output directory cannot be used; the message names it."""


def check_output_dir(out: Path, overwrite: bool) -> None:
    """Fail early, before any work, if ``out`` cannot be (re)written."""
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"output path {out} exists and is not a directory")
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise OutputDirError(f"output directory {out} is not empty; pass --overwrite to replace it")
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f"cannot create output directory {out}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputDirError(f"output directory {out} is not writable (no write permission on {parent})")


@contextmanager
def staged_output_dir(out: Path, overwrite: bool = False):
    """Yield a staging folder; on success it replaces ``out``, on error it is removed.

    An earlier complete ``out`` is left untouched unless the new one completes.
    """
    out = Path(out)
    check_output_dir(out, overwrite)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.resolve().parent))
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    stage.rename(out)
