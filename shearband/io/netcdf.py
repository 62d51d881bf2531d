"""``fields.nc``: every frame of a run in one self-describing netCDF file (CF-1.10).

Layout (docs/data.md)::

    dimensions:  strain (unlimited: one record per frame), y (cell centres), nv = 2
    coordinates: strain(strain), y(y) with bounds y_bounds(y, nv)
    fields:      chi(strain, y), q(strain, y), ...   the frame's cell fields
    scalars:     time(strain), stress(strain), ...   the history columns
    attributes:  Conventions = "CF-1.10", the resolved case (JSON) and its key scalars

Every variable has ``units`` and ``long_name`` from :mod:`shearband.io.units`;
a float with no value is NaN (``_FillValue = NaN``), a boolean column is
``int8`` with ``flag_values`` (xarray reads it back as bool).

Format and crash safety
-----------------------
The file is netCDF-3 64-bit offset (``NETCDF3_64BIT_OFFSET``), written
through the netCDF4 library.  Its layout is fixed by the format: the header
(written once, when the file is made), then the fixed variables, then one
record per frame, each of the same size, appended at the end of the file.
After the header is written, appending a record changes only the end of the
file and the header's record count (4 bytes at offset 4).  So:

* a new file (header, ``y``, no record) is made aside and installed
  atomically (:func:`shearband.io.atomic.atomic_write_bytes`);
* :meth:`FieldsDataset.append` writes one record at the end and the record
  count, and fsyncs: O(1) per frame, the bytes before the record unchanged.
  It packs the record's bytes itself where a record the library wrote when
  the file was made shows it packs them as the library does (about 1 ms a
  frame instead of about 12 through the library at N = 200); else the
  library writes it, and any padding it writes past the record is cut;
* :meth:`FieldsDataset.digest` is ``[records, begin, record size, crc32]``,
  the CRC-32 of the file's bytes up to its last record with the record count
  read as zero, kept as a running value (each record is read back once), which
  a checkpoint records after the record is durable;
* :meth:`FieldsDataset.reopen` (a resume) checks the file's first
  ``n_frames`` records against that digest and cuts it there in place (the
  file truncated, the record count set): a record torn by a kill, or records
  written after the checkpoint, go.  A file that does not match (missing,
  torn inside what the checkpoint counts, edited) is refused
  (:func:`check_fields`, ``ValueError``), and nothing is written.

The records kept are byte for byte those first written, so a resumed run's
file equals an uninterrupted run's.
"""
from __future__ import annotations

import errno
import os
import tempfile
import warnings
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic
from .units import COORDINATES, attributes

#: The netCDF format of ``fields.nc``.
FORMAT = "NETCDF3_64BIT_OFFSET"
#: The first bytes of such a file, and where its record count (big-endian int32) sits.
MAGIC = b"CDF\x02"
NUMRECS = slice(4, 8)
#: Integer columns that may outgrow int32 (written as float64, exact to 2**53).
LARGE_COUNTS = frozenset({"steps"})


def netcdf4_module() -> Any:
    """The netCDF4 module, imported without numpy's binary-compatibility warning.

    Its extension modules (netCDF4, cftime) built against another numpy warn
    "numpy.ndarray size changed" on import, which numpy itself ignores by
    default but a run's strict arithmetic (warnings as errors) would turn into
    a failure of the run's first frame.
    """
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="numpy.ndarray size changed", category=RuntimeWarning)
        import netCDF4
    return netCDF4


def column_kind(name: str, value: Any) -> str:
    """The netCDF type of a column from one of its values: ``i1`` (bool), ``i4`` (int), ``f8``."""
    if isinstance(value, (bool, np.bool_)):
        return "i1"
    if isinstance(value, (int, np.integer)) and name not in LARGE_COUNTS:
        return "i4"
    return "f8"


@dataclass(frozen=True)
class Layout:
    """What ``fields.nc`` holds: the cell faces, the field names, the columns and their types,
    the global attributes.  ``columns`` maps each per-frame column (``strain`` included) to
    its type (:func:`column_kind`)."""

    y_faces: np.ndarray
    fields: tuple[str, ...]
    columns: dict[str, str]
    attributes: dict[str, Any] = field(default_factory=dict)

    @property
    def cells(self) -> int:
        return int(self.y_faces.size - 1)


