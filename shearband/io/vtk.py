"""The VTU/PVD time series of a run's cell fields (what ParaView opens).

Frames go to ``frames/frame_NNNNN.vtu``; ``fields.pvd`` lists the complete
ones, each at its nominal strain (the series' time value, what ParaView's
time slider shows; the time in tau is the frame's ``time`` array).

A frame is the layer as a strip ParaView shows at once: N quads, cell ``j``
spanning ``y_j .. y_{j+1}`` across the layer and ``x = 0 .. STRIP_WIDTH L``
(points ``(0, y_j, 0)`` for ``j = 0..N`` first, then ``(w, y_j, 0)``), in
the xy plane, so that ParaView's camera looks at it face on.  The cell
arrays are the fields (``chi``, ``log10_q``, ...); the frame's scalars
(``time``, ``strain``, ``stress`` and the observables of ``history.csv``
given as ``scalars``) are point arrays, constant over the strip, which
ParaView's *Plot Data Over Time* (point association, its default) plots
against the strain; ``time``, ``strain`` and ``stress`` are field data too.
The index is updated only after its new frame is complete, so it only
ever lists complete frames; the update replaces its closing tags with the
new entry and the tags, leaving the entries already on disk alone, so a
frame costs the same however many came before.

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
from collections.abc import Mapping
from pathlib import Path

import meshio
import numpy as np

from . import atomic
from .layout import FRAMES_DIR, PVD, frame_entry, frame_index, frame_name

FIELD_NAMES = ("time", "strain", "stress")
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
        series: it writes an empty ``fields.pvd`` and removes shearband's
        temporary files in ``out_dir/frames``, but no frame file (a previous
        run's are deleted by ``--force`` as its manifest lists them; any other
        is not the run's to delete).  Use :meth:`reopen` to continue a series.
    y_faces : numpy.ndarray
        The N+1 increasing face coordinates of the layer.  The mesh is a
        strip of N quads (see the module's docstring).
    """

    def __init__(self, out_dir: Path, y_faces: np.ndarray):
        self._setup(out_dir, y_faces)
        self._frames: list[tuple[int, float, str]] = []
        self._write_pvd()
        self._remove_unlisted(0)

    def _setup(self, out_dir: Path, y_faces: np.ndarray) -> None:
        y = np.asarray(y_faces, dtype=np.float64)
        if y.ndim != 1 or y.size < 2:
            raise ValueError("y_faces must be a 1D array of at least 2 face coordinates")
        if not np.all(np.isfinite(y)) or not np.all(np.diff(y) > 0.0):
            raise ValueError("y_faces must be finite and strictly increasing")
        self.out_dir = Path(out_dir)
        self.frames_dir = self.out_dir / FRAMES_DIR
        self.pvd_path = self.out_dir / PVD
        self.frames_dir.mkdir(parents=True, exist_ok=True)
        if atomic.is_link(self.frames_dir):
            raise OSError(
                errno.ELOOP,
                "is a symbolic link (shearband does not follow links in a run directory)",
                str(self.frames_dir),
            )
        #: ``(size, crc32)`` of the last frame file (what a checkpoint records of it).
        self.last_digest: tuple[int, int] = (0, 0)
        self._points, self._quads = strip_mesh(y)
        self.n_cells = self._quads.shape[0]

    @classmethod
    def reopen(
        cls,
        out_dir: Path,
        y_faces: np.ndarray,
        n_frames: int,
        times: list[float] | None = None,
        digest: tuple[int, int] | None = None,
    ) -> FieldWriter:
        """Continue the series in ``out_dir`` after its first ``n_frames`` frames.

        ``times`` are the series' time values (a run's: its frames' nominal
        strains).  The frame list is read from ``fields.pvd`` or, given the
        frames' ``times``, made from them (so that an index torn by a kill during its
        update does not matter: its complete entries must still list the
        ``n_frames`` frames at those times); the index is rewritten whole, and
        later frames (with ``times``: only those of the series, below
        ``len(times)``; a frame file past the series is not the run's),
        unlisted frame files and leftover temporary files are deleted.
        ``digest`` is the ``(size, crc32)`` of the last kept frame file as a
        checkpoint recorded it.  Raises ``ValueError`` if
        ``fields.pvd`` lists fewer than ``n_frames`` frames (or other times),
        is malformed, a kept frame file is missing (or a link), or the last
        one is not the file the checkpoint recorded.
        """
        self = cls.__new__(cls)
        self._setup(out_dir, y_faces)
        if n_frames < 0:
            raise ValueError(f"n_frames must be >= 0, got {n_frames}")
        if times is not None:
            frames = [(k, float(times[k]), frame_entry(k)) for k in range(min(n_frames, len(times)))]
        else:
            frames = self._read_pvd() if self.pvd_path.exists() else []
        if len(frames) < n_frames:
            raise ValueError(f"{self.pvd_path} lists {len(frames)} frames, need {n_frames}")
        self._frames = frames[:n_frames]
        if times is not None:
            self.last_digest = check_series(self.out_dir, [t for _, t, _ in self._frames], digest)
        else:
            self.last_digest = check_series(self.out_dir, None, digest, n_frames)
        self._write_pvd()
        self._remove_unlisted(None if times is None else len(times))
        return self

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

    def write_frame(
        self,
        index: int,
        time: float,
        strain: float,
        stress: float,
        cell_data: dict[str, np.ndarray],
        scalars: Mapping[str, float] | None = None,
        timestep: float | None = None,
    ) -> Path:
        """Write frame ``index`` (which must equal :attr:`n_frames`) and list it.

        ``time``, ``strain`` and ``stress`` (finite) become field data and,
        with ``scalars`` (more of the frame's numbers, the observables of
        ``history.csv``; NaN allowed), constant point arrays of the frame;
        ``timestep`` (default ``strain``) is its time value in ``fields.pvd``;
        ``cell_data`` holds the cell arrays, each of length N, stored as
        float64.  Returns the frame's VTU file.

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
        fields["timestep"] = strain if timestep is None else timestep
        for name, value in fields.items():
            if not math.isfinite(float(value)):
                raise ValueError(f"frame {index}: {name} is not finite ({value!r})")
            fields[name] = float(value)
        label = fields.pop("timestep")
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
            if not np.all(np.isfinite(array)):
                raise ValueError(f"frame {index}: cell array {name!r} has non-finite values")
            arrays[name] = [np.ascontiguousarray(array)]

        target = self.frame_path(index)
        n_points = self._points.shape[0]
        point_data = {name: np.full(n_points, value) for name, value in point_values.items()}
        mesh = meshio.Mesh(self._points, [("quad", self._quads)], point_data=point_data, cell_data=arrays)
        digest = self._write_vtu(target, mesh, fields)
        entry = (index, label, frame_entry(index))
        tail = (_pvd_entry(*entry[1:]) + PVD_TAIL).encode("utf-8")
        try:  # in place of the closing tags: the entries already on disk are not rewritten
            atomic.durable_write_at(self.pvd_path, tail, self._pvd_body, follow=False)
        except BaseException:
            target.unlink(missing_ok=True)
            raise
        self._pvd_body += len(tail) - len(PVD_TAIL)
        self._frames.append(entry)
        self.last_digest = digest
        return target

    # -- internals ----------------------------------------------------------
    def _write_vtu(self, target: Path, mesh: meshio.Mesh, fields: Mapping[str, float]) -> tuple[int, int]:
        """Write one frame file atomically; returns its ``(size, crc32)``."""
        fd, tmp = atomic.make_temp(target)
        os.close(fd)
        try:
            meshio.write(tmp, mesh, file_format="vtu", binary=True, compression="zlib")
            data = _insert_field_data(atomic.read_own_bytes(tmp), fields)
            atomic.write_and_replace(tmp, data, target)
        except OSError as exc:  # (a write error may carry no file name, or the temporary one)
            atomic.drop_temp(tmp)
            raise atomic.named(exc, target) from None
        except BaseException:
            atomic.drop_temp(tmp)
            raise
        return _digest(data)

    def _write_pvd(self) -> None:
        """The whole index, atomically (a new series or a resume)."""
        body = PVD_HEAD + "".join(_pvd_entry(time, name) for _, time, name in self._frames)
        atomic.atomic_write_text(self.pvd_path, body + PVD_TAIL, follow=False)
        self._pvd_body = len(body.encode("utf-8"))

    def _read_pvd(self) -> list[tuple[int, float, str]]:
        """The frames ``fields.pvd`` lists, from a whole file (``ValueError`` if torn or malformed)."""
        entries, whole = read_pvd(self.pvd_path)
        if not whole:
            raise ValueError(f"{self.pvd_path} is not a whole VTK collection file")
        frames = []
        for index, (timestep, name) in enumerate(entries):
            if name != frame_entry(index):
                raise ValueError(f"{self.pvd_path}: entry {index} is {name!r}, not {frame_entry(index)!r}")
            try:
                frames.append((index, float(timestep), name))
            except ValueError:
                raise ValueError(f"{self.pvd_path}: entry {index} has a bad timestep") from None
        return frames

    def _remove_unlisted(self, limit: int | None) -> None:
        """Delete the frame files of index below ``limit`` (None: any) that ``fields.pvd`` does
        not list, and the temporary files of frames."""
        listed = {Path(name).name for _, _, name in self._frames}
        stray = [
            e
            for e in os.listdir(self.frames_dir)
            if (k := frame_index(e)) is not None and (limit is None or k < limit) and e not in listed
        ]
        for entry in stray:
            (self.frames_dir / entry).unlink(missing_ok=True)  # (a link: the link, never its target)
        atomic.remove_temp_files(self.frames_dir, lambda name: frame_index(name) is not None)
        atomic.remove_temp_files(self.out_dir, [PVD])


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


def check_series(
    out_dir: Path,
    times: list[float] | None,
    digest: tuple[int, int] | None = None,
    n_frames: int | None = None,
    series: list[float] | None = None,
) -> tuple[int, int]:
    """Check, writing nothing, that ``out_dir`` holds the first frames of a series.

    With ``times`` (the time values of the ``len(times)`` frames to check,
    a run's nominal strains), the
    complete entries of ``fields.pvd`` must list those frames at those times
    (a torn tail after them does not matter); without, ``n_frames`` frames
    are checked on disk only.  With ``series`` (the time values of every frame the
    run writes), entries after those may only be the next frames' at their
    times, and an index that lists the whole series must be whole, with
    nothing after it.  Every frame file must be a regular file, and the last
    one must have the ``(size, crc32)`` ``digest`` if one is given.  Returns
    the last frame's digest (``(0, 0)`` for no frames); raises ``ValueError``
    naming what is missing or different.
    """
    out_dir = Path(out_dir)
    count = len(times) if times is not None else int(n_frames or 0)
    pvd = out_dir / PVD
    if count == 0 and series is None:
        return (0, 0)
    if times is not None:
        try:
            listed, whole = read_pvd(pvd)
        except FileNotFoundError:
            if count == 0:
                return (0, 0)
            raise ValueError(f"{pvd} is missing") from None
        if len(listed) < count:
            raise ValueError(f"{pvd} lists {len(listed)} frames, need {count}")
        expected = list(series) if series is not None else list(times)
        if len(listed) > len(expected) and series is not None:
            raise ValueError(f"{pvd} lists {len(listed)} frames, more than the run's {len(expected)}")
        for index, ((timestep, file), time) in enumerate(zip(listed, expected)):
            if file != frame_entry(index) or timestep != repr(float(time)):
                raise ValueError(
                    f"{pvd}: entry {index} is {file!r} at t = {timestep}, "
                    f"not {frame_entry(index)!r} at t = {float(time)!r}"
                )
        if series is not None and count == len(series) and not whole:
            raise ValueError(f"{pvd} holds more than the run's {count} entries and closing tags")
    if count == 0:
        return (0, 0)
    for index in range(count):
        if not _is_file(out_dir / frame_entry(index)):
            raise ValueError(f"frame {index} ({frame_entry(index)}) is missing")
    last = _digest(atomic.read_own_bytes(out_dir / frame_entry(count - 1)))
    if digest is not None and tuple(int(v) for v in digest) != last:
        raise ValueError(f"frame {count - 1} ({frame_entry(count - 1)}) is not the one the checkpoint recorded")
    return last


def _digest(data: bytes) -> tuple[int, int]:
    """``(size, crc32)`` of a frame file's bytes."""
    return len(data), zlib.crc32(data)


def _is_file(path: Path) -> bool:
    """A regular file, not a link to one."""
    return path.is_file() and not path.is_symlink()
