"""The kymograph of a run: its fields over (strain, y) as one ParaView dataset.

``kymograph.vtr`` is a VTK XML rectilinear grid (``vtkRectilinearGrid``):
one grid line in x per frame (as ``fields.pvd`` lists them), y the centres of
the layer's cells (grain diameters), z = 0.  x is the frame's nominal strain
times ``strain_scale`` (field data), chosen so that the image is
:data:`ASPECT` times as wide as the layer is thick: opened by hand, it shows
as the layer's shape, not as a sliver of strain 0..1 against y = 0..L.  Its
point arrays are the frames' cell fields (``chi``, the active scalars,
``log10_q``, NaN where ``q = 0``): the value at node ``(x_k, y_j)`` is cell
``j`` of frame ``k``, unchanged (float64); ``strain`` and ``time`` hold each
frame's strain and time (tau), so a probe reads the strain itself.  Field
data: ``run_frames``, how many frames the run had written when it was made,
and ``strain_scale`` (``x = strain_scale * strain``).

It is an export of the store: written when a run ends, however it ended,
from the records of ``fields.nc`` (:class:`KymographWriter`), atomically.
Arrays are stored as zlib-compressed base64 (one block, a ``UInt64``
header), which VTK, ParaView and pyvista read.
"""

from __future__ import annotations

import base64
import math
import os
import re
import zlib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic
from .layout import FIELDS_NC, KYMOGRAPH, PVD
from .record import Record, RecordSource
from .vtk import read_pvd, read_vtu

#: The fields a kymograph holds.
KYMOGRAPH_FIELDS = ("chi", "log10_q")
#: Values per array above which a kymograph holds fewer frames than the run (evenly spread).
MAX_VALUES = 4_000_000
#: The kymograph's width (its frames' strains, scaled) over its height (the layer's thickness).
ASPECT = 0.8


def strain_scale(strains: Sequence[float], thickness: float) -> float:
    """``x / strain`` of a kymograph of frames at ``strains`` of a layer ``thickness`` thick:
    the strains' span drawn :data:`ASPECT` times the thickness (1 for a single strain)."""
    span = float(max(strains) - min(strains)) if len(strains) else 0.0
    return float(ASPECT * thickness / span) if span > 0.0 else 1.0


def _encoded(values: np.ndarray) -> str:
    """``values`` (float64) as VTK's compressed inline binary: header and data each base64."""
    raw = np.ascontiguousarray(values, dtype="<f8").tobytes()
    packed = zlib.compress(raw, 6)
    header = np.array([1, len(raw), len(raw), len(packed)], dtype="<u8").tobytes()
    return base64.b64encode(header).decode("ascii") + base64.b64encode(packed).decode("ascii")


def _array(name: str, values: np.ndarray) -> str:
    return f'<DataArray type="Float64" Name="{name}" format="binary">{_encoded(values)}</DataArray>\n'


def kymograph_xml(
    strains: Sequence[float],
    times: Sequence[float],
    y_centres: np.ndarray,
    fields: Mapping[str, np.ndarray],
    run_frames: int | None = None,
    scale: float = 1.0,
) -> str:
    """The ``.vtr`` text of fields ``fields[name][k, j]`` (frame ``k``, cell ``j``), x the
    strains times ``scale``."""
    strain = np.asarray(strains, dtype=np.float64)
    y = np.asarray(y_centres, dtype=np.float64)
    nx, ny = strain.size, y.size
    if nx < 1 or ny < 1:
        raise ValueError("a kymograph needs at least one frame and one cell")
    if not (math.isfinite(scale) and scale > 0.0):
        raise ValueError(f"a kymograph's strain scale must be positive and finite, got {scale!r}")
    extent = f"0 {nx - 1} 0 {ny - 1} 0 0"
    parts = [
        '<?xml version="1.0"?>\n',
        '<VTKFile type="RectilinearGrid" version="1.0" byte_order="LittleEndian" '
        'header_type="UInt64" compressor="vtkZLibDataCompressor">\n',
        f'<RectilinearGrid WholeExtent="{extent}">\n<FieldData>\n',
        f'<DataArray type="Int64" Name="run_frames" NumberOfTuples="1" format="ascii">'
        f"{nx if run_frames is None else int(run_frames)}</DataArray>\n",
        f'<DataArray type="Float64" Name="strain_scale" NumberOfTuples="1" format="ascii">{float(scale)!r}'
        "</DataArray>\n",
        f'</FieldData>\n<Piece Extent="{extent}">\n<PointData Scalars="chi">\n',
    ]
    for name, values in (("strain", strain), ("time", times)):
        column = np.broadcast_to(np.asarray(values, dtype=np.float64), (ny, nx))
        parts.append(_array(name, column.ravel()))
    for name, values in fields.items():
        grid = np.asarray(values, dtype=np.float64)
        if grid.shape != (nx, ny):
            raise ValueError(f"kymograph field {name!r} has shape {grid.shape}, expected {(nx, ny)}")
        parts.append(_array(name, grid.T.ravel()))  # x (strain) fastest
    parts += [
        "</PointData>\n<CellData>\n</CellData>\n<Coordinates>\n",
        _array("x", strain * scale),
        _array("y", y),
        _array("z", np.zeros(1)),
        "</Coordinates>\n</Piece>\n</RectilinearGrid>\n</VTKFile>\n",
    ]
    return "".join(parts)


