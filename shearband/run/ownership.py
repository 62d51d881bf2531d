"""Which directories and files a run owns, and one writer at a time.

* The **manifest** ``.shearband-run.json``, written when a run starts (right
  after its first checkpoint, before any other file) and on every resume,
  lists what shearband writes there: its files and the number of frames of
  ``frames/``.  ``--force`` deletes only what a manifest lists, so a user's
  own files kept in a run directory survive, and a directory without a
  manifest is never emptied.
* The **lock** ``.shearband.lock`` (``fcntl.flock``, exclusive, held for the
  whole run or resume) keeps a second shearband process out of a directory
  that one is writing; the file holds the writer's pid for the message, and
  is removed when the writer is done (a finished run directory has none).
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import InputError
from ..io.atomic import atomic_write_json
from ..io.checkpoint import FILENAME as CHECKPOINT
from ..io.vtk import FRAMES_DIR, PVD_NAME

MANIFEST = ".shearband-run.json"
LOCK = ".shearband.lock"
#: The files of a run directory besides its frames.
RUN_FILES = (CHECKPOINT, "summary.json", PVD_NAME, "history.csv")


class RunLock:
    """An exclusive ``flock`` on ``directory/.shearband.lock`` (which must exist as a directory)."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.path = self.directory / LOCK
        self.fd: int | None = None

    def acquire(self) -> "RunLock":
        for _ in range(100):  # retried only if the file was replaced while we waited for it
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise InputError(f"cannot lock the output directory: {exc.strerror}",
                                     source=str(self.directory)) from None
                who = f" (pid {holder})" if holder else ""
                raise InputError(f"is being written by another shearband process{who}; "
                                 "wait for it to end or use another --out", source=str(self.directory)) from None
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except OSError:
                same = False
            if same:
                break
            os.close(fd)  # its holder removed it on release: lock the new one
        else:
            raise InputError("cannot lock the output directory (its lock file keeps changing)",
                             source=str(self.directory))
        try:  # the pid for a second writer's message (in place: replacing the file would drop the lock)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:
            pass
        self.fd = fd
        return self

    def _open(self) -> int:
        try:
            return os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise InputError(f"cannot write in the output directory: {exc.strerror}",
                             source=str(self.directory)) from None

    def release(self) -> None:
        """Remove the lock file (while still holding it) and drop the lock."""
        if self.fd is not None:
            try:
                os.unlink(self.path)
            except OSError:
                pass
            os.close(self.fd)  # closing drops the flock
            self.fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


def manifest(n_frames: int) -> dict[str, Any]:
    """What a run of ``n_frames`` frames writes in its directory."""
    return {
        "written_by": "shearband",
        "version": __version__,
        "files": [*RUN_FILES, LOCK, MANIFEST],
        "frames_dir": FRAMES_DIR,
        "frames": int(n_frames),
    }


def write_manifest(directory: Path, n_frames: int) -> None:
    """List what a run writes in ``directory`` (its files and ``n_frames`` frames)."""
    atomic_write_json(directory / MANIFEST, manifest(n_frames))


def read_manifest(directory: Path) -> dict[str, Any] | None:
    """The manifest of ``directory``, or None if it has none (or an unreadable one)."""
    try:
        data = json.loads((directory / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("written_by") != "shearband":
        return None
    return data


def is_ours(entry: Path) -> bool:
    """Whether ``entry`` (directly in a run directory) is bookkeeping: the lock, the manifest, a temp file."""
    name = entry.name
    return name in (LOCK, MANIFEST) or (name.startswith(".") and name.endswith(".tmp"))


def own_entries(directory: Path) -> list[Path]:
    """Entries of ``directory`` other than its bookkeeping (none if it is not a directory)."""
    return [p for p in directory.iterdir() if not is_ours(p)] if directory.is_dir() else []


def listed_paths(directory: Path, manifest: dict[str, Any]) -> list[Path]:
    """The existing files that ``manifest`` lists in ``directory`` (and their temp files)."""
    names = [n for n in manifest.get("files", []) if isinstance(n, str) and _plain(n)]
    paths = [directory / n for n in names if n != LOCK]
    frames_dir = manifest.get("frames_dir")
    count = manifest.get("frames")
    frames = directory / frames_dir if isinstance(frames_dir, str) and _plain(frames_dir) else None
    if frames is not None and isinstance(count, int) and frames.is_dir():
        paths += [frames / f"frame_{k:05d}.vtu" for k in range(max(0, count))]
        paths += [frames / e for e in os.listdir(frames)
                  if e.startswith(".frame_") and e.endswith((".tmp", ".tmp.vtu"))]
    paths += [directory / e for e in os.listdir(directory)
              if e.startswith(".") and e.endswith(".tmp") and any(e.startswith(f".{n}.") for n in names)]
    return [p for p in paths if p.is_symlink() or p.is_file()]


def _plain(name: str) -> bool:
    """A bare file name (no separators, no ``..``): a manifest cannot point outside its directory."""
    return bool(name) and "/" not in name and "\\" not in name and name not in (".", "..")


def remove_listed(directory: Path, manifest: dict[str, Any]) -> None:
    """Delete what ``manifest`` lists (never the lock), then ``frames/`` if it is left empty."""
    for path in listed_paths(directory, manifest):
        path.unlink(missing_ok=True)
    frames_dir = manifest.get("frames_dir")
    if isinstance(frames_dir, str) and _plain(frames_dir):
        try:
            (directory / frames_dir).rmdir()
        except OSError:
            pass  # absent, or holds files that are not the run's
