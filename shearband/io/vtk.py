"""The VTU/PVD time series of a run's cell fields (what ParaView opens).

Frames go to ``frames/frame_NNNNN.vtu``; ``fields.pvd`` lists the complete
ones, each at its nominal strain (the series' time value, what ParaView's
time slider shows; the time in tau is the frame's ``time`` array).

A frame is the layer as a strip ParaView shows at once: N quads, cell ``j``
spanning ``y_j .. y_{j+1}`` across the layer and ``x = 0 .. STRIP_WIDTH L``
(points ``(0, y_j, 0)`` for ``j = 0..N`` first, then ``(w, y_j, 0)``), in
the xy plane, so that ParaView's camera looks at it face on.  The cell
arrays are the fields (``chi``, ``log10_q``, ...; ``chi`` the active scalars, which ParaView
colours by when the series is opened and applied); the frame's scalars
(``time``, ``strain``, ``stress`` and the observables of ``history.csv``
given as ``scalars``) are point arrays, constant over the strip, which
ParaView's *Plot Data Over Time* (point association, its default) plots
against the strain; ``time``, ``strain`` and ``stress`` are field data too.
The index is updated only after its new frame is complete, so it only
ever lists complete frames; the update replaces its closing tags with the
new entry and the tags, leaving the entries already on disk alone, so a
frame costs the same however many came before.  The series is an export of
the store (``fields.nc``): :meth:`FieldWriter.sync` rebuilds what of it is
missing or damaged from the store's records.

Library notes
-------------
* ``meshio`` (5.3) reads ``<FieldData>`` from a VTU file but does not write
  it; :class:`FieldWriter` inserts the block itself (ASCII, ``repr`` values,
  so the numbers round-trip exactly) into the file meshio produced.
* ``pyvista.get_reader("fields.pvd")`` returns a reader whose ``read()``
  gives a ``MultiBlock`` with one block per ``DataSet`` of the active time.
* ParaView 5.11's *Plot Data Over Time* selects point, cell, vertex, edge or
  row arrays, never field data: hence the constant point arrays.
"""

from __future__ import annotations

import errno
import math
import os
import re
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import meshio
import numpy as np

from . import atomic
from .layout import FRAMES_DIR, PVD, frame_entry, frame_index, frame_name
from .record import Record, RecordSource

FIELD_NAMES = ("time", "strain", "stress")
#: The cell array a frame names its active scalars (the first one if it has no such array).
ACTIVE_SCALARS = "chi"
#: Width of the strip, as a fraction of the layer's thickness L.
STRIP_WIDTH = 0.25
PVD_HEAD = '<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n<Collection>\n'
PVD_TAIL = "</Collection>\n</VTKFile>\n"
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\-]*$")
#: One complete entry of the index (a torn tail after the last one does not matter).
_ENTRY_RE = re.compile(r'<DataSet timestep="([^"]*)" group="" part="0" file="([^"]*)"/>\n')


def _field_data_xml(values: Mapping[str, float]) -> bytes:
    lines = ["<FieldData>"]
    for name, value in values.items():
        lines.append(
            f'<DataArray type="Float64" Name="{name}" NumberOfTuples="1" format="ascii">{float(value)!r}</DataArray>'
        )
    lines.append("</FieldData>")
    return ("\n".join(lines) + "\n").encode("ascii")


def _insert_field_data(vtu: bytes, values: Mapping[str, float], scalars: str) -> bytes:
    """Insert a ``<FieldData>`` block right after the ``<UnstructuredGrid>`` tag, and name the
    cell array ``scalars`` the active scalars (what ParaView colours by on *Apply*)."""
    matches = list(re.finditer(rb"<UnstructuredGrid\b[^>]*>\n?", vtu))
    cells = vtu.count(b"<CellData>")
    if len(matches) != 1 or cells != 1:
        raise RuntimeError("unexpected VTU layout: cannot place the field data")
    end = matches[0].end()
    body = vtu[end:].replace(b"<CellData>", f'<CellData Scalars="{scalars}">'.encode("ascii"))
    return vtu[:end] + _field_data_xml(values) + body