def _define(ds: Any, layout: Layout) -> None:
    """Dimensions, variables and attributes of a new dataset (``strain`` first: the coordinate)."""
    ds.set_fill_off()
    for key, value in {"Conventions": "CF-1.10", **layout.attributes}.items():
        ds.setncattr(key, value)
    ds.createDimension("strain", None)
    ds.createDimension("y", layout.cells)
    ds.createDimension("nv", 2)
    strain = ds.createVariable("strain", "f8", ("strain",))
    strain.setncatts({**attributes("strain"), "axis": "T"})
    y = ds.createVariable("y", "f8", ("y",))
    y.setncatts({**attributes("y"), "axis": "Y", "bounds": "y_bounds"})
    ds.createVariable("y_bounds", "f8", ("y", "nv")).setncatts({"units": COORDINATES["y_bounds"].units})
    for name in layout.fields:
        ds.createVariable(name, "f8", ("strain", "y"), fill_value=np.nan).setncatts(attributes(name))
    for name, kind in layout.columns.items():
        if name == "strain":
            continue
        var = ds.createVariable(name, kind, ("strain",), fill_value=np.nan if kind == "f8" else None)
        extra: dict[str, Any] = {}
        if kind == "i1":
            extra = {"flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true",
                     "dtype": "bool"}
        var.setncatts({**attributes(name), **extra})
    faces = np.asarray(layout.y_faces, dtype=np.float64)
    y[:] = 0.5 * (faces[:-1] + faces[1:])
    ds["y_bounds"][:] = np.column_stack([faces[:-1], faces[1:]])


def _column_value(layout: Layout, name: str, kind: str, values: Mapping[str, Any]) -> np.ndarray:
    """Column ``name`` of a record as a 0-d array of its type (missing: NaN, or 0 for an integer)."""
    value = values.get(name)
    if value is None:
        value = np.nan if kind == "f8" else 0
    number = np.asarray(value, dtype=np.float64 if kind == "f8" else None)
    if kind != "f8" and not np.all(np.isfinite(number)):
        raise ValueError(f"column {name!r} is an integer column, got {value!r}")
    return number.astype(kind)


def _field_value(layout: Layout, name: str, fields: Mapping[str, np.ndarray]) -> np.ndarray:
    array = np.asarray(fields[name], dtype=np.float64)
    if array.shape != (layout.cells,):
        raise ValueError(f"field {name!r} has shape {array.shape}, expected ({layout.cells},)")
    return array


def _put(ds: Any, layout: Layout, index: int, values: Mapping[str, Any],
         fields: Mapping[str, np.ndarray]) -> None:
    """Record ``index``: every column and field, through the library."""
    for name, kind in layout.columns.items():
        ds[name][index] = _column_value(layout, name, kind, values)
    for name in layout.fields:
        ds[name][index, :] = _field_value(layout, name, fields)


