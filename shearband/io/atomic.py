"""Crash-safe file writes: every file is written whole or not at all.

A run may be killed at any instant, so no file is ever written in place:
every file is written to a temporary file in the same directory, flushed,
``fsync``-ed and then moved onto its target with :func:`os.replace`.  A
reader therefore sees either the old or the new content, never a mix.

Only regular files are replaced: a path that is a device, a FIFO, a socket
or a directory is refused (:class:`~shearband.errors.InputError`, naming the
path); an existing file keeps its permission bits.  A file the user names
(``homogeneous --out``) that is a symbolic link is written through, at its
target's place; a file of a run directory (``follow=False``) never is: a link
there fails with ``ELOOP``, and the readers of a run's own files
(:func:`read_own_bytes`) do not follow links either.  An ``OSError`` of a
write names the file the user asked for (or its directory), never the
temporary file.

Temporary files are ``.NAME.sbPID-TOKEN.tmp`` (``.STEM.sbPID-TOKEN.tmp.EXT``
for frames): created exclusively, without following links, with a name no
user file has.  A process removes the ones it made (:func:`remove_own_temps`
at any exit), and a later one, holding the directory's lock, removes those
an earlier process left for the run's own files (:func:`remove_temp_files`);
any other file, ``.notes.tmp`` included, is left alone.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import io
import json
import os
import re
import secrets
import stat
from collections.abc import Callable, Collection, Iterator
from pathlib import Path
from typing import Any

from ..errors import InputError

#: Temporary names: ``.NAME.sbPID-TOKEN.tmp`` and ``.STEM.sbPID-TOKEN.tmp.EXT``.
_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.sb(?P<pid>\d+)-(?P<token>[0-9a-f]{12})\.tmp(?P<ext>\.[A-Za-z0-9]+)?$")
#: Temporary files this process made and has not yet moved onto their targets.
_OWN_TEMPS: set[str] = set()
#: Flags of every open of a run's own file: no link followed, not inherited.
_OWN = os.O_NOFOLLOW | os.O_CLOEXEC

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


# ----------------------------------------------------------------------------- temporary names


def temp_name(name: str, ext: str = "") -> str:
    """A fresh temporary name for a write of ``name`` (``ext`` kept last, e.g. ``".vtu"``)."""
    stem = name[: -len(ext)] if ext and name.endswith(ext) else name
    return f".{stem}.sb{os.getpid()}-{secrets.token_hex(6)}.tmp{ext}"


def temp_target(entry: str) -> str | None:
    """The file name a temporary name ``entry`` stands for (None: not a shearband temporary)."""
    match = _TEMP_RE.match(entry)
    return None if match is None else match["name"] + (match["ext"] or "")


def user_path(name: str | os.PathLike[str]) -> str:
    """The path a user asked for, given a path that may be one of our temporary files."""
    path = Path(name)
    target = temp_target(path.name)
    return str(path) if target is None else str(path.with_name(target))


def make_temp(target: Path) -> tuple[int, Path]:
    """Create a temporary file for ``target`` in its directory: ``(fd, path)``, exclusively, no link."""
    ext = ".vtu" if target.suffix == ".vtu" else ""
    for _ in range(100):
        tmp = target.parent / temp_name(target.name, ext)
        _OWN_TEMPS.add(str(tmp))  # (named before it exists: a signal after os.open still removes it)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _OWN, 0o600)
        except FileExistsError:
            _OWN_TEMPS.discard(str(tmp))
            continue
        except OSError as exc:  # cannot create a file in the directory: name the directory
            _OWN_TEMPS.discard(str(tmp))
            raise type(exc)(exc.errno, exc.strerror or str(exc), str(target.parent)) from None
        return fd, tmp
    raise FileExistsError(errno.EEXIST, "no free temporary name", str(target.parent))


def drop_temp(tmp: Path) -> None:
    """Remove the temporary file ``tmp`` this process made (if it is still there)."""
    _OWN_TEMPS.discard(str(tmp))
    with contextlib.suppress(OSError):
        os.unlink(tmp)


@contextlib.contextmanager
def dropped_on_failure(tmp: Path, target: Path) -> Iterator[None]:
    """Remove the temporary file ``tmp`` if the block fails; an ``OSError`` is re-raised naming
    ``target`` (a write error may carry no file name, or the temporary one)."""
    try:
        yield
    except OSError as exc:
        drop_temp(tmp)
        raise named(exc, target) from None
    except BaseException:
        drop_temp(tmp)
        raise


def remove_own_temps() -> None:
    """Remove every temporary file this process made and did not move (at exit, on a signal)."""
    for name in list(_OWN_TEMPS):
        drop_temp(Path(name))


def remove_temp_files(directory: Path, names: Collection[str] | Callable[[str], bool]) -> None:
    """Delete the temporary files that earlier processes left in ``directory`` for ``names``.

    ``names``: the file names (or a test of a file name) whose temporary files
    go.  Only shearband's temporary names of those files, and only regular
    files (never a link, never a user's ``.notes.tmp``); call it holding the lock.
    """
    wanted = names if callable(names) else set(names).__contains__
    for entry in os.listdir(directory):
        path = directory / entry
        target = temp_target(entry)
        if target is not None and wanted(target) and str(path) not in _OWN_TEMPS and _is_regular(path):
            with contextlib.suppress(OSError):
                os.unlink(path)


def _is_regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


# ----------------------------------------------------------------------------- targets


def _refuse_kind(mode: int, target: Path) -> None:
    kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
    raise InputError(f"is {kind}: shearband writes only regular files (give a file path)", source=str(target))


def _existing_mode(target: Path, follow: bool = True) -> int | None:
    """Permission bits of ``target`` if it is a regular file; None if it does not exist.

    Raises :class:`InputError` if ``target`` is anything else (device, pipe,
    ...), ``OSError`` ``ELOOP`` if it is a link and ``follow`` is false.
    """
    try:
        info = os.stat(target) if follow else os.lstat(target)
    except FileNotFoundError:
        return None
    except OSError:
        return None  # unreadable: let the write report it
    if stat.S_ISLNK(info.st_mode):
        raise OSError(
            errno.ELOOP, "is a symbolic link (shearband does not follow links in a run directory)", str(target)
        )
    if stat.S_ISREG(info.st_mode):
        return stat.S_IMODE(info.st_mode)
    _refuse_kind(info.st_mode, target)
    return None


def writable_target(path: str | os.PathLike[str], follow: bool = True) -> Path:
    """Where a write to ``path`` goes: the final target of a symlink (if ``follow``); refuses special files."""
    target = Path(path)
    if follow and target.is_symlink():
        target = Path(os.path.realpath(target))
    _existing_mode(target, follow)
    return target


def write_and_replace(tmp: Path, data: bytes, target: Path) -> None:
    """Write ``data`` to ``tmp``, fsync it and move it onto ``target`` (a regular file or new).

    ``target`` is never followed: :func:`os.replace` replaces a name, and a
    link there is refused before.
    """
    mode = _existing_mode(target, follow=False)
    fd = os.open(tmp, os.O_WRONLY | os.O_TRUNC | _OWN)
    with os.fdopen(fd, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    _install(tmp, target, mode)


def _install(tmp: Path, target: Path, mode: int | None) -> None:
    """Move the written and fsynced ``tmp`` onto ``target`` with ``target``'s old mode (or the
    default one), forget it as a temporary, and fsync the directory."""
    os.chmod(tmp, _file_mode() if mode is None else mode)
    os.replace(tmp, target)
    _OWN_TEMPS.discard(str(tmp))
    _fsync_dir(target.parent)


def named(exc: OSError, target: Path) -> OSError:
    """``exc`` naming ``target`` (or its directory, if that is what failed) instead of a temp file."""
    if not target.parent.is_dir():
        return type(exc)(exc.errno, exc.strerror or str(exc), str(target.parent))
    if exc.filename is not None and Path(user_path(exc.filename)) == target.parent:
        return exc
    return type(exc)(exc.errno, exc.strerror or str(exc), str(target))


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, follow: bool = True) -> None:
    """Write ``data`` to ``path`` (whose directory must exist) atomically.

    ``follow=False`` for the files of a run directory: a link there is refused (``ELOOP``).
    """
    target = writable_target(path, follow)
    fd, tmp = make_temp(target)
    os.close(fd)
    with dropped_on_failure(tmp, target):
        write_and_replace(tmp, data, target)


def write_at(target: Path, data: bytes, offset: int) -> None:
    """Write ``data`` into the existing regular file ``target`` at byte ``offset``, truncate after it, fsync.

    ``target`` is opened without following a link.  A write that fails (a
    full disk, the file size limit) puts back the bytes that were there from
    ``offset`` on, so the file is as it was (an ``OSError`` is raised).
    """
    fd = os.open(target, os.O_RDWR | _OWN)
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise OSError(errno.EINVAL, "is not a regular file", str(target))
        old = os.pread(fd, max(info.st_size - offset, 0), offset) if info.st_size > offset else b""
        try:
            write_all(fd, data, offset)
            os.ftruncate(fd, offset + len(data))
            os.fsync(fd)
        except OSError:
            with contextlib.suppress(OSError):  # (the old tail is no longer than what it held)
                write_all(fd, old, offset)
                os.ftruncate(fd, offset + len(old))
                os.fsync(fd)
            raise
    finally:
        os.close(fd)


def write_all(fd: int, data: bytes, offset: int) -> None:
    """Write all of ``data`` at ``offset`` of ``fd`` (a short write goes on until it fails)."""
    view, position = memoryview(data), offset
    while view:
        written = os.pwrite(fd, view, position)
        if written <= 0:
            raise OSError(errno.EIO, "wrote no byte")
        position += written
        view = view[written:]


def durable_write_at(path: str | os.PathLike[str], data: bytes, offset: int, *, follow: bool = True) -> None:
    """Overwrite the tail of an existing regular file from ``offset`` with ``data``, durably.

    Not atomic: a kill in the middle leaves a torn tail (a failed write does
    not: :func:`write_at` puts the old tail back).  It serves files that grow
    by a record per frame (``history.csv``, ``fields.pvd``), whose complete
    records before ``offset`` stay untouched, so a frame costs the same
    however many came before; a resume rewrites such a file whole from what
    its checkpoint counts, dropping a torn tail.
    """
    target = writable_target(path, follow)
    try:
        write_at(target, data, offset)
    except OSError as exc:
        raise named(exc, target) from None


def atomic_write_text(path: str | os.PathLike[str], text: str, *, follow: bool = True) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"), follow=follow)


@contextlib.contextmanager
def atomic_text_stream(path: str | os.PathLike[str]) -> Iterator[io.TextIOBase]:
    """A text file to write ``path`` piece by piece; it replaces ``path`` only when the block ends.

    For outputs too large to hold in memory (the rows are written as they
    come); on an exception the target is left as it was.
    """
    target = writable_target(path)
    mode = _existing_mode(target)
    fd, tmp = make_temp(target)
    with dropped_on_failure(tmp, target):
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        _install(tmp, target, mode)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, follow: bool = True) -> None:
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
    atomic_write_text(path, text + "\n", follow=follow)


# ----------------------------------------------------------------------------- a run's own files


def open_own(path: str | os.PathLike[str], flags: int = os.O_RDONLY, mode: int = 0o644) -> int:
    """Open a file of a run directory without following a link; ``OSError`` unless a regular file.

    A link fails with ``ELOOP``, anything but a regular file with ``EINVAL``
    (a named pipe is opened without blocking, then refused).
    """
    fd = os.open(path, flags | _OWN | os.O_NONBLOCK, mode)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, "is not a regular file", str(path))
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_own_bytes(path: str | os.PathLike[str]) -> bytes:
    """The content of a run's own file, read without following a link (see :func:`open_own`)."""
    try:
        fd = open_own(path)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(
                errno.ELOOP, "is a symbolic link (shearband does not follow links in a run directory)", str(path)
            ) from None
        raise
    with os.fdopen(fd, "rb") as handle:
        return handle.read()


def read_own_text(path: str | os.PathLike[str]) -> str:
    """:func:`read_own_bytes` decoded as UTF-8."""
    return read_own_bytes(path).decode("utf-8")


def is_link(path: Path) -> bool:
    """Whether ``path`` is a symbolic link (without following it; False if it does not exist)."""
    try:
        return stat.S_ISLNK(os.lstat(path).st_mode)
    except OSError:
        return False