class FieldWriter:
    """Write the cell fields of a run as a time series of VTU frames (an export of the store).

    Frames go to ``out_dir/frames/frame_{index:05d}.vtu``; the collection
    ``out_dir/fields.pvd`` lists frames ``0 .. n_frames-1`` with their times.

    Parameters
    ----------
    out_dir : Path
        Output directory (created if missing).  A new writer starts a new
        series: it writes an empty ``fields.pvd`` and removes shearband's
        temporary files in ``out_dir/frames``, but no frame file (a previous
        run's are deleted by ``--force`` as its manifest lists them; any other
        is not the run's to delete).  :meth:`attach` writes nothing, for
        :meth:`sync` to bring the series to the store's records.
    y_faces : numpy.ndarray
        The N+1 increasing face coordinates of the layer.  The mesh is a
        strip of N quads (see the module's docstring).
    limit : int, optional
        How many frames the run writes: a frame file of a higher index is not
        the run's, and :meth:`sync` leaves it alone.
    """

    at_end = False
    #: the name of its entry in the store tracker's checkpointed state
    key = "frames"

    def __init__(self, out_dir: Path, y_faces: np.ndarray, limit: int | None = None):
        self._setup(out_dir, y_faces, limit)
        self._write_pvd()
        self._remove_temps()

    @classmethod
    def attach(cls, out_dir: Path, y_faces: np.ndarray, limit: int | None = None) -> FieldWriter:
        """A writer of the series in ``out_dir`` that has written nothing yet."""
        self = cls.__new__(cls)
        self._setup(out_dir, y_faces, limit)
        return self

    def _setup(self, out_dir: Path, y_faces: np.ndarray, limit: int | None) -> None:
        y = np.asarray(y_faces, dtype=np.float64)
        if y.ndim != 1 or y.size < 2:
            raise ValueError("y_faces must be a 1D array of at least 2 face coordinates")
        if not np.all(np.isfinite(y)) or not np.all(np.diff(y) > 0.0):
            raise ValueError("y_faces must be finite and strictly increasing")
        self.out_dir = Path(out_dir)
        self.frames_dir = self.out_dir / FRAMES_DIR
        self.pvd_path = self.out_dir / PVD
        self.limit = limit
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        if atomic.is_link(self.frames_dir):
            raise OSError(
                errno.ELOOP,
                "is a symbolic link (shearband does not follow links in a run directory)",
                str(self.frames_dir),
            )
        self._frames: list[tuple[int, float, str]] = []
        #: the frame files the last :meth:`sync` found to be links (and replaced, the links alone)
        self.replaced_links: list[str] = []
        self._crcs = np.zeros(64, dtype=np.uint32)  # the CRC-32 of each frame file written
        self._series = 0  # the CRC-32 of the listed frames' CRC-32s (:meth:`state`)
        self._points, self._quads = strip_mesh(y)
        self.n_cells = self._quads.shape[0]

    @property
    def n_frames(self) -> int:
        """Number of frames written (and listed in ``fields.pvd``)."""
        return len(self._frames)

    @property
    def frames(self) -> list[tuple[int, float, str]]:
        """``(index, timestep, file)`` of each frame, ``file`` relative to ``out_dir``."""
        return list(self._frames)

    def frame_path(self, index: int) -> Path:
        """Path of the VTU file of frame ``index``."""
        return self.frames_dir / frame_name(index)

    # -- the export interface (shearband.io.record.Export) --------------------------------
    def sync(self, source: RecordSource, count: int, force: bool = False, known: np.ndarray | None = None) -> list[str]:
        """Make the series hold the first ``count`` records of ``source``: a frame file that is
        missing, a link, not a regular file, or not byte for byte its record's frame is written
        again (every one with ``force``); later frames of the run's (below ``limit``), unlisted
        and temporary files go; ``fields.pvd`` is rewritten unless it lists exactly those frames.

        ``known`` is :meth:`state` as a checkpoint kept it: when the files' CRC-32s
        give it, every frame is as written and none is made again; otherwise each
        frame is made again from its record and compared.  Returns the files written
        (relative to ``out_dir``); those of them that were links are :attr:`replaced_links`."""
        values = source.values(count)
        self._frames = [(k, float(v["strain"]), frame_entry(k)) for k, v in enumerate(values)]
        self._remove_unlisted()
        written: list[str] = []
        self.replaced_links = []
        files = [self._file_crc(k) for k in range(count)]
        found = [c for c in files if c is not None]
        trusted = not force and len(found) == count and _same_state(known, count, _series_crc(found))
        for k, v in enumerate(values):
            path = self.frame_path(k)
            link = atomic.is_link(path)
            crc = files[k]
            if not force and crc is not None and (trusted or self._made_again(k, v, source)):
                self._keep_crc(k, crc)
                continue
            if link:
                path.unlink()  # (the link, never its target)
            r = source.record(k)
            self._write_file(k, r.time, r.strain, r.stress, r.fields, r.observables)
            written.append(frame_entry(k))
            if link:
                self.replaced_links.append(frame_entry(k))
        self._series = _series_crc(self._crcs[:count].tolist())
        text = self._pvd_text()
        try:
            same = not force and atomic.read_own_bytes(self.pvd_path) == text.encode("utf-8")
        except OSError:
            same = False
        if same:
            self._pvd_body = len(text.encode("utf-8")) - len(PVD_TAIL)
        else:
            self._write_pvd()
            written.append(PVD)
        return written

    def _file_crc(self, index: int) -> int | None:
        """The CRC-32 of frame ``index``'s file (None: missing, a link or not a regular file)."""
        try:
            return zlib.crc32(atomic.read_own_bytes(self.frame_path(index)))
        except OSError:
            return None

    def _made_again(self, index: int, values: Mapping[str, Any], source: RecordSource) -> bool:
        """Whether frame ``index``'s file is, byte for byte, the frame its record makes."""
        if not _is_frame_of(self.frame_path(index), values):
            return False
        r = source.record(index)
        made = self._frame_bytes(index, *self._mesh(index, r.time, r.strain, r.stress, r.fields, r.observables))
        try:
            return atomic.read_own_bytes(self.frame_path(index)) == made
        except OSError:
            return False

    def state(self) -> np.ndarray:
        """``[frames listed, CRC-32 of their files' CRC-32s in order]`` (int64): what a checkpoint
        keeps to check the series by, of a size that does not grow with the frames."""
        return np.array([self.n_frames, self._series], dtype=np.int64)

    def _keep_crc(self, index: int, crc: int) -> None:
        if index >= self._crcs.size:
            self._crcs = np.concatenate([self._crcs, np.zeros(max(index + 1, 2 * self._crcs.size), np.uint32)])
        self._crcs[index] = crc

    def append(self, record: Record) -> None:
        """Write the record's frame and list it (:meth:`write_frame`)."""
        self.write_frame(
            record.index, record.time, record.strain, record.stress, record.fields, scalars=record.observables
        )

    def finish(self, source: RecordSource, count: int) -> None:
        """Nothing is left to write when a run ends."""

    def write_frame(
        self,
        index: int,
        time: float,
        strain: float,
        stress: float,
        cell_data: Mapping[str, np.ndarray],
        scalars: Mapping[str, float] | None = None,
        timestep: float | None = None,
    ) -> Path:
        """Write frame ``index`` (which must equal :attr:`n_frames`) and list it.

        ``time``, ``strain`` and ``stress`` (finite) become field data and,
        with ``scalars`` (more of the frame's numbers, the observables of
        ``history.csv``; NaN allowed), constant point arrays of the frame;
        ``timestep`` (default ``strain``) is its time value in ``fields.pvd``;
        ``cell_data`` holds the cell arrays, each of length N, stored as
        float64 (NaN: no value, e.g. ``log10_q`` where ``q = 0``); ``chi``
        (:data:`ACTIVE_SCALARS`) is named the active scalars.  Returns the
        frame's VTU file.

        Raises
        ------
        ValueError
            If ``index`` is not the next one, an array has a wrong shape or
            name, or a value is infinite (or a field datum not finite);
            nothing is written then.
        """
        if int(index) != index or index != self.n_frames:
            raise ValueError(f"frame index {index} is not the next one ({self.n_frames})")
        index = int(index)
        label = strain if timestep is None else timestep
        if timestep is not None and not math.isfinite(float(timestep)):  # (strain: checked with the frame)
            raise ValueError(f"frame {index}: timestep is not finite ({timestep!r})")
        target = self._write_file(index, time, strain, stress, cell_data, scalars)
        entry = (index, float(label), frame_entry(index))
        tail = (_pvd_entry(*entry[1:]) + PVD_TAIL).encode("utf-8")
        try:  # in place of the closing tags: the entries already on disk are not rewritten
            atomic.durable_write_at(self.pvd_path, tail, self._pvd_body, follow=False)
        except BaseException:
            target.unlink(missing_ok=True)
            raise
        self._pvd_body += len(tail) - len(PVD_TAIL)
        self._frames.append(entry)
        self._series = _series_crc([int(self._crcs[index])], self._series)
        return target

    # -- internals ----------------------------------------------------------
    def _mesh(
        self,
        index: int,
        time: float,
        strain: float,
        stress: float,
        cell_data: Mapping[str, np.ndarray],
        scalars: Mapping[str, float] | None,
    ) -> tuple[meshio.Mesh, dict[str, float]]:
        """A frame's mesh and field data, its numbers checked (``ValueError``)."""
        fields = dict(zip(FIELD_NAMES, (time, strain, stress)))
        for name, value in fields.items():
            if not math.isfinite(float(value)):
                raise ValueError(f"frame {index}: {name} is not finite ({value!r})")
            fields[name] = float(value)
        point_values = dict(fields)
        for name, value in (scalars or {}).items():  # NaN allowed: "none" (no band, no theory)
            if not isinstance(name, str) or not _NAME_RE.match(name) or name in fields:
                raise ValueError(f"frame {index}: bad scalar name {name!r}")
            point_values[name] = float(value)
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
            if np.any(np.isinf(array)):  # NaN allowed: no value (log10_q where q = 0)
                raise ValueError(f"frame {index}: cell array {name!r} has infinite values")
            arrays[name] = [np.ascontiguousarray(array)]
        n_points = self._points.shape[0]
        point_data = {name: np.full(n_points, value) for name, value in point_values.items()}
        return meshio.Mesh(self._points, [("quad", self._quads)], point_data=point_data, cell_data=arrays), fields

    def _write_file(
        self,
        index: int,
        time: float,
        strain: float,
        stress: float,
        cell_data: Mapping[str, np.ndarray],
        scalars: Mapping[str, float] | None,
    ) -> Path:
        """Check a frame's numbers (``ValueError``, nothing written) and write its file."""
        mesh, fields = self._mesh(index, time, strain, stress, cell_data, scalars)
        target = self.frame_path(index)
        self._keep_crc(index, zlib.crc32(self._write_vtu(target, mesh, fields)))
        return target

    def _frame_bytes(self, index: int, mesh: meshio.Mesh, fields: Mapping[str, float]) -> bytes:
        """The bytes :meth:`_write_file` would write for frame ``index`` of :meth:`_mesh`'s ``mesh``
        and ``fields`` (nothing written)."""
        fd, tmp = atomic.make_temp(self.frame_path(index))
        os.close(fd)
        try:
            return self._vtu_bytes(tmp, mesh, fields)
        finally:
            atomic.drop_temp(tmp)

    def _write_vtu(self, target: Path, mesh: meshio.Mesh, fields: Mapping[str, float]) -> bytes:
        """Write one frame file atomically; returns its bytes."""
        fd, tmp = atomic.make_temp(target)
        os.close(fd)
        with atomic.dropped_on_failure(tmp, target):
            data = self._vtu_bytes(tmp, mesh, fields)
            atomic.write_and_replace(tmp, data, target)
        return data

    @staticmethod
    def _vtu_bytes(tmp: Path, mesh: meshio.Mesh, fields: Mapping[str, float]) -> bytes:
        """A frame file's bytes: meshio's VTU of ``mesh`` (written to ``tmp``) with the field data."""
        meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
        scalars = ACTIVE_SCALARS if ACTIVE_SCALARS in mesh.cell_data else next(iter(mesh.cell_data))
        return _insert_field_data(atomic.read_own_bytes(tmp), fields, scalars)

    def _pvd_text(self) -> str:
        return PVD_HEAD + "".join(_pvd_entry(time, name) for _, time, name in self._frames) + PVD_TAIL

    def _write_pvd(self) -> None:
        """The whole index, atomically (a new series or a sync)."""
        text = self._pvd_text()
        atomic.atomic_write_text(self.pvd_path, text, follow=False)
        self._pvd_body = len(text.encode("utf-8")) - len(PVD_TAIL)

    def _remove_unlisted(self) -> None:
        """Delete the frame files (of index below ``limit``) that the series does not list, and the
        temporary files of frames and of the index."""
        listed = {Path(name).name for _, _, name in self._frames}
        stray = [
            e
            for e in os.listdir(self.frames_dir)
            if (k := frame_index(e)) is not None and (self.limit is None or k < self.limit) and e not in listed
        ]
        for entry in stray:
            (self.frames_dir / entry).unlink(missing_ok=True)  # (a link: the link, never its target)
        self._remove_temps()

    def _remove_temps(self) -> None:
        atomic.remove_temp_files(self.frames_dir, lambda name: frame_index(name) is not None)
        atomic.remove_temp_files(self.out_dir, [PVD])


