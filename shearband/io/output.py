"""Crash-safe output: atomic file writes, the VTU/PVD time series, history.csv.

A run may be killed at any instant, so no file is ever written in place:
every file is written to a temporary file in the same directory, flushed,
``fsync``-ed and then moved onto its target with :func:`os.replace`.  A
reader therefore sees either the old or the new content, never a mix.  The
frame index ``fields.pvd`` is rewritten only after its new frame is complete,
so it only ever lists complete frames.

Library notes
-------------
* ``meshio`` (5.3) reads ``<FieldData>`` from a VTU file but does not write
  it; :class:`FieldWriter` inserts the block itself (ASCII, ``repr`` values,
  so the numbers round-trip exactly) into the file meshio produced.
* ``pyvista.get_reader("fields.pvd")`` returns a reader whose ``read()``
  gives a ``MultiBlock`` with one block per ``DataSet`` of the active time.
"""
from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import os
import re
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import meshio
import numpy as np

PVD_NAME = "fields.pvd"
FRAMES_DIR = "frames"
FIELD_NAMES = ("time", "strain", "stress")
_FRAME_RE = re.compile(r"^frame_(\d{5,})\.vtu$")
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")


# --- atomic writes -----------------------------------------------------------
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


def _remove_temp_files(target: Path) -> None:
    """Delete temporary files that :func:`atomic_write_bytes` left for ``target``."""
    for entry in os.listdir(target.parent):
        if entry.startswith(f".{target.name}.") and entry.endswith(".tmp"):
            (target.parent / entry).unlink(missing_ok=True)


def _write_and_replace(tmp: Path, data: bytes, target: Path) -> None:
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
        _write_and_replace(Path(tmp_name), data, target)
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


# --- VTU frames and the PVD collection ---------------------------------------
def _field_data_xml(values: Mapping[str, float]) -> bytes:
    lines = ["<FieldData>"]
    for name, value in values.items():
        lines.append(
            f'<DataArray type="Float64" Name="{name}" NumberOfTuples="1" '
            f'format="ascii">{float(value)!r}</DataArray>'
        )
    lines.append("</FieldData>")
    return ("\n".join(lines) + "\n").encode("ascii")


def _insert_field_data(vtu: bytes, values: Mapping[str, float]) -> bytes:
    """Insert a ``<FieldData>`` block right after the ``<UnstructuredGrid>`` tag."""
    matches = list(re.finditer(rb"<UnstructuredGrid\b[^>]*>\n?", vtu))
    if len(matches) != 1:
        raise RuntimeError("unexpected VTU layout: cannot place the field data")
    end = matches[0].end()
    return vtu[:end] + _field_data_xml(values) + vtu[end:]


