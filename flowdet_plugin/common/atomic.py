"""Write a file so that readers see either the old content or the complete new one, never a part."""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path


def new_file_mode(folder: Path) -> int:
    """The permission bits a new file in ``folder`` gets: 0o666 less the umask (0o644 under umask 022).

    Read from a probe file, so that the process's umask is never changed (other threads may create files).
    """
    probe = Path(folder) / f".mode-probe-{os.getpid()}-{secrets.token_hex(4)}"
    fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
    try:
        return stat.S_IMODE(os.fstat(fd).st_mode)
    finally:
        os.close(fd)
        probe.unlink()


def atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` into a hidden sibling, then rename it over ``path`` (same filesystem).

    The file gets the mode of any new file (``new_file_mode``), whatever mode the writer gave ``tmp``
    (safetensors, for one, writes 0o600)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        write(tmp)
        os.chmod(tmp, new_file_mode(path.parent))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: Path, text: str) -> None:
    """Writes ``text`` to ``path`` atomically."""
    atomic_write(path, lambda p: p.write_text(text))


def atomic_write_json(path: Path, data) -> None:
    """Writes ``data`` to ``path`` atomically as indented JSON with a final newline."""
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")
