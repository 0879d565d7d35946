"""The output rule of every command that writes a folder or a file (docs/usage.md, "Where results go").

- **Staged**: the work goes into a hidden sibling ``.NAME.partial-PID-XXXXXXXX`` and is moved onto
  ``NAME`` only when complete; a failure, Ctrl-C or SIGTERM removes the stage, a ``kill -9`` leaves it
  for the next run into the same target to remove.
- **Locked**: while a command writes ``NAME`` it holds a lock on ``.NAME.lock`` beside it (a POSIX
  record lock: released by the system when the process ends, and not held by the children it forks,
  such as the render process); a second flowdet process writing the same target is refused. Under
  the lock the target is checked again just before the result is moved in, so a folder that
  appeared meanwhile is never deleted without ``overwrite``.
- **Non-empty targets** need ``overwrite``, and ``overwrite`` replaces only what flowdet wrote itself: a
  folder holds a small manifest, ``flowdet-manifest.json`` (command, version, time); a file is asked its
  writer by the command (the metadata flowdet stores in its weights and ONNX files). An overwritten
  folder is moved aside (``.NAME.old-PID-XXXXXXXX``) until the new one is in place; a ``kill -9``
  between the two moves leaves it there, and the next run into the target puts it back.
- **Never** the working directory, one of its parents, the home folder or ``/``; nothing is created
  before a command starts to write.
- **Resumable** commands (sweep, test-scenarios, train-detector) write into their own folder as they
  go: ``resumable_output_dir`` creates it with a manifest, or accepts it when its manifest names the
  same command, and refuses any other folder; they hold the target's lock (``output_lock``) meanwhile.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from functools import partial
from importlib import metadata
from pathlib import Path

from flowdet_plugin.common.atomic import new_file_mode

MANIFEST = "flowdet-manifest.json"
_STAGE_KINDS = ("partial", "old")


class OutputDirError(ValueError):
    """The output directory or file cannot be used; the message names it."""


def package_version() -> str:
    """The installed flowdet package's version, or ``unknown`` when it is not installed."""
    try:
        return metadata.version("flowdet")
    except metadata.PackageNotFoundError:
        return "unknown"


def contents(folder: Path) -> str:
    """What a command wrote into ``folder``, for its "wrote" line: the top-level names, folders with a
    trailing ``/`` (flowdet's own manifest and lock files left out)."""
    names = sorted(
        p.name + ("/" if p.is_dir() else "")
        for p in Path(folder).iterdir()
        if not p.name.startswith(".") and p.name != MANIFEST
    )
    return ", ".join(names)


def read_manifest(folder: Path) -> dict | None:
    """The manifest flowdet left in ``folder``, or None (none, or not ours)."""
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("written_by") == "flowdet" else None


def write_manifest(folder: Path, command: str) -> None:
    """Writes flowdet's manifest into ``folder``: the command, the version and the time (UTC)."""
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


def _check_replaceable(out: Path, overwrite: bool) -> None:
    """``out`` may become the new result: absent, empty, or (with ``overwrite``) a folder of flowdet's."""
    _check_target(out)
    if _is_nonempty_dir(out):
        if not overwrite:
            raise OutputDirError(f"output directory {out} is not empty; pass --overwrite to replace it")
        if read_manifest(out) is None:
            raise OutputDirError(
                f"output directory {out} was not written by flowdet (no {MANIFEST}); --overwrite replaces only "
                "flowdet's own folders"
            )


def check_output_dir(out: Path, overwrite: bool) -> None:
    """Fail early, before any work, if ``out`` cannot be (re)written under the output rule; creates nothing."""
    out = Path(out)
    _check_replaceable(out, overwrite)
    _check_parent(out)
    _refuse_in_use(out)


def check_output_files(paths: Sequence[Path], overwrite: bool, written_by_flowdet: Callable[[Path], bool]) -> None:
    """Fail early if the files ``paths`` (a result and the files that go with it) cannot be (re)written:
    an existing one needs ``overwrite``, and ``overwrite`` needs ``written_by_flowdet(paths[0])``."""
    paths = [Path(p) for p in paths]
    for path in paths:
        if path.is_dir():
            raise OutputDirError(f"output file {path} is a directory; name a file")
        if not path.exists():
            continue
        if not overwrite:
            raise OutputDirError(f"output file {path} exists; pass --overwrite to replace it")
        if not (paths[0].is_file() and written_by_flowdet(paths[0])):
            raise OutputDirError(
                f"output file {path} was not written by flowdet (no flowdet metadata in {paths[0]}); --overwrite "
                "replaces only flowdet's own files"
            )
    _check_parent(paths[0])