def _slots(layout: Layout) -> tuple[list[tuple[str, str, int]], int]:
    """``(name, type, offset)`` of every record variable within a record, and the record's size.

    netCDF-3 lays a record out as its record variables in the order they were
    defined (:func:`_define`: ``strain``, the fields, the other columns), each
    padded to 4 bytes.  :func:`_in_memory` checks this against a record the
    library wrote before it is relied on.
    """
    order = [("strain", layout.columns["strain"], 1), *((n, "f8", layout.cells) for n in layout.fields),
             *((n, k, 1) for n, k in layout.columns.items() if n != "strain")]
    slots, offset = [], 0
    for name, kind, count in order:
        slots.append((name, kind, offset))
        offset += -(-np.dtype(kind).itemsize * count // 4) * 4
    return slots, offset


def _pack(layout: Layout, template: bytes, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> bytes:
    """One record's bytes, written here (big-endian, as the library would) over ``template``
    (a record the library wrote: it supplies the padding)."""
    out = bytearray(template)
    for name, kind, offset in _slots(layout)[0]:
        value = _field_value(layout, name, fields) if name in layout.fields else \
            _column_value(layout, name, kind, values)
        data = value.astype(np.dtype(kind).newbyteorder(">")).tobytes()
        out[offset: offset + len(data)] = data
    return bytes(out)


def _made(path: Path, layout: Layout,
          records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]) -> int:
    """Write a whole file with ``records`` at ``path``; returns its size."""
    ds = netcdf4_module().Dataset(path, "w", format=FORMAT)
    try:
        _define(ds, layout)
        for index, (values, fields) in enumerate(records):
            _put(ds, layout, index, values, fields)
    finally:
        ds.close()
    return path.stat().st_size


#: Strains of two marker records, whose big-endian bytes occur nowhere else in a file: where
#: they lie is where the records begin and how long one is.
_MARKERS = (-1.2345678901234567e-300, -7.654321098765433e-299)


def _probe(layout: Layout) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """A record with a different value in every variable (the second marker record)."""
    values: dict[str, Any] = {"strain": _MARKERS[1]}
    for i, (name, kind) in enumerate(layout.columns.items()):
        if name != "strain":
            values[name] = bool(i % 2) if kind == "i1" else (i + 1 if kind == "i4" else i + 1.5)
    return values, {name: np.full(layout.cells, j + 1.25) for j, name in enumerate(layout.fields)}


def _in_memory(layout: Layout, records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]] = ()
               ) -> tuple[bytes, int, int, bytes | None]:
    """``(bytes, begin, record size, template)`` of a whole ``fields.nc`` with ``records``,
    made in a private temporary directory (the library's in-memory files keep their buffer's size).

    The file is made with two marker records after ``records``: ``strain``, the first record
    variable, holds :data:`_MARKERS`, whose bytes are searched for, which tells where the
    records begin and how long one is.  The file sizes would not: the library may end a file
    short of where its records begin (it aligns the record section) or pad it past its last
    record (to a page's end, with a header of some kilobytes).  The bytes returned end at the
    last of ``records``, the record count in the header set to theirs.

    The second marker record holds a different value in every variable (:func:`_probe`):
    where :func:`_pack` of those values over the first marker record gives that record byte
    for byte, ``template`` is the first marker record, and records are appended without the
    library; else it is None (the library writes each record).
    """
    blank = {name: np.full(layout.cells, np.nan) for name in layout.fields}
    probe = _probe(layout)
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / "fields.nc"
        _made(path, layout, [*records, ({"strain": _MARKERS[0]}, blank), probe])
        data = path.read_bytes()
    found = [data.find(np.array(m, dtype=">f8").tobytes()) for m in _MARKERS]
    size = found[1] - found[0]
    begin = found[0] - len(records) * size
    if found[0] < 0 or size <= 0 or begin <= NUMRECS.stop:
        raise RuntimeError(f"fields.nc: unexpected layout ({len(data)} bytes, records of {size} from {begin})")
    end = found[0]
    first = data[end: end + size]
    packed = _pack(layout, first, *probe) if _slots(layout)[1] == size else None
    template = first if packed == data[found[1]: found[1] + size] else None
    return data[:NUMRECS.start] + len(records).to_bytes(4, "big") + data[NUMRECS.stop:end], begin, size, template


def _blank_count(data: bytes) -> bytes:
    """``data`` (a file's first bytes) with its record count read as zero."""
    return data[:NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop:]


def _io_error(exc: Exception, path: Path) -> OSError:
    """A netCDF library error as an ``OSError`` naming ``path`` (so the run stops as an I/O error)."""
    if isinstance(exc, OSError) and exc.errno and exc.errno > 0:
        return type(exc)(exc.errno, exc.strerror or str(exc), str(path))
    return OSError(errno.EIO, f"netCDF: {exc}", str(path))


