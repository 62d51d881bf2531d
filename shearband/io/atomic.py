"""Crash-safe file writes: every file is written whole or not at all.

A run may be killed at any instant, so no file is ever written in place:
every file is written to a temporary file in the same directory, flushed,
``fsync``-ed and then moved onto its target with :func:`os.replace`.  A
reader therefore sees either the old or the new content, never a mix.

Only regular files are replaced: a path that is a device, a FIFO, a socket
or a directory is refused (:class:`~shearband.errors.InputError`, naming the
path); a symbolic link is written through, atomically at its target's place;
an existing file keeps its permission bits.  An ``OSError`` of a write names
the file the user asked for (or its directory), never the temporary file.
"""
from __future__ import annotations

import contextlib
import functools
import io
import json
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any, Iterator

from ..errors import InputError

#: Temporary names: ``.NAME.XXXXXXXX.tmp`` (and ``.STEM.XXXXXXXX.tmp.EXT`` for frames).
_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{6,}\.tmp(?P<ext>\.[A-Za-z0-9]+)?$")

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a named pipe"),
    (stat.S_ISSOCK, "a socket"),
)


@functools.lru_cache(maxsize=1)
def _file_mode() -> int:
    """Permission bits of a newly created regular file under the umask."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (best effort, POSIX only)."""
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def user_path(name: str | os.PathLike[str]) -> str:
    """The path a user asked for, given a path that may be one of our temporary files."""
    path = Path(name)
    match = _TEMP_RE.match(path.name)
    if match is None:
        return str(path)
    return str(path.with_name(match["name"] + (match["ext"] or "")))


def _existing_mode(target: Path) -> int | None:
    """Permission bits of ``target`` if it is a regular file; None if it does not exist.

    Raises :class:`InputError` if ``target`` is anything else (device, pipe, ...).
    """
    try:
        info = os.stat(target)
    except FileNotFoundError:
        return None
    except OSError:
        return None  # unreadable: let the write report it
    if stat.S_ISREG(info.st_mode):
        return stat.S_IMODE(info.st_mode)
    kind = next((name for test, name in _KINDS if test(info.st_mode)), "not a regular file")
    raise InputError(f"is {kind}: shearband writes only regular files (give a file path)",
                     source=str(target))


def writable_target(path: str | os.PathLike[str]) -> Path:
    """Where a write to ``path`` goes: the final target of a symlink; refuses special files."""
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    _existing_mode(target)
    return target


def remove_temp_files(target: Path) -> None:
    """Delete temporary files that :func:`atomic_write_bytes` left for ``target``."""
    for entry in os.listdir(target.parent):
        if entry.startswith(f".{target.name}.") and entry.endswith(".tmp"):
            (target.parent / entry).unlink(missing_ok=True)


def write_and_replace(tmp: Path, data: bytes, target: Path) -> None:
    """Write ``data`` to ``tmp``, fsync it and move it onto ``target`` (a regular file or new)."""
    mode = _existing_mode(target)
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.chmod(tmp, _file_mode() if mode is None else mode)
    os.replace(tmp, target)
    _fsync_dir(target.parent)


def _named(exc: OSError, target: Path) -> OSError:
    """``exc`` naming ``target`` (or its directory, if that is what failed) instead of a temp file."""
    if not target.parent.is_dir():
        return type(exc)(exc.errno, exc.strerror or str(exc), str(target.parent))
    if exc.filename is not None and Path(user_path(exc.filename)) == target.parent:
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(target))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` (whose directory must exist) atomically."""
    target = writable_target(path)
    try:
        fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:  # cannot create a file in the directory: name the directory
        raise type(exc)(exc.errno, exc.strerror or str(exc), str(target.parent)) from None
    os.close(fd)
    try:
        write_and_replace(Path(tmp_name), data, target)
    except OSError as exc:
        Path(tmp_name).unlink(missing_ok=True)
        raise _named(exc, target) from None
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def write_at(target: Path, data: bytes, offset: int) -> None:
    """Write ``data`` into the existing file ``target`` at byte ``offset``, truncate after it, fsync."""
    with open(target, "r+b") as handle:
        handle.seek(offset)
        handle.write(data)
        handle.truncate()
        handle.flush()
        os.fsync(handle.fileno())


def durable_write_at(path: str | os.PathLike[str], data: bytes, offset: int) -> None:
    """Overwrite the tail of an existing regular file from ``offset`` with ``data``, durably.

    Not atomic: a kill in the middle leaves a torn tail.  It serves files
    that grow by a record per frame (``history.csv``, ``fields.pvd``), whose
    complete records before ``offset`` stay untouched, so a frame costs the
    same however many came before; a resume rewrites such a file whole from
    what its checkpoint counts, dropping a torn tail.
    """
    target = writable_target(path)
    try:
        write_at(target, data, offset)
    except OSError as exc:
        raise _named(exc, target) from None


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


@contextlib.contextmanager
def atomic_text_stream(path: str | os.PathLike[str]) -> Iterator[io.TextIOBase]:
    """A text file to write ``path`` piece by piece; it replaces ``path`` only when the block ends.

    For outputs too large to hold in memory (the rows are written as they
    come); on an exception the target is left as it was.
    """
    target = writable_target(path)
    mode = _existing_mode(target)
    try:
        fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise type(exc)(exc.errno, exc.strerror or str(exc), str(target.parent)) from None
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, _file_mode() if mode is None else mode)
        os.replace(tmp, target)
        _fsync_dir(target.parent)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise _named(exc, target) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``path`` atomically.

    Raises
    ------
    ValueError
        If ``obj`` holds a NaN or an infinity (JSON has no such numbers).
    """
    try:
        text = json.dumps(obj, indent=2, sort_keys=False, allow_nan=False)
    except ValueError as exc:
        raise ValueError(f"cannot write {path}: a value is NaN or infinite ({exc})") from exc
    atomic_write_text(path, text + "\n")