def refuse_reading_from(out: Path, inputs: list[Path]) -> None:
    """An ``OutputDirError`` when ``out`` is, or holds, one of the ``inputs`` a command reads: replacing
    ``out`` would delete what it is made from."""
    target = Path(out).resolve()
    for given in inputs:
        source = Path(given).resolve()
        if source == target or target in source.parents:
            raise OutputDirError(f"output directory {out} holds the input {given}; write the result somewhere else")


def _check_parent(out: Path) -> None:
    """The nearest existing folder above ``out`` is a folder this process may write in (nothing is created)."""
    parent = out.resolve().parent
    existing = next(p for p in (parent, *parent.parents) if p.exists())
    if not existing.is_dir():
        raise OutputDirError(f"cannot create output directory {out}: {existing} is not a directory")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputDirError(f"output directory {out} is not writable (no write permission on {existing})")


def _make_parent(out: Path) -> list[Path]:
    """Create the folder ``out`` goes in if needed; the folders created, deepest first."""
    parent = out.resolve().parent
    made = [p for p in (parent, *parent.parents) if not p.exists()]
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputDirError(f"cannot create output directory {out}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputDirError(f"output directory {out} is not writable (no write permission on {parent})")
    return made


def _remove_if_empty(folders: list[Path]) -> None:
    """Remove ``folders`` (deepest first) up to the first that is not empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            return


# --- the target's lock --------------------------------------------------------------------------


def _lock_path(target: Path) -> Path:
    return target.parent / f".{target.name}.lock"


def _take(fd: int, out: Path) -> None:
    """Lock ``fd`` at once, or an ``OutputDirError`` naming ``out`` and the process that holds it."""
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno not in (errno.EACCES, errno.EAGAIN):
            raise
        holder = os.pread(fd, 20, 0).decode(errors="replace").strip()
        os.close(fd)
        pid = f" (pid {holder})" if holder.isdigit() else ""
        raise OutputDirError(
            f"output {out} is in use by another flowdet process{pid}; wait for it to end or choose another --out"
        ) from None


def _is_current(fd: int, path: Path) -> bool:
    """``fd`` is still the file at ``path`` (a holder removes the lock file as it lets go)."""
    try:
        now = os.stat(path)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (now.st_dev, now.st_ino) == (held.st_dev, held.st_ino)


def _refuse_in_use(out: Path) -> None:
    """An ``OutputDirError`` when another process holds ``out``'s lock now (creates nothing). Not for a
    process that holds it itself: closing any descriptor of the file lets a POSIX lock go."""
    try:
        fd = os.open(_lock_path(out.resolve()), os.O_RDWR)
    except OSError:
        return
    _take(fd, out)
    os.close(fd)


@contextmanager
def output_lock(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock (``.NAME.lock`` beside it, removed on release); refused, naming ``out``, while
    another process holds it. The folders above ``out`` are created if needed, and removed again if left
    empty (a command that fails leaves none). Not reentrant: a process takes a target's lock once."""
    out = Path(out)
    _refuse_protected(out)
    made = _make_parent(out)
    path = _lock_path(out.resolve())
    while True:
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputDirError(f"cannot write output directory {out}: {exc.strerror}") from None
        _take(fd, out)
        if _is_current(fd, path):
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        yield
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)
        _remove_if_empty(made)


# --- stages -------------------------------------------------------------------------------------


def _stages(target: Path, kind: str) -> list[Path]:
    """The stages of ``target`` of one kind that flowdet names (``.NAME.KIND-PID-XXXXXXXX``)."""
    pattern = re.compile(rf"\.{re.escape(target.name)}\.{kind}-\d+-[0-9a-f]{{8}}")
    return sorted(p for p in target.parent.iterdir() if pattern.fullmatch(p.name) and p.is_dir())