def read_frame(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, float]]:
    """``(y_faces, cell arrays, field data)`` of one frame file (a strip or, from older runs, a
    line mesh: its first N + 1 points are the faces); ``ValueError`` if it is missing, a link
    or not a readable frame (:func:`~shearband.io.vtk.read_vtu`)."""
    mesh = read_vtu(path)
    try:
        n_cells = len(mesh.cells[0].data)
        faces = np.asarray(mesh.points[: n_cells + 1, 1], dtype=np.float64)
        cells = {k: np.asarray(v[0], dtype=np.float64) for k, v in mesh.cell_data.items()}
        scalars = {k: float(np.asarray(v).ravel()[0]) for k, v in mesh.field_data.items()}
    except (IndexError, TypeError, ValueError) as exc:
        raise ValueError(f"{path} is not a frame file of a run ({type(exc).__name__}: {exc})") from None
    return faces, cells, scalars


def columns(n_frames: int, n_cells: int) -> list[int]:
    """The frames a kymograph of ``n_frames`` frames of ``n_cells`` cells holds: every one, or,
    past :data:`MAX_VALUES` values per array, as many as fit, evenly spread, first and last kept."""
    most = max(2, MAX_VALUES // max(int(n_cells), 1))
    if n_frames <= most:
        return list(range(n_frames))
    return sorted({int(round(k)) for k in np.linspace(0, n_frames - 1, most)})


def kymograph_text(source: RecordSource, count: int) -> str:
    """The ``.vtr`` text of the first ``count`` records of ``source`` (:func:`columns` of them)."""
    layout = source.layout
    picks = columns(count, layout.cells)
    values = source.values(count)
    strains = [float(values[k]["strain"]) for k in picks]
    times = [float(values[k]["time"]) for k in picks]
    fields = {name: source.rows(name, picks) for name in KYMOGRAPH_FIELDS}
    thickness = float(layout.y_faces[-1] - layout.y_faces[0])
    return kymograph_xml(strains, times, layout.y_centres, fields, count, strain_scale(strains, thickness))


def write_kymograph(run_dir: Path, source: RecordSource | None = None, count: int | None = None) -> Path | None:
    """Write ``run_dir/kymograph.vtr`` from the first ``count`` records of ``source`` (None: it has none).

    By default ``source`` is the run's ``fields.nc`` and ``count`` the frames
    ``fields.pvd`` lists (every record if there is no index).  Raises
    ``ValueError`` if the store is missing or unreadable, ``OSError`` if the write fails.
    """
    from .netcdf import FieldsDataset

    run_dir = Path(run_dir)
    if source is None:
        source = FieldsDataset.existing(run_dir / FIELDS_NC)
        if count is None:
            try:
                count = min(len(read_pvd(run_dir / PVD)[0]), source.records)
            except FileNotFoundError:
                count = source.records
    if count is None or count <= 0:
        return None
    target = run_dir / KYMOGRAPH
    atomic.atomic_write_text(target, kymograph_text(source, count), follow=False)
    return target


_FRAMES_RE = re.compile(r'<DataArray type="Int64" Name="run_frames" NumberOfTuples="1" format="ascii">(\d+)<')
_SCALE_RE = re.compile(r'<DataArray type="Float64" Name="strain_scale" NumberOfTuples="1" format="ascii">([^<]+)<')


def _head(path: Path) -> str:
    """The first bytes of ``path`` as text ("" if it cannot be read; not followed if a link)."""
    try:
        fd = atomic.open_own(path)
    except OSError:
        return ""
    try:
        return os.pread(fd, 1024, 0).decode("ascii", "replace")
    finally:
        os.close(fd)


def kymograph_frames(path: Path) -> int | None:
    """How many frames of its run ``kymograph.vtr`` was made of (None: no such file of ours)."""
    match = _FRAMES_RE.search(_head(path))
    return int(match[1]) if match else None


def kymograph_scale(path: Path) -> float | None:
    """The ``strain_scale`` of ``kymograph.vtr`` (its ``x = strain_scale * strain``; None: no such
    file of ours)."""
    match = _SCALE_RE.search(_head(path))
    try:
        return float(match[1]) if match else None
    except ValueError:
        return None


class KymographWriter:
    """``kymograph.vtr`` as an export of the store: written when the run ends (:meth:`finish`) from
    the records the run made, and by :meth:`sync` when it is not, byte for byte, the kymograph
    of the records counted."""

    at_end = True
    key = "kymograph"

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / KYMOGRAPH

    def sync(self, source: RecordSource, count: int, force: bool = False, known: Any = None) -> list[str]:
        if count <= 0:
            return []
        text = kymograph_text(source, count)
        if not force and kymograph_frames(self.path) == count:
            try:
                if atomic.read_own_bytes(self.path) == text.encode("utf-8"):
                    return []
            except OSError:
                pass
        atomic.remove_temp_files(self.path.parent, [KYMOGRAPH])
        atomic.atomic_write_text(self.path, text, follow=False)
        return [KYMOGRAPH]

    def append(self, record: Record) -> None:
        """A record changes nothing before the run ends."""

    def finish(self, source: RecordSource, count: int) -> None:
        write_kymograph(self.path.parent, source, count)

    def state(self) -> None:
        """Nothing: :meth:`sync` compares the whole file with the records' kymograph."""


def _decoded(text: str) -> np.ndarray:
    """The float64 values of one compressed inline binary array (as :func:`_encoded` writes it)."""
    text = text.strip()
    header = np.frombuffer(base64.b64decode(text[:44]), dtype="<u8")  # 4 UInt64: 32 bytes, 44 chars
    raw = zlib.decompress(base64.b64decode(text[44:]))
    if header[0] != 1 or len(raw) != int(header[1]):
        raise ValueError("unexpected kymograph array layout")
    return np.frombuffer(raw, dtype="<f8").copy()


def read_kymograph(path: Path) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], int]:
    """``(strains, y_centres, fields, run_frames)`` of a ``kymograph.vtr`` this module wrote;
    ``fields[name][k, j]`` is cell ``j`` of column ``k`` (the point arrays but ``strain``).
    ``ValueError`` if it is not one."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    try:
        root = ET.fromstring(atomic.read_own_text(path))
        coords = [_decoded(a.text or "") for a in root.iter("Coordinates") for a in a.iter("DataArray")]
        nx, y = coords[0].size, coords[1]
        fields = {
            a.get("Name", ""): _decoded(a.text or "").reshape(y.size, nx).T
            for p in root.iter("PointData")
            for a in p.iter("DataArray")
        }
        strains = fields.pop("strain")[:, 0].copy()
        run_frames = int(next(a for a in root.iter("DataArray") if a.get("Name") == "run_frames").text or 0)
    except (ET.ParseError, UnicodeDecodeError, IndexError, KeyError, StopIteration, ValueError, zlib.error) as exc:
        raise ValueError(f"{path} is not a kymograph this version wrote ({type(exc).__name__})") from None
    return strains, y, fields, run_frames