#: The head of a frame file this module writes, up to its field data's ``time``, ``strain``, ``stress``.
_HEAD_RE = re.compile(
    rb'<FieldData>\n<DataArray type="Float64" Name="time" NumberOfTuples="1" format="ascii">([^<]*)</DataArray>\n'
    rb'<DataArray type="Float64" Name="strain" NumberOfTuples="1" format="ascii">([^<]*)</DataArray>\n'
    rb'<DataArray type="Float64" Name="stress" NumberOfTuples="1" format="ascii">([^<]*)</DataArray>\n'
)
_VTU_TAIL = b"</VTKFile>\n"


def _series_crc(crcs: Sequence[int], start: int = 0) -> int:
    """The CRC-32 of ``crcs`` (each as 4 big-endian bytes), continued from ``start``."""
    return zlib.crc32(b"".join(int(c).to_bytes(4, "big") for c in crcs), start)


def _same_state(known: Any, count: int, series: int) -> bool:
    """Whether ``known`` (a checkpoint's :meth:`FieldWriter.state`) is ``[count, series]``."""
    if known is None:
        return False
    values = np.asarray(known).ravel()
    return values.size == 2 and int(values[0]) == count and int(values[1]) == series


def _is_frame_of(path: Path, values: Mapping[str, Any]) -> bool:
    """Whether ``path`` is a whole frame file (a regular file, not a link) whose field data are
    the ``time``, ``strain`` and ``stress`` of ``values`` (read from its first and last bytes)."""
    try:
        fd = atomic.open_own(path)
    except OSError:
        return False
    try:
        size = os.fstat(fd).st_size
        head, tail = os.pread(fd, 2048, 0), os.pread(fd, len(_VTU_TAIL), max(size - len(_VTU_TAIL), 0))
    except OSError:
        return False
    finally:
        os.close(fd)
    match = _HEAD_RE.search(head)
    expected = tuple(repr(float(values[k])).encode("ascii") for k in FIELD_NAMES)
    return tail == _VTU_TAIL and match is not None and match.groups() == expected