def _remove_stage(stage: Path) -> None:
    """Remove a stage, its manifest last: a stage cut short here is still recognised as flowdet's."""
    for entry in stage.iterdir():
        if entry.name != MANIFEST:
            shutil.rmtree(entry) if entry.is_dir() and not entry.is_symlink() else entry.unlink()
    shutil.rmtree(stage)


def _reap_stages(target: Path) -> None:
    """Under ``target``'s lock every stage of it is left by a process that ended: an earlier result that an
    interrupted overwrite had moved aside goes back when nothing took its place; the rest of flowdet's
    stages (those with a manifest, or empty) are removed, any other folder is left alone."""
    for old in _stages(target, "old"):
        parked = old / target.name
        if read_manifest(parked) is not None and not target.exists():
            parked.rename(target)
    for stage in _stages(target, "old") + _stages(target, "partial"):
        if read_manifest(stage) is not None or not any(stage.iterdir()):
            _remove_stage(stage)


def _new_sibling(target: Path, kind: str, command: str) -> Path:
    """A new hidden folder beside ``target`` named after this process, with ``command``'s manifest (mode from
    the umask)."""
    while True:
        path = target.parent / f".{target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            path.mkdir()
            break
        except FileExistsError:
            continue
        except OSError as exc:
            raise OutputDirError(f"cannot write output directory {target}: {exc.strerror}") from None
    write_manifest(path, command)
    return path


@contextmanager
def _stage_beside(out: Path, check: Callable[[], None], command: str) -> Iterator[Path]:
    """Under ``out``'s lock, with ``check`` passed (before and under the lock) and stale stages reaped: a new
    stage with the manifest of ``command``, removed when the block ends (the caller moves the result out of it
    first)."""
    check()
    with output_lock(out):
        _reap_stages(out.resolve())
        check()
        stage = _new_sibling(out.resolve(), "partial", command)
        try:
            yield stage
        finally:
            if stage.exists():
                _remove_stage(stage)


def _rename(source: Path, target: Path, out: Path) -> None:
    try:
        source.rename(target)
    except OSError as exc:
        raise OutputDirError(f"cannot move the result into {out}: {exc.strerror}") from None


def _move_in(stage: Path, target: Path, out: Path) -> None:
    """``stage`` onto ``target``; an earlier ``target`` is moved aside first and removed once the new one is in."""
    if not target.exists():
        _rename(stage, target, out)
        return
    old = _new_sibling(target, "old", "overwrite")
    parked = old / target.name
    try:
        _rename(target, parked, out)
        try:
            _rename(stage, target, out)
        except BaseException:
            parked.rename(target)
            raise
    finally:
        if target.exists() or not parked.exists():  # else the earlier result stays parked for the next run
            _remove_stage(old)


@contextmanager
def staged_output_dir(out: Path, overwrite: bool = False, command: str = "flowdet") -> Iterator[Path]:
    """Yield a staging folder (with the manifest); on success it replaces ``out``, on error it is removed.

    An earlier complete ``out`` is left untouched unless the new one completes; ``out`` is checked again,
    under its lock, when the result is moved in.
    """
    out = Path(out)
    with _stage_beside(out, lambda: _check_replaceable(out, overwrite), command) as stage:
        yield stage
        _check_replaceable(out, overwrite)
        _move_in(stage, out.resolve(), out)


@contextmanager
def staged_output_files(
    paths: Sequence[Path], overwrite: bool, *, written_by_flowdet: Callable[[Path], bool], command: str
) -> Iterator[Path]:
    """Yield a staging folder to write the files ``paths`` into under their own names (``paths[0]`` the
    result, the rest the files that go with it, in the same folder); on success each is moved onto its
    path with the mode a new file gets from the umask, on error none is. See ``check_output_files``."""
    paths = [Path(p) for p in paths]
    check = partial(check_output_files, paths, overwrite, written_by_flowdet)
    with _stage_beside(paths[0], check, command) as stage:
        yield stage
        check()
        mode = new_file_mode(stage)
        for path in reversed(paths):  # the result last: it says the set is complete
            os.chmod(stage / path.name, mode)
            os.replace(stage / path.name, path)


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