class FieldWriter:
    """Write the cell fields of a run as a time series of VTU frames.

    Frames go to ``out_dir/frames/frame_{index:05d}.vtu``; the collection
    ``out_dir/fields.pvd`` lists frames ``0 .. n_frames-1`` with their times.

    Parameters
    ----------
    out_dir : Path
        Output directory (created if missing).  A new writer starts a new
        series: it removes frame files left in ``out_dir/frames`` and writes an
        empty ``fields.pvd``.  Use :meth:`reopen` to continue a series.
    y_faces : numpy.ndarray
        The N+1 increasing face coordinates of the layer.  The mesh is a line
        mesh of N cells with points at ``(0, y, 0)``.
    """

    def __init__(self, out_dir: Path, y_faces: np.ndarray):
        self._setup(out_dir, y_faces)
        self._frames: list[tuple[int, float, str]] = []
        self._write_pvd()
        self._remove_unlisted()

    def _setup(self, out_dir: Path, y_faces: np.ndarray) -> None:
        y = np.asarray(y_faces, dtype=np.float64)
        if y.ndim != 1 or y.size < 2:
            raise ValueError("y_faces must be a 1D array of at least 2 face coordinates")
        if not np.all(np.isfinite(y)) or not np.all(np.diff(y) > 0.0):
            raise ValueError("y_faces must be finite and strictly increasing")
        self.out_dir = Path(out_dir)
        self.frames_dir = self.out_dir / FRAMES_DIR
        self.pvd_path = self.out_dir / PVD_NAME
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        n_points = y.size
        self.n_cells = n_points - 1
        self._points = np.column_stack([np.zeros(n_points), y, np.zeros(n_points)])
        first = np.arange(self.n_cells, dtype=np.int64)
        self._lines = np.column_stack([first, first + 1])

    @classmethod
    def reopen(cls, out_dir: Path, y_faces: np.ndarray, n_frames: int) -> FieldWriter:
        """Continue the series in ``out_dir`` after its first ``n_frames`` frames.

        The frame list is read from ``fields.pvd``, which is rewritten; later
        frames, unlisted frame files and leftover temporary files are deleted.
        Raises ``ValueError`` if ``fields.pvd`` lists fewer than ``n_frames``
        frames, is malformed, or a kept frame file is missing.
        """
        self = cls.__new__(cls)
        self._setup(out_dir, y_faces)
        if n_frames < 0:
            raise ValueError(f"n_frames must be >= 0, got {n_frames}")
        frames = self._read_pvd() if self.pvd_path.exists() else []
        if len(frames) < n_frames:
            raise ValueError(f"{self.pvd_path} lists {len(frames)} frames, need {n_frames}")
        for index, _, name in frames[:n_frames]:
            if not (self.out_dir / name).is_file():
                raise ValueError(f"frame {index} ({name}) listed in {self.pvd_path} is missing")
        self._frames = frames[:n_frames]
        self._write_pvd()
        self._remove_unlisted()
        return self

    @property
    def n_frames(self) -> int:
        """Number of frames written (and listed in ``fields.pvd``)."""
        return len(self._frames)

    @property
    def frames(self) -> list[tuple[int, float, str]]:
        """``(index, time, file)`` of each frame, ``file`` relative to ``out_dir``."""
        return list(self._frames)

    def frame_path(self, index: int) -> Path:
        """Path of the VTU file of frame ``index``."""
        return self.frames_dir / f"frame_{index:05d}.vtu"

    def write_frame(
        self,
        index: int,
        time: float,
        strain: float,
        stress: float,
        cell_data: dict[str, np.ndarray],
    ) -> Path:
        """Write frame ``index`` (which must equal :attr:`n_frames`) and list it.

        ``time``, ``strain`` and ``stress`` become field data of the frame
        (``time`` also its timestep); ``cell_data`` holds the cell arrays, each
        of length N, stored as float64.  Returns the frame's VTU file.

        Raises
        ------
        ValueError
            If ``index`` is not the next one, an array has a wrong shape or
            name, or any value is not finite; nothing is written then.
        """
        if int(index) != index or index != self.n_frames:
            raise ValueError(f"frame index {index} is not the next one ({self.n_frames})")
        index = int(index)
        fields = dict(zip(FIELD_NAMES, (time, strain, stress)))
        for name, value in fields.items():
            if not math.isfinite(float(value)):
                raise ValueError(f"frame {index}: {name} is not finite ({value!r})")
            fields[name] = float(value)
        if not cell_data:
            raise ValueError(f"frame {index}: no cell arrays given")
        arrays: dict[str, list[np.ndarray]] = {}
        for name, values in cell_data.items():
            if not isinstance(name, str) or not _NAME_RE.match(name):
                raise ValueError(f"frame {index}: bad cell array name {name!r}")
            array = np.asarray(values, dtype=np.float64)
            if array.shape != (self.n_cells,):
                shape = f"has shape {array.shape}, expected ({self.n_cells},)"
                raise ValueError(f"frame {index}: cell array {name!r} {shape}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"frame {index}: cell array {name!r} has non-finite values")
            arrays[name] = [np.ascontiguousarray(array)]

        target = self.frame_path(index)
        mesh = meshio.Mesh(self._points, [("line", self._lines)], cell_data=arrays)
        self._write_vtu(target, mesh, fields)
        entry = (index, fields["time"], f"{FRAMES_DIR}/{target.name}")
        try:
            self._write_pvd(self._frames + [entry])
        except BaseException:
            target.unlink(missing_ok=True)
            raise
        self._frames.append(entry)
        return target

    def truncate(self, n_frames: int) -> None:
        """Keep only frames ``0 .. n_frames-1``; delete later frame files."""
        if not 0 <= n_frames <= self.n_frames:
            raise ValueError(f"cannot truncate {self.n_frames} frames to {n_frames}")
        self._frames = self._frames[:n_frames]
        self._write_pvd()
        self._remove_unlisted()

    # -- internals ----------------------------------------------------------
    def _write_vtu(self, target: Path, mesh: meshio.Mesh, fields: Mapping[str, float]) -> None:
        fd, tmp_name = tempfile.mkstemp(
            dir=self.frames_dir, prefix=f".{target.stem}.", suffix=".tmp.vtu"
        )
        os.close(fd)
        tmp = Path(tmp_name)
        try:
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
            _write_and_replace(tmp, _insert_field_data(tmp.read_bytes(), fields), target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise

    def _write_pvd(self, frames: list[tuple[int, float, str]] | None = None) -> None:
        frames = self._frames if frames is None else frames
        lines = [
            '<?xml version="1.0"?>',
            '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
            "<Collection>",
        ]
        for _, time, name in frames:
            lines.append(f'<DataSet timestep="{time!r}" group="" part="0" file="{name}"/>')
        lines += ["</Collection>", "</VTKFile>", ""]
        atomic_write_text(self.pvd_path, "\n".join(lines))

    def _read_pvd(self) -> list[tuple[int, float, str]]:
        try:
            root = ET.parse(self.pvd_path).getroot()
        except ET.ParseError as exc:
            raise ValueError(f"{self.pvd_path} is not valid XML: {exc}") from exc
        collection = root.find("Collection")
        if root.tag != "VTKFile" or collection is None:
            raise ValueError(f"{self.pvd_path} is not a VTK collection file")
        frames = []
        for index, dataset in enumerate(collection.findall("DataSet")):
            name = dataset.get("file", "")
            expected = f"{FRAMES_DIR}/frame_{index:05d}.vtu"
            if name != expected:
                raise ValueError(f"{self.pvd_path}: entry {index} is {name!r}, not {expected!r}")
            try:
                time = float(dataset.get("timestep", ""))
            except ValueError as exc:
                raise ValueError(f"{self.pvd_path}: entry {index} has a bad timestep") from exc
            frames.append((index, time, name))
        return frames

    def _remove_unlisted(self) -> None:
        """Delete frame and temporary files that ``fields.pvd`` does not list."""
        listed = {Path(name).name for _, _, name in self._frames}
        for entry in os.listdir(self.frames_dir):
            is_frame = _FRAME_RE.match(entry) is not None
            is_temp = entry.startswith(".") and entry.endswith((".tmp", ".tmp.vtu"))
            if (is_frame or is_temp) and entry not in listed:
                (self.frames_dir / entry).unlink(missing_ok=True)
        _remove_temp_files(self.pvd_path)


# --- history.csv -------------------------------------------------------------
def _format_value(column: str, value: float | int) -> str:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"history column {column!r}: a boolean is not a number")
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"history column {column!r} is not finite ({value!r})")
    return repr(number)