def read_vtu(path: Path) -> meshio.Mesh:
    """A VTU file read through meshio's VTU reader, not followed if a link; ``ValueError`` naming
    the file if it is not a readable VTU file (meshio's ``read`` would print and exit the
    process on one: never called here)."""
    path = Path(path)
    if atomic.is_link(path):
        raise ValueError(f"{path} is a symbolic link (shearband does not follow links in a run directory)")
    if not path.is_file():
        raise ValueError(f"{path} is missing" if not path.exists() else f"{path} is not a regular file")
    try:
        return meshio.vtu.read(str(path))
    except Exception as exc:  # noqa: BLE001 - a damaged file fails anywhere in the reader
        raise ValueError(f"{path} is not a readable VTU file ({type(exc).__name__}: {exc})") from None


def strip_mesh(y_faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(points, quads)`` of the strip over the faces ``y_faces``: points ``(0, y_j, 0)``,
    then ``(w, y_j, 0)`` with ``w = STRIP_WIDTH (y_N - y_0)``; quad ``j`` counter-clockwise
    (normal +z) from ``(0, y_j)``."""
    y = np.asarray(y_faces, dtype=np.float64)
    n = y.size
    width = STRIP_WIDTH * float(y[-1] - y[0])
    points = np.zeros((2 * n, 3))
    points[:n, 1] = points[n:, 1] = y
    points[n:, 0] = width
    j = np.arange(n - 1, dtype=np.int64)
    return points, np.column_stack([j, n + j, n + j + 1, j + 1])


def _pvd_entry(time: float, name: str) -> str:
    return f'<DataSet timestep="{time!r}" group="" part="0" file="{name}"/>\n'


def read_pvd(path: Path) -> tuple[list[tuple[str, str]], bool]:
    """The one reader of ``fields.pvd``: ``(timestep, file)`` of its complete entries, as text,
    and whether the file is whole (head, entries, closing tags and nothing else).

    A tail torn by a kill during an update leaves the entries before it;
    ``FileNotFoundError`` if there is no file, ``ValueError`` if it is not text.
    """
    try:
        text = atomic.read_own_text(path)
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a VTK collection file") from None
    if not text.startswith(PVD_HEAD):
        return [], False
    entries, position = [], len(PVD_HEAD)
    while (match := _ENTRY_RE.match(text, position)) is not None:
        entries.append((match[1], match[2]))
        position = match.end()
    return entries, text[position:] == PVD_TAIL