class FieldsDataset:
    """Write ``fields.nc``: a new file with no record, then one record per frame.

    ``FieldsDataset(path, layout)`` makes the file (atomically, replacing any
    file there); :meth:`reopen` continues a resumed run's.
    """

    def __init__(self, path: Path, layout: Layout):
        self._install(Path(path), layout, [])

    def _install(self, path: Path, layout: Layout,
                 records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]) -> None:
        data, self.begin, self.record_size, self._template = _in_memory(layout, records)
        atomic.atomic_write_bytes(path, data, follow=False)
        self.path, self.layout, self.records = path, layout, len(records)
        self._crc = zlib.crc32(_blank_count(data))

    @classmethod
    def reopen(cls, path: Path, layout: Layout, n_frames: int, digest: Any) -> FieldsDataset:
        """Continue ``path`` after its first ``n_frames`` records, cut there in place.

        ``digest`` is :meth:`digest` as a checkpoint recorded it after those
        records.  Raises ``ValueError`` if the file's header and records up to
        there are not byte for byte what was written (or ``n_frames`` differs
        from the digest's); nothing is written then.
        """
        path = Path(path)
        records, begin, size, crc = check_fields(path, n_frames, digest)
        end = begin + records * size
        fd = atomic.open_own(path, os.O_WRONLY)
        try:
            os.ftruncate(fd, end)
            os.pwrite(fd, records.to_bytes(4, "big"), NUMRECS.start)
            os.fsync(fd)
        except OSError as exc:
            raise atomic.named(exc, path) from None
        finally:
            os.close(fd)
        self = cls.__new__(cls)
        self.path, self.layout, self.records = path, layout, records
        self.begin, self.record_size, self._crc = begin, size, crc
        _, begin_new, size_new, template = _in_memory(layout)
        self._template = template if (begin_new, size_new) == (begin, size) else None
        return self

    def digest(self) -> np.ndarray:
        """``[records, begin, record size, crc32]`` of the file so far (int64; see :func:`check_fields`)."""
        return np.array([self.records, self.begin, self.record_size, self._crc], dtype=np.int64)

    def append(self, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> None:
        """Append one record (a frame's columns and fields) at the end of the file, durably.

        The record's bytes are packed here and written with the record count
        (:func:`_pack`, where :func:`_in_memory` found it gives the library's
        bytes), else through the library, which may write the page that holds
        the record whole and pad the file to the page's end (the file is cut
        back to its last record).  The bytes before the record are not
        changed; ``OSError`` (naming the file) if the file cannot be written
        or did not grow by one record.
        """
        start = self.begin + self.records * self.record_size
        end = start + self.record_size
        packed = None if self._template is None else _pack(self.layout, self._template, values, fields)
        fd = atomic.open_own(self.path, os.O_RDWR)  # a regular file, not a link
        try:
            if packed is None:
                self._library_append(values, fields)
            else:
                try:
                    os.pwrite(fd, packed, start)
                    os.pwrite(fd, (self.records + 1).to_bytes(4, "big"), NUMRECS.start)
                except OSError as exc:
                    raise atomic.named(exc, self.path) from None
            length = os.fstat(fd).st_size
            if length < end:
                raise OSError(errno.EIO, f"did not grow by one record ({length - start} bytes, not "
                              f"{self.record_size})", str(self.path))
            if length > end:
                os.ftruncate(fd, end)
            os.fsync(fd)
            record = packed if packed is not None else os.pread(fd, self.record_size, start)
        finally:
            os.close(fd)
        self._crc = zlib.crc32(record, self._crc)
        self.records += 1

    def _library_append(self, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> None:
        netcdf4 = netcdf4_module()
        try:
            ds = netcdf4.Dataset(self.path, "a")
        except (OSError, RuntimeError) as exc:
            raise _io_error(exc, self.path) from None
        try:
            try:
                ds.set_fill_off()
                _put(ds, self.layout, self.records, values, fields)
            finally:
                ds.close()
        except (OSError, RuntimeError) as exc:
            raise _io_error(exc, self.path) from None


def check_fields(path: Path, n_frames: int, digest: Any) -> tuple[int, int, int, int]:
    """Check, writing nothing, that ``path`` starts with the ``n_frames`` records ``digest`` counts.

    Returns ``(records, begin, record size, crc32)``; ``ValueError`` naming
    what differs (no digest, another count, a file shorter, not netCDF-3 or
    not byte for byte what was written, the record count aside).
    """
    if digest is None:
        raise ValueError(f"{path}: the checkpoint records no digest of it")
    records, begin, size, crc = (int(v) for v in np.asarray(digest).ravel()[:4])
    if records != n_frames:
        raise ValueError(f"{path}: the checkpoint's digest counts {records} records, not {n_frames}")
    end = begin + records * size
    try:
        fd = atomic.open_own(path)
    except FileNotFoundError:
        raise ValueError(f"{path} is missing") from None
    except OSError as exc:
        raise ValueError(f"{path} is not readable ({exc.strerror or exc})") from None
    try:
        data = os.pread(fd, end, 0) if end > 0 else b""
    finally:
        os.close(fd)
    if len(data) < end or not data.startswith(MAGIC):
        raise ValueError(f"{path} is shorter than the {records} records the checkpoint counts"
                         if data.startswith(MAGIC) else f"{path} is not a netCDF-3 64-bit offset file")
    if zlib.crc32(_blank_count(data)) != crc:
        raise ValueError(f"{path}: its first {records} records are not the ones the run wrote")
    return records, begin, size, crc


def read_fields(path: Path) -> dict[str, np.ndarray]:
    """Every variable of ``fields.nc`` as a numpy array (masked values as NaN), read with netCDF4.

    ``OSError``/``ValueError`` if the file is missing or not netCDF.
    """
    try:
        ds = netcdf4_module().Dataset(Path(path), "r")
    except (OSError, RuntimeError) as exc:
        raise ValueError(f"{path} is not a readable netCDF file ({exc})") from None
    try:
        ds.set_auto_mask(False)
        return {name: np.array(var[...]) for name, var in ds.variables.items()}
    finally:
        ds.close()
