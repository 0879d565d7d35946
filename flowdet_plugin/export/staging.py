"""The output rule of every command that writes a folder (README, "Where results go").

- **Staged**: the work goes into a hidden sibling ``.NAME.partial-PID-XXXX`` and is renamed onto
  ``NAME`` only when complete; a failure or Ctrl-C removes the stage, a ``kill -9`` leaves it for the
  next run into the same target to remove (its PID is no longer alive).
- **Non-empty targets** need ``overwrite``, and ``overwrite`` replaces only a folder that flowdet wrote
  itself: each one holds a small manifest, ``flowdet-manifest.json`` (command, version, time).
- **Never** the working directory, one of its parents, the home folder or ``/``.
- **Resumable** commands (sweep, test-scenarios, train-detector) write into their own folder as they
  go: ``resumable_output_dir`` creates it with a manifest, or accepts it when its manifest names the
  same command, and refuses any other folder.
"""

from __future__ import annotations

import json
import os
import re
import secrets
import shutil
import time
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

MANIFEST = "flowdet-manifest.json"
_STAGE_KINDS = ("partial", "old")


class OutputDirError(ValueError):
    """The output directory cannot be used; the message names it."""


def package_version() -> str:
    try:
        return metadata.version("flowdet")
    except metadata.PackageNotFoundError:
        return "unknown"


def read_manifest(folder: Path) -> dict | None:
    """The manifest flowdet left in ``folder``, or None (none, or not ours)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("written_by") == "flowdet" else None


def write_manifest(folder: Path, command: str) -> None:
    record = {
        "written_by": "flowdet",
        "command": command,
        "version": package_version(),
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (Path(folder) / MANIFEST).write_text(json.dumps(record, indent=2) + "\n")


def _refuse_protected(out: Path) -> None:
    target, cwd = out.resolve(), Path.cwd().resolve()
    if target == Path(target.anchor):
        raise OutputDirError(f"output directory {out} is the filesystem root; choose a folder of its own")
    if target == cwd or target in cwd.parents:
        raise OutputDirError(
            f"output directory {out} is the working directory or a parent of it; choose a folder of its own"
        )
    if target == Path.home().resolve():
        raise OutputDirError(f"output directory {out} is the home folder; choose a folder of its own")


def _is_nonempty_dir(out: Path) -> bool:
    return out.is_dir() and any(out.iterdir())


def _check_target(out: Path) -> None:
    """Neither a protected folder nor an existing file."""
    _refuse_protected(out)
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"output path {out} exists and is not a directory")


def check_output_dir(out: Path, overwrite: bool) -> None:
    """Fail early, before any work, if ``out`` cannot be (re)written under the output rule."""
    out = Path(out)
    _check_target(out)
    if _is_nonempty_dir(out):
        if not overwrite:
            raise OutputDirError(f"output directory {out} is not empty; pass --overwrite to replace it")
        if read_manifest(out) is None:
            raise OutputDirError(
                f"output directory {out} was not written by flowdet (no {MANIFEST}); --overwrite replaces only "
                "flowdet's own folders"
            )
    _make_parent(out)


def refuse_reading_from(out: Path, inputs: list[Path]) -> None:
    """An ``OutputDirError`` when ``out`` is, or holds, one of the ``inputs`` a command reads: replacing
    ``out`` would delete what it is made from."""
    target = Path(out).resolve()
    for given in inputs:
        source = Path(given).resolve()
        if source == target or target in source.parents:
            raise OutputDirError(f"output directory {out} holds the input {given}; write the result somewhere else")


def _make_parent(out: Path) -> None:
    parent = out.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f"cannot create output directory {out}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputDirError(f"output directory {out} is not writable (no write permission on {parent})")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_stages(target: Path) -> list[Path]:
    """Remove the stages of ``target`` left by processes that no longer run; the paths removed."""
    removed = []
    for kind in _STAGE_KINDS:
        for stage in target.parent.glob(f".{target.name}.{kind}-*"):
            pid = stage.name[len(f".{target.name}.{kind}-") :].split("-")[0]
            if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
                shutil.rmtree(stage, ignore_errors=True)
                removed.append(stage)
    return removed


def _new_sibling(target: Path, kind: str) -> Path:
    """A new hidden folder beside ``target`` named after this process (mode from the umask, as ``mkdir``)."""
    while True:
        path = target.parent / f".{target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputDirError(f"cannot write output directory {target}: {exc.strerror}") from None


@contextmanager
def staged_output_dir(out: Path, overwrite: bool = False, command: str = "flowdet"):
    """Yield a staging folder (with the manifest); on success it replaces ``out``, on error it is removed.

    An earlier complete ``out`` is left untouched unless the new one completes.
    """
    out = Path(out)
    check_output_dir(out, overwrite)
    target = out.resolve()
    remove_stale_stages(target)
    stage = _new_sibling(target, "partial")
    try:
        write_manifest(stage, command)
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if target.exists():
        old = _new_sibling(target, "old")
        target.rename(old / target.name)
        stage.rename(target)
        shutil.rmtree(old, ignore_errors=True)
    else:
        stage.rename(target)


def resumable_output_dir(out: Path, command: str) -> Path:
    """``out`` ready for a resumable ``command``: new (with a manifest), empty, or its own earlier folder."""
    out = Path(out)
    _check_target(out)
    if _is_nonempty_dir(out):
        manifest = read_manifest(out)
        if manifest is None:
            raise OutputDirError(
                f"output directory {out} is not empty and was not written by flowdet {command} (no {MANIFEST}); choose "
                "another folder"
            )
        if manifest.get("command") != command:
            raise OutputDirError(
                f"output directory {out} was written by flowdet {manifest.get('command')}, not {command}; choose "
                "another folder"
            )
        return out
    _make_parent(out)
    try:
        out.mkdir(exist_ok=True)
        write_manifest(out, command)
    except OSError as exc:
        raise OutputDirError(f"cannot write output directory {out}: {exc.strerror}") from None
    return out


def folder_name(text: str) -> str:
    """``text`` (e.g. a scenario's name) as one safe path component: letters, digits, ``._-``."""
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", text).strip("._") or "unnamed"
    return name[:80]
