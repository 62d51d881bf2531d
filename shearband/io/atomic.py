"""Crash-safe file writes: every file is written whole or not at all.

A run may be killed at any instant, so no file is ever written in place:
every file is written to a temporary file in the same directory, flushed,
``fsync``-ed and then moved onto its target with :func:`os.replace`.  A
reader therefore sees either the old or the new content, never a mix.
"""
from __future__ import annotations

import contextlib
import functools
import json
import os
import tempfile
from pathlib import Path
from typing import Any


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


def remove_temp_files(target: Path) -> None:
    """Delete temporary files that :func:`atomic_write_bytes` left for ``target``."""
    for entry in os.listdir(target.parent):
        if entry.startswith(f".{target.name}.") and entry.endswith(".tmp"):
            (target.parent / entry).unlink(missing_ok=True)


def write_and_replace(tmp: Path, data: bytes, target: Path) -> None:
    """Write ``data`` to ``tmp``, fsync it and move it onto ``target``."""
    with open(tmp, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.chmod(tmp, _file_mode())
    os.replace(tmp, target)
    _fsync_dir(target.parent)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` (whose directory must exist) atomically."""
    target = Path(path)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write_and_replace(Path(tmp_name), data, target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"))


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
