"""Every name in a run directory and a sweep directory, written once.

A run directory (``shearband run CASE --out DIR``): the run itself ::

    DIR/fields.nc               every frame's fields and scalars in one netCDF file (docs/data.md)
    DIR/checkpoint.npz          the state to resume from
    DIR/summary.json            how the run ended
    DIR/.shearband-run.json     the manifest: what the run owns here
    DIR/.shearband.lock         held while a process writes DIR

and the exports written from ``fields.nc`` (:mod:`shearband.io.record`)::

    DIR/history.csv             one row per frame
    DIR/fields.pvd              the ParaView collection (one entry per complete frame)
    DIR/frames/frame_NNNNN.vtu  one frame's fields
    DIR/kymograph.vtr           the fields over (strain, y), written when the run ends

A sweep directory (``shearband sweep SWEEP --out DIR``)::

    DIR/sweep.csv               one row per point and extract strain
    DIR/sweep.nc                observables and profiles, the swept keys as dimensions (docs/data.md)
    DIR/points.json             the points: directory name -> label, values, overrides
    DIR/.shearband-sweep.json   the sweep's manifest
    DIR/.shearband.lock         held while a process writes DIR
    DIR/p003_q-1e-3_tapping-off/  one run directory per point (:func:`point_names`)

A point's directory is found through ``points.json`` alone
(:func:`read_sweep_points`), never by parsing or rebuilding its name.

Every other module takes these names from here, never as literals, and
reads these files with the readers here (``history.csv``:
:func:`shearband.io.history.read_history`).  The readers open a run's files
without following links (:func:`shearband.io.atomic.read_own_bytes`).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .atomic import read_own_text

#: The ParaView collection of a run.
PVD = "fields.pvd"
#: The folder of a run's frames.
FRAMES_DIR = "frames"
#: A run's history table.
HISTORY = "history.csv"
#: A run's netCDF dataset (fields and per-frame scalars over strain).
FIELDS_NC = "fields.nc"
#: A run's checkpoint.
CHECKPOINT = "checkpoint.npz"
#: A run's summary.
SUMMARY = "summary.json"
#: A run's kymograph: its fields over (strain, y), written when it ends.
KYMOGRAPH = "kymograph.vtr"
#: A run's manifest (what it owns).
MANIFEST = ".shearband-run.json"
#: A run directory's lock.
LOCK = ".shearband.lock"

#: A sweep's table.
SWEEP_TABLE = "sweep.csv"
#: A sweep's netCDF dataset (written when a sweep invocation ends).
SWEEP_DATASET = "sweep.nc"
#: A sweep's list of points.
SWEEP_POINTS = "points.json"
#: A sweep directory's manifest (what the sweep owns); its lock is :data:`LOCK`.
SWEEP_MANIFEST = ".shearband-sweep.json"

#: The files of a run directory that a run writes (besides its frames, manifest and lock).
RUN_FILES = (CHECKPOINT, SUMMARY, PVD, HISTORY, FIELDS_NC, KYMOGRAPH)


#: Frame file names: ``frame_NNNNN.vtu`` (five digits or more).
_FRAME_RE = re.compile(r"^frame_(\d{5,})\.vtu$")


def frame_name(index: int) -> str:
    """The file name of frame ``index`` inside :data:`FRAMES_DIR`."""
    return f"frame_{index:05d}.vtu"


def frame_index(name: str) -> int | None:
    """The index of the frame file ``name`` (None: not a frame file name)."""
    match = _FRAME_RE.match(name)
    return None if match is None or frame_name(int(match[1])) != name else int(match[1])


def frame_entry(index: int) -> str:
    """Frame ``index`` as the ``.pvd`` lists it (relative to the run directory)."""
    return f"{FRAMES_DIR}/{frame_name(index)}"


def frame_path(run_dir: Path, index: int) -> Path:
    """The path of frame ``index`` in ``run_dir``."""
    return Path(run_dir) / FRAMES_DIR / frame_name(index)


class CorruptFile(ValueError):
    """A file of a run or sweep directory is there but not readable as what it should be."""


def read_json(path: Path) -> Any:
    """The JSON in ``path`` (not followed if a link); None if absent, :class:`CorruptFile` if unreadable."""
    try:
        text = read_own_text(path)
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise CorruptFile(f"{path} is not readable ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise CorruptFile(f"{path} is corrupt (not valid JSON: {exc})") from None


def read_summary(run_dir: Path) -> dict[str, Any] | None:
    """``summary.json`` of ``run_dir``: None if it is absent or not a readable JSON object."""
    try:
        data = read_json(Path(run_dir) / SUMMARY)
    except CorruptFile:
        return None
    return data if isinstance(data, dict) else None


def read_manifest(directory: Path, name: str = MANIFEST) -> dict[str, Any] | None:
    """The manifest ``name`` of ``directory`` (a run's by default): None if it has none.

    Raises :class:`CorruptFile` if the file is there but unreadable, not a
    JSON object, a link, or not written by shearband.
    """
    path = Path(directory) / name
    data = read_json(path)
    if data is None and not path.exists() and not path.is_symlink():
        return None
    if not isinstance(data, dict):
        raise CorruptFile(f"{path} is corrupt (not a JSON object)")
    if data.get("written_by") != "shearband":
        raise CorruptFile(f"{path} was not written by shearband")
    return data


# ----------------------------------------------------------------------------- sweep points

#: What a point's directory name is made of: safe in shells and on every common file system.
POINT_NAME_RE = re.compile(r"^p[0-9]+(_[A-Za-z0-9.-]+)*$")
#: A name with the values in it longer than this: every point of the sweep is ``pNNN`` alone.
POINT_NAME_MAX = 72
#: Digits of the point's index in its name, at least (``p000``).
POINT_INDEX_DIGITS = 3
_UNSAFE = re.compile(r"[^A-Za-z0-9.-]+")


def point_value_text(value: Any) -> str:
    """A swept value as a directory name spells it: ``1e-3``, ``0.023544``, ``20``, ``off``.

    A float below 1e-2 or from 1e4 up is written ``<mantissa>e<exponent>`` (12 significant
    digits at most), others as ``%.12g``; text keeps ``[A-Za-z0-9.-]`` (other runs become ``-``;
    none at either end, where some file systems drop a dot).
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if value != 0.0 and math.isfinite(value) and not 1e-2 <= abs(value) < 1e4:
            mantissa, _, exponent = f"{value:.11e}".partition("e")
            if "." in mantissa:
                mantissa = mantissa.rstrip("0").rstrip(".")
            return f"{mantissa}e{int(exponent)}"
        return f"{value:.12g}"
    return _UNSAFE.sub("-", str(value)).strip("-.") or "-"


def point_key_texts(keys: Sequence[str]) -> dict[str, str]:
    """Each swept key as a directory name spells it: its last part (``q``), a ``preset`` by its
    section (``tapping``); keys that would then read alike keep their dotted name."""
    short = {key: key.split(".")[0] if key.endswith(".preset") else key.rsplit(".", 1)[-1] for key in keys}
    spelled = list(short.values())
    return {key: (text if spelled.count(text) == 1 else _UNSAFE.sub("-", key)) for key, text in short.items()}


def point_names(keys: Sequence[str], values: Sequence[Mapping[str, Any]]) -> list[str]:
    """One directory name per point, ``p003_q-1e-3_tapping-off``: ``p`` and the index (zero-padded
    to one width, so that names sort as the points), then ``_key-value`` per swept key.

    Deterministic, distinct (by the index) and made of ``[A-Za-z0-9_.-]``; if any name would
    be longer than :data:`POINT_NAME_MAX`, every point is named ``pNNN`` alone.
    """
    width = max(POINT_INDEX_DIGITS, len(str(max(len(values) - 1, 0))))
    texts = point_key_texts(keys)
    bare = [f"p{i:0{width}d}" for i in range(len(values))]
    names = [
        head + "".join(f"_{texts[k]}-{point_value_text(v[k])}" for k in keys if k in v) for head, v in zip(bare, values)
    ]
    return names if all(len(n) <= POINT_NAME_MAX for n in names) else bare


@dataclass(frozen=True)
class SweepPointEntry:
    """One point as ``points.json`` lists it: its directory's name, label and swept values."""

    index: int
    directory: str
    label: str
    values: dict[str, Any]


@dataclass(frozen=True)
class SweepPoints:
    """``points.json`` of a sweep directory: the sweep file, swept keys, extract strains, points."""

    source: str
    keys: tuple[str, ...]
    extract_strains: tuple[float, ...]
    points: tuple[SweepPointEntry, ...]

    def by_label(self) -> dict[str, SweepPointEntry]:
        return {p.label: p for p in self.points}

    def directories(self, sweep_dir: Path) -> list[tuple[Path, SweepPointEntry]]:
        """Every point's directory in ``sweep_dir`` (in the points' order) beside its entry."""
        return [(Path(sweep_dir) / p.directory, p) for p in self.points]


def _is_plain_name(name: Any) -> bool:
    """One path component that names an entry of its parent (not ``.``, ``..``, hidden, a path)."""
    return isinstance(name, str) and bool(name) and not name.startswith(".") and not any(c in name for c in "/\\\0")


def read_sweep_points(sweep_dir: Path) -> SweepPoints | None:
    """``points.json`` of ``sweep_dir`` (None if absent), the one reader of where the points are.

    Raises :class:`CorruptFile` if it is unreadable, not shaped as a sweep writes it, or names
    a point's directory that is not one plain entry of ``sweep_dir`` or names it twice.  The
    names of sweeps written before :func:`point_names` (``loading.q=0.001,tapping.preset=off``)
    are plain entries too, and read.
    """
    path = Path(sweep_dir) / SWEEP_POINTS
    data = read_json(path)
    if data is None and not path.exists() and not path.is_symlink():
        return None
    points = data.get("points") if isinstance(data, dict) else None
    if not isinstance(points, list):
        raise CorruptFile(f"{path} is corrupt (no list of points)")
    entries = []
    for k, item in enumerate(points):
        ok = (
            isinstance(item, dict)
            and _is_plain_name(item.get("directory"))
            and isinstance(item.get("label"), str)
            and isinstance(item.get("values", {}), dict)
            and isinstance(item.get("index", k), int)
            and not isinstance(item.get("index", k), bool)
        )
        if not ok:
            raise CorruptFile(f"{path} is corrupt (point {k} has no plain directory name, index, label and values)")
        entries.append(
            SweepPointEntry(item.get("index", k), item["directory"], item["label"], dict(item.get("values", {})))
        )
    names = [e.directory for e in entries]
    if len(set(names)) != len(names):
        raise CorruptFile(f"{path} is corrupt (a directory is named for two points)")
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise CorruptFile(f"{path} is corrupt (a label is listed twice)")
    assert isinstance(data, dict)
    keys, strains = data.get("keys", []), data.get("extract_strains", [])
    if not (
        isinstance(keys, list)
        and all(isinstance(key, str) for key in keys)
        and isinstance(strains, list)
        and all(_is_number(e) for e in strains)
    ):
        raise CorruptFile(f"{path} is corrupt (keys or extract_strains are not lists of keys and strains)")
    return SweepPoints(
        source=str(data.get("source", "")),
        keys=tuple(keys),
        extract_strains=tuple(float(e) for e in strains),
        points=tuple(entries),
    )


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