def _parse_value(text: str) -> float | int:
    try:
        return int(text)
    except ValueError:
        return float(text)


class HistoryWriter:
    """Write ``history.csv``: one row per saved frame, rewritten atomically.

    Parameters
    ----------
    path : Path
        The CSV file; a new writer replaces it by a file with only the header.
    columns : list of str
        Column names, in order.
    """

    def __init__(self, path: Path, columns: list[str]):
        self._setup(path, columns)
        self._rows: list[dict[str, float | int]] = []
        self._lines: list[list[str]] = []
        self._write()

    def _setup(self, path: Path, columns: list[str]) -> None:
        if not columns or len(set(columns)) != len(columns):
            raise ValueError("history columns must be a non-empty list of distinct names")
        self.path = Path(path)
        self.columns = list(columns)

    @classmethod
    def reopen(cls, path: Path, columns: list[str], n_rows: int) -> HistoryWriter:
        """Continue ``path`` after its first ``n_rows`` rows, dropping later ones.

        Raises ``ValueError`` if the header differs from ``columns`` or the
        file has fewer rows.
        """
        self = cls.__new__(cls)
        self._setup(path, columns)
        if n_rows < 0:
            raise ValueError(f"n_rows must be >= 0, got {n_rows}")
        records: list[list[str]] = []
        if self.path.exists():
            with open(self.path, newline="", encoding="utf-8") as handle:
                records = list(csv.reader(handle))
            if not records or records[0] != self.columns:
                raise ValueError(f"{self.path}: header does not match columns {self.columns}")
            records = records[1:]
        if len(records) < n_rows:
            raise ValueError(f"{self.path} has {len(records)} rows, need {n_rows}")
        self._lines = records[:n_rows]
        try:
            self._rows = [
                {c: _parse_value(v) for c, v in zip(self.columns, line, strict=True)}
                for line in self._lines
            ]
        except ValueError as exc:
            raise ValueError(f"{self.path}: malformed row ({exc})") from exc
        self._write()
        _remove_temp_files(self.path)
        return self

    @property
    def rows(self) -> list[dict[str, float | int]]:
        """The rows written so far, as dicts of numbers."""
        return [dict(row) for row in self._rows]

    def append(self, row: dict[str, float | int]) -> None:
        """Append one row and rewrite the file.

        Raises ``KeyError`` if a column is missing or unknown, ``ValueError``
        if a value is not finite (the file is then unchanged).
        """
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown history columns: {sorted(unknown)}")
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise KeyError(f"history row lacks columns: {missing}")
        line = [_format_value(c, row[c]) for c in self.columns]
        record = {c: _parse_value(v) for c, v in zip(self.columns, line)}
        self._write(self._lines + [line])
        self._lines.append(line)
        self._rows.append(record)

    def _write(self, lines: list[list[str]] | None = None) -> None:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows(self._lines if lines is None else lines)
        atomic_write_text(self.path, buffer.getvalue())


def read_history(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read ``history.csv`` into a dict of float64 arrays, one per column."""
    with open(path, newline="", encoding="utf-8") as handle:
        records = list(csv.reader(handle))
    if not records:
        raise ValueError(f"{path} is empty (no header)")
    header, body = records[0], records[1:]
    for number, line in enumerate(body, start=2):
        if len(line) != len(header):
            raise ValueError(f"{path}: line {number} has {len(line)} fields, not {len(header)}")
    return {
        name: np.array([float(line[k]) for line in body], dtype=np.float64)
        for k, name in enumerate(header)
    }
