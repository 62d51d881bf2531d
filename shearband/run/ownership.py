"""Which directories and files a run owns.

* The **manifest** ``.shearband-run.json``, written when a run starts (right
  after its first checkpoint, before any other file) and on every resume,
  lists what shearband writes there: its files and the number of frames of
  ``frames/``, and the ``--set`` overrides the run was started with (so that
  ``--resume`` needs only the case file: :func:`resume_overrides`).
  ``--force`` deletes only what a manifest lists (and only the frames on
  disk it counts), so a user's own files kept in a run directory
  survive, and a directory without a manifest (or with a corrupt one) is
  never emptied.
* The **lock** ``.shearband.lock`` keeps a second shearband process out of a
  directory that one is writing (:class:`~shearband.run.lock.RunLock`).
* **No links**: none of these names, nor a run's files or ``frames/``, is
  followed if it is a symbolic link: the directory is refused instead
  (:func:`check_directory`), and every open of them uses ``O_NOFOLLOW``.

:func:`write_manifest`, :func:`own_entries` and :func:`refuse_links` (as
:class:`~shearband.run.lock.RunLock`) take the names as arguments, so that a
sweep directory (its manifest :data:`~shearband.io.layout.SWEEP_MANIFEST`) is
kept the same way.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from ..io.atomic import atomic_write_json, is_link, remove_temp_files, temp_target
from ..io.layout import (
    CHECKPOINT,
    FRAMES_DIR,
    LOCK,
    MANIFEST,
    RUN_FILES,
    SWEEP_MANIFEST,
    CorruptFile,
    frame_index,
    read_manifest,
)
from .lock import NO_LINKS, is_lock, lock_holder


def run_manifest(n_frames: int, overrides: Sequence[str] = ()) -> dict[str, Any]:
    """What a run of ``n_frames`` frames writes in its directory, and the ``--set`` overrides
    (``section.key=VALUE`` texts) of its case."""
    return {
        "written_by": "shearband",
        "version": __version__,
        "files": [*RUN_FILES, LOCK, MANIFEST],
        "frames_dir": FRAMES_DIR,
        "frames": int(n_frames),
        "overrides": [str(text) for text in overrides],
    }


def resume_overrides(directory: Path, given: Sequence[str]) -> list[str]:
    """The overrides a resume of ``directory`` applies to its case file: those the run was
    started with (its manifest's), each replaced by a ``given`` one of the same key, then the
    other ``given`` ones.  So a resume needs no ``--set``; one that differs from the start's
    changes the case, which the resume then refuses (its fingerprint differs from the
    checkpoint's).  A manifest without overrides (or none) gives ``given`` unchanged.
    """
    try:
        manifest = read_manifest(directory)
    except CorruptFile:
        manifest = None
    recorded = (manifest or {}).get("overrides")
    if not isinstance(recorded, list) or not all(isinstance(t, str) for t in recorded):
        return list(given)
    merged: dict[str, str] = {}
    for text in (*recorded, *given):
        merged[_override_key(text)] = text  # (a later text of the same key replaces the earlier)
    return list(merged.values())


def _override_key(text: str) -> str:
    """The ``section.key`` an override text sets (the text itself if it names none)."""
    left, sep, _ = text.partition("=")
    section, dot, key = left.strip().partition(".")
    return f"{section.strip()}.{key.strip()}" if sep and dot else text


def refuse_sweep_point(out_dir: Path) -> None:
    """Refuse a run into a point's directory of a sweep that is running (it holds the sweep
    directory's lock): the sweep gathers what its points wrote there."""
    out = Path(os.path.realpath(out_dir))  # (through a link too)
    try:
        manifest = read_manifest(out.parent, SWEEP_MANIFEST)
    except CorruptFile:
        return
    points = (manifest or {}).get("points")
    if not isinstance(points, list) or out.name not in points:
        return
    held, pid = lock_holder(out.parent)
    if held:
        who = f" (pid {pid})" if pid else ""
        raise InputError(
            f"is a point of the sweep in {out.parent}, which is running{who}: its points are the "
            "sweep's while it runs; wait for it to end or give another --out",
            source=str(out_dir),
        )


def write_manifest(directory: Path, content: dict[str, Any], name: str = MANIFEST) -> None:
    """Write the manifest ``name`` of ``directory`` atomically, never through a link."""
    atomic_write_json(directory / name, content, follow=False)


def _regular(path: Path) -> bool:
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def is_ours(entry: Path, manifest_name: str = MANIFEST, files: Iterable[str] = RUN_FILES) -> bool:
    """Whether ``entry`` (directly in a run directory) is bookkeeping: our lock, our manifest,
    or a shearband temporary file of one of ``files`` (regular files only, never a link)."""
    name = entry.name
    if not _regular(entry):
        return False
    if name == LOCK:
        return is_lock(entry)
    if name == manifest_name:
        try:
            return read_manifest(entry.parent, name) is not None
        except CorruptFile:
            return False
    return temp_target(name) in {*files, manifest_name}


def own_entries(directory: Path, manifest_name: str = MANIFEST, files: Iterable[str] = RUN_FILES) -> list[Path]:
    """Entries of ``directory`` other than its bookkeeping (none if it is not a directory)."""
    if not directory.is_dir():
        return []
    files = tuple(files)
    return [p for p in directory.iterdir() if not is_ours(p, manifest_name, files)]


def refuse_links(directory: Path, names: Iterable[str]) -> None:
    """:class:`InputError` (one line) if one of ``names`` in ``directory`` is a symbolic link."""
    for name in names:
        if is_link(directory / name):
            raise InputError(f"{name} is a symbolic link: {NO_LINKS}", source=str(directory))


def refuse_odd_kinds(directory: Path, files: Iterable[str], folders: Iterable[str] = ()) -> None:
    """:class:`InputError` (one line) if one of ``files`` in ``directory`` is there but not a regular
    file (a directory, a named pipe, ...), or one of ``folders`` is there but not a directory:
    what the tool writes there could not be written, so nothing is started or deleted."""
    for name in files:
        kind = _kind(directory / name)
        if kind not in (None, "file"):
            raise InputError(
                f"{name} is {kind}, where shearband writes a file of its own; move it away or give another --out",
                source=str(directory),
            )
    for name in folders:
        kind = _kind(directory / name)
        if kind not in (None, "a directory"):
            raise InputError(
                f"{name} is {'a file' if kind == 'file' else kind}, where shearband "
                "writes a directory of its own; move it away or give another --out",
                source=str(directory),
            )


def _kind(path: Path) -> str | None:
    """What ``path`` is, not following a link: None (absent), ``"file"``, ``"a directory"``, ..."""
    try:
        mode = os.lstat(path).st_mode
    except OSError:
        return None
    for test, name in (
        (stat.S_ISREG, "file"),
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISLNK, "a symbolic link"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def listed_paths(directory: Path, manifest: dict[str, Any]) -> list[Path]:
    """The existing files that ``manifest`` lists in ``directory``.

    Its frames are those on disk with an index below the count it gives (so
    a bogus count costs nothing); a ``frames/`` that is a link is not entered.
    """
    names = [n for n in manifest.get("files", []) if isinstance(n, str) and _plain(n)]
    paths = [directory / n for n in names if n != LOCK]
    frames_dir = manifest.get("frames_dir")
    count = manifest.get("frames")
    frames = directory / frames_dir if isinstance(frames_dir, str) and _plain(frames_dir) else None
    if frames is not None and isinstance(count, int) and frames.is_dir() and not is_link(frames):
        for entry in os.listdir(frames):
            index = frame_index(entry)
            if index is not None and index < count:
                paths.append(frames / entry)
    return [p for p in paths if p.is_symlink() or p.is_file()]


def _plain(name: str) -> bool:
    """A bare file name (no separators, no ``..``): a manifest cannot point outside its directory."""
    return bool(name) and "/" not in name and "\\" not in name and name not in (".", "..")


def remove_listed(directory: Path, manifest: dict[str, Any]) -> None:
    """Delete what ``manifest`` lists (never the lock) and shearband's temporary files of it,
    then ``frames/`` if it is left empty.  A link is removed, never followed."""
    for path in listed_paths(directory, manifest):
        path.unlink(missing_ok=True)
    names = [n for n in manifest.get("files", []) if isinstance(n, str) and _plain(n)]
    remove_temp_files(directory, names)
    frames_dir = manifest.get("frames_dir")
    if isinstance(frames_dir, str) and _plain(frames_dir) and not is_link(directory / frames_dir):
        frames = directory / frames_dir
        if frames.is_dir():
            remove_temp_files(frames, lambda name: frame_index(name) is not None)
        try:
            frames.rmdir()
        except OSError:
            pass  # absent, or holds files that are not the run's


# ----------------------------------------------------------------------------- the output directory


def _name_max(path: Path) -> int:
    """The longest file name the file system of ``path`` (or its nearest existing parent) takes."""
    for parent in (path, *path.parents):
        try:
            return os.pathconf(parent, "PC_NAME_MAX")
        except (OSError, ValueError):
            continue
    return 255


def current_directory() -> Path | None:
    """The current directory, or None if it no longer exists (deleted while the process was in it)."""
    try:
        return Path.cwd()
    except FileNotFoundError:
        return None


def check_out_path(out_dir: Path) -> None:
    """Refuse an output path the file system cannot hold (a name too long, or relative to a current
    directory that was deleted), before anything runs."""
    if not out_dir.is_absolute() and current_directory() is None:
        raise InputError(
            "is relative to the current directory, which no longer exists (deleted while this "
            "shell was in it); cd to an existing directory or give --out as an absolute path",
            source=str(out_dir),
        )
    limit = _name_max(out_dir.absolute())
    for part in out_dir.parts:
        if len(os.fsencode(part)) > limit:
            raise InputError(
                f"the path component {part[:24]!r}... is longer than the {limit} bytes a file name may have",
                source="--out",
            )


def _holds_cwd(directory: Path) -> bool:
    """Whether ``directory`` is the current directory or one above it (a current directory that
    was deleted is inside no directory: no)."""
    cwd = current_directory()
    if cwd is None and directory.is_absolute():
        return False
    try:
        here, there = Path.cwd().resolve(), directory.resolve()
    except OSError:
        return True  # cannot tell: assume the worst
    return here == there or there in here.parents


def check_out_dir(out_dir: Path) -> None:
    """Refuse an ``--out`` that cannot be a directory of shearband's: a bad path, a dangling
    link, something that is not a directory (for runs and sweeps alike)."""
    check_out_path(out_dir)
    if is_link(out_dir) and not out_dir.exists():
        raise InputError(
            f"is a symbolic link to {os.readlink(out_dir)!r}, which does not exist; "
            "create its target or give another --out",
            source=str(out_dir),
        )
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a directory", source=str(out_dir))


def check_directory(out_dir: Path, force: bool, resume: bool) -> None:
    """Refuse what cannot be done in ``out_dir``, before anything is created or locked."""
    check_out_dir(out_dir)
    if out_dir.is_dir():
        refuse_links(out_dir, (*RUN_FILES, MANIFEST, LOCK, FRAMES_DIR))
        refuse_odd_kinds(out_dir, (*RUN_FILES, MANIFEST, LOCK), (FRAMES_DIR,))
    if resume:
        if not _regular(out_dir / CHECKPOINT):
            raise InputError("no checkpoint to resume from (run without --resume first)", source=str(out_dir))
        return
    if not out_dir.exists() or not own_entries(out_dir):
        return
    if not force:
        raise InputError(
            "output directory exists and is not empty; use --force to replace it or --resume to continue it",
            source=str(out_dir),
        )
    if _holds_cwd(out_dir):
        raise InputError(
            "is the current directory or holds it: --force does not delete there; give a run directory below it",
            source=str(out_dir),
        )
    try:
        listed = read_manifest(out_dir)
    except CorruptFile as exc:
        raise InputError(f"{exc}; not deleting anything in it with --force") from None
    if listed is None:
        raise InputError(
            f"was not created by shearband run (no {MANIFEST}): not deleting anything in it with --force",
            source=str(out_dir),
        )


def prepare_directory(out_dir: Path, force: bool, resume: bool, frames: int | None = None) -> None:
    """With the lock held: check again, and with ``force`` delete the previous run's files.

    ``frames``: how many frames the new run writes.  A frame file it would
    write over that the previous run's manifest does not count (a user's
    ``frames/frame_00009.vtu`` past a 3-frame run) is refused before anything
    is deleted (:class:`~shearband.errors.InputError`).
    """
    check_directory(out_dir, force, resume)
    if resume or not own_entries(out_dir):
        return
    listed = read_manifest(out_dir)
    assert listed is not None  # check_directory refused the rest
    if frames is not None:
        _refuse_foreign_frames(out_dir, listed, frames)
    remove_listed(out_dir, listed)


def _refuse_foreign_frames(out_dir: Path, manifest: dict[str, Any], frames: int) -> None:
    """:class:`InputError` if ``frames/`` holds a frame file below ``frames`` that ``manifest`` does not list."""
    directory = out_dir / FRAMES_DIR
    if not directory.is_dir() or is_link(directory):
        return
    ours = {p.name for p in listed_paths(out_dir, manifest) if p.parent == directory}
    for entry in sorted(os.listdir(directory)):
        index = frame_index(entry)
        if index is not None and index < frames and entry not in ours:
            raise InputError(
                f"{FRAMES_DIR}/{entry} was not written by the run there, and this run would "
                "write over it; move it away or give another --out",
                source=str(out_dir),
            )


def remove_if_bare(out_dir: Path) -> None:
    """Remove a directory this process created if it was left empty (a start that failed)."""
    try:
        out_dir.rmdir()  # only succeeds when empty
    except OSError:
        pass
