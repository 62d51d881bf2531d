"""A sweep directory: what the sweep owns there, one sweep at a time, what each point does.

Like a run directory (:mod:`shearband.run.ownership`, :mod:`shearband.run.lock`),
a sweep directory has

* a **manifest** :data:`~shearband.io.layout.SWEEP_MANIFEST`, written when the
  sweep starts (before ``points.json`` and ``sweep.csv``), naming the files
  the sweep writes and its points' directories;
* a **lock** :data:`~shearband.io.layout.LOCK`, held for the whole sweep: a
  second sweep (or run) on the directory is refused at once (exit 2).

A plain ``sweep`` refuses a directory that holds anything but that
bookkeeping; ``--force`` needs the manifest (a directory shearband did not
make a sweep of is never written with ``--force``), and replaces
``sweep.csv`` and ``points.json`` and each point's directory when that point
starts; ``--resume`` continues what is there.  None of these names, nor a
point's directory, is followed if it is a symbolic link: the sweep is
refused instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from ..io.atomic import is_link
from ..io.layout import (
    CHECKPOINT,
    LOCK,
    SWEEP_DATASET,
    SWEEP_MANIFEST,
    SWEEP_POINTS,
    SWEEP_TABLE,
    CorruptFile,
    point_names,
    read_manifest,
    read_summary,
    read_sweep_points,
)
from ..run.ownership import check_directory, check_out_dir, own_entries, refuse_links, write_manifest
from .plan import SweepPlan

#: The files a sweep writes in its directory (besides its manifest, its lock and the points).
SWEEP_FILES = (SWEEP_TABLE, SWEEP_POINTS, SWEEP_DATASET)


def sweep_manifest(names: list[str]) -> dict[str, Any]:
    """What a sweep whose points live in ``names`` writes in its directory."""
    return {
        "written_by": "shearband",
        "version": __version__,
        "kind": "sweep",
        "files": [*SWEEP_FILES, LOCK, SWEEP_MANIFEST],
        "points": list(names),
    }


def write_sweep_manifest(out_dir: Path, names: list[str]) -> None:
    write_manifest(out_dir, sweep_manifest(names), SWEEP_MANIFEST)


def check_sweep_directory(out_dir: Path, force: bool, resume: bool) -> None:
    """Refuse a directory the sweep may not write, before anything is created (and again, locked)."""
    check_out_dir(out_dir)
    if not out_dir.is_dir():
        return
    refuse_links(out_dir, (*SWEEP_FILES, SWEEP_MANIFEST, LOCK))
    try:
        manifest = read_manifest(out_dir, SWEEP_MANIFEST)
    except CorruptFile as exc:
        raise InputError(
            f"{exc}: not a sweep's manifest; move it away or give another --out", source=str(out_dir)
        ) from None
    if resume or not own_entries(out_dir, SWEEP_MANIFEST, SWEEP_FILES):
        return
    if not force:
        raise InputError(
            "output directory exists and is not empty; use --force to replace the sweep or --resume to continue it",
            source=str(out_dir),
        )
    if manifest is None:
        raise InputError(
            f"was not created by shearband sweep (no {SWEEP_MANIFEST}): not replacing anything in it with --force",
            source=str(out_dir),
        )


def sweep_point_names(plan: SweepPlan, out_dir: Path, resume: bool) -> list[str]:
    """Each point's directory name: :func:`~shearband.io.layout.point_names`, or with ``resume``
    the name ``points.json`` gives the point's label (a new point: a name not taken there).

    A resume whose plan lacks a point that ``points.json`` lists (another sweep file, other
    ``--set``) is refused: it would drop that point from the sweep."""
    fresh = point_names(plan.keys, [p.values for p in plan.points])
    if not resume or not out_dir.is_dir():
        return fresh
    try:
        listed = read_sweep_points(out_dir)
    except CorruptFile as exc:
        raise InputError(
            f"{exc}: cannot tell where the points are; use --force to start the sweep over or give another --out",
            source=str(out_dir),
        ) from None
    if listed is None:
        manifest = read_manifest(out_dir, SWEEP_MANIFEST) or {}
        if manifest.get("points"):
            raise InputError(
                f"has no {SWEEP_POINTS} to find its points' directories by; use --force "
                "to start the sweep over or give another --out",
                source=str(out_dir),
            )
        return fresh
    labels = {p.label for p in plan.points}
    missing = [e.label for e in listed.points if e.label not in labels]
    if missing:  # another sweep than the one started here: it would drop their points
        started = f" (started from {listed.source})" if listed.source else ""
        raise InputError(
            f"--resume: {SWEEP_POINTS} lists {len(missing)} point{'s' if len(missing) != 1 else ''} "
            f"this sweep does not have{started}, first {missing[0]}; resume with the sweep file and "
            "--set it was started with, use --force to start over, or give another --out",
            source=str(out_dir),
        )
    by_label = {e.label: e.directory for e in listed.points}
    taken = set(by_label.values())
    names = []
    for point, name in zip(plan.points, fresh):
        if point.label in by_label:
            names.append(by_label[point.label])
            continue
        candidate, k = name, 1
        while candidate in taken or (out_dir / candidate).exists() or is_link(out_dir / candidate):
            candidate, k = f"{name}.{k}", k + 1
        taken.add(candidate)
        names.append(candidate)
    return names


def point_actions(plan: SweepPlan, out_dir: Path, names: list[str], force: bool, resume: bool) -> list[str]:
    """Per point ``"done"``, ``"resume"`` or ``"start"``; raises before anything is created.

    With ``resume``, a point whose ``summary.json`` says finished is not taken at its word: it is
    resumed like ``run --resume``, which checks its frames, ``fields.pvd`` and ``history.csv``
    against its checkpoint and has nothing to do when they are whole, and otherwise refuses
    (the point fails, naming what is missing) or continues it.  Only a point stopped for a
    reason that would stop it again is ``"done"``.
    """
    actions = []
    for point, name in zip(plan.points, names):
        directory = out_dir / name
        if is_link(directory):
            raise InputError(
                "a point's directory is a symbolic link: shearband does not follow "
                "links in a sweep directory; remove it or give another --out",
                source=str(directory),
            )
        if not resume:
            check_directory(directory, force, False)  # with --force: only a run's directory
            actions.append("start")
            continue
        summary = read_summary(directory)
        if summary is not None and summary.get("fingerprint") != point.case.fingerprint():
            raise InputError(
                f"was run with another case than sweep point {point.label}; use --force to start the sweep over",
                source=str(directory),
            )
        status = (summary or {}).get("status")
        checkpoint = (directory / CHECKPOINT).is_file() and not is_link(directory / CHECKPOINT)
        if status == "stopped" and not (summary or {}).get("resumable"):
            actions.append("done")
        elif checkpoint or status == "finished":  # a finished one without checkpoint: refused by its run
            if checkpoint:
                check_directory(directory, False, True)
            actions.append("resume")
        else:
            check_directory(directory, True, False)  # started over: only a run's directory
            actions.append("start")
    return actions
