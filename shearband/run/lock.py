"""One writer at a time: the lock of a run (or sweep) directory.

The lock ``.shearband.lock`` (``fcntl.flock``, exclusive, held for the
whole run or resume) keeps a second shearband process out of a directory
that one is writing; the file holds the writer's pid for the message, and
is removed when the writer is done (a finished run directory has none).
It is never opened through a symbolic link (``O_NOFOLLOW``).  :class:`RunLock`
takes the file's name as an argument, so that a sweep directory is locked
the same way.
"""

from __future__ import annotations

import errno
import fcntl
import os
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.atomic import open_own
from ..io.layout import LOCK

#: What a link in a run directory is told.
NO_LINKS = "shearband does not follow links in a run directory; remove it or give another --out"


class RunLock:
    """An exclusive ``flock`` on ``directory/name`` (``directory`` must exist), never through a link."""

    def __init__(self, directory: Path, name: str = LOCK):
        self.directory = Path(directory)
        self.path = self.directory / name
        self.fd: int | None = None

    def acquire(self) -> RunLock:
        for _ in range(100):  # retried only if the file was replaced while we waited for it
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise InputError(
                        f"cannot lock the output directory: {exc.strerror}", source=str(self.directory)
                    ) from None
                who = f" (pid {holder})" if holder else ""
                raise InputError(
                    f"is being written by another shearband process{who}; wait for it to end or use another --out",
                    source=str(self.directory),
                ) from None
            try:
                same = os.lstat(self.path).st_ino == os.fstat(fd).st_ino
            except OSError:
                same = False
            if same:
                break
            os.close(fd)  # its holder removed it on release: lock the new one
        else:
            raise InputError(
                "cannot lock the output directory (its lock file keeps changing)", source=str(self.directory)
            )
        if not _holds_a_pid_or_nothing(fd):
            os.close(fd)
            raise InputError(
                f"{self.path.name} holds something that is not a shearband lock; move it away or give another --out",
                source=str(self.directory),
            )
        try:  # the pid for a second writer's message (in place: replacing the file would drop the lock)
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:
            pass
        self.fd = fd
        return self

    def _open(self) -> int:
        try:
            return open_own(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise InputError(
                    f"{self.path.name} is a symbolic link: {NO_LINKS}", source=str(self.directory)
                ) from None
            raise InputError(
                f"cannot write in the output directory: {exc.strerror}", source=str(self.directory)
            ) from None

    def release(self) -> None:
        """Remove the lock file (while still holding it) and drop the lock."""
        if self.fd is not None:
            try:
                if os.lstat(self.path).st_ino == os.fstat(self.fd).st_ino:
                    os.unlink(self.path)
            except OSError:
                pass
            os.close(self.fd)  # closing drops the flock
            self.fd = None

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()


def lock_holder(directory: Path, name: str = LOCK) -> tuple[bool, int | None]:
    """Whether another open file holds the lock ``directory/name``, and the pid its file gives.

    A lock file that is absent (its writer removed it) or not ours is not held; one left by a
    killed writer is found free.  The probe takes a shared lock for an instant, never waits.
    """
    try:
        fd = open_own(directory / name)
    except OSError:
        return False, None
    try:
        if not _holds_a_pid_or_nothing(fd):
            return False, None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                return True, _read_pid(fd)
            return False, None
        return False, None
    finally:
        os.close(fd)  # (drops the shared lock, if taken)


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except OSError:
        return None


def _holds_a_pid_or_nothing(fd: int) -> bool:
    """Whether a lock file is empty or holds a pid (what only a lock of ours holds)."""
    try:
        text = os.pread(fd, 64, 0)
    except OSError:
        return False
    return len(text) < 64 and (not text.strip() or text.strip().isdigit())


def is_lock(path: Path) -> bool:
    """Whether ``path`` is a lock file of shearband's: a file of our own holding a pid or nothing."""
    try:
        fd = open_own(path)
    except OSError:
        return False
    try:
        return _holds_a_pid_or_nothing(fd)
    finally:
        os.close(fd)
