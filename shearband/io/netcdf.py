"""``fields.nc``: every frame of a run in one self-describing netCDF file (CF-1.10).

Layout (docs/data.md)::

    dimensions:  strain (unlimited: one record per frame), y (cell centres), nv = 2
    coordinates: strain(strain), y(y) with bounds y_bounds(y, nv)
    fields:      chi(strain, y), q(strain, y), ...   the frame's cell fields
    scalars:     time(strain), stress(strain), ...   the history columns
    attributes:  Conventions = "CF-1.10", the resolved case (JSON) and its key scalars

What a record holds and how its bytes lie (:class:`Layout`, the dataset's
definition, packing a record) is :mod:`shearband.io.netcdf_records`.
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
from pathlib import Path
from typing import Any

import numpy as np

from . import atomic
from .netcdf_records import Layout, define, pack, put

#: The netCDF format of ``fields.nc``.
FORMAT = "NETCDF3_64BIT_OFFSET"
#: The first bytes of such a file, and where its record count (big-endian int32) sits.
MAGIC = b"CDF\x02"
NUMRECS = slice(4, 8)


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


def _made(path: Path, layout: Layout, records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]) -> int:
    """Write a whole file with ``records`` at ``path``; returns its size."""
    ds = netcdf4_module().Dataset(path, "w", format=FORMAT)
    try:
        define(ds, layout)
        for index, (values, fields) in enumerate(records):
            put(ds, layout, index, values, fields)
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


def _in_memory(
    layout: Layout, records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]] = ()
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
    where :func:`~shearband.io.netcdf_records.pack` of those values over the first marker record gives that record byte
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
    first = data[end : end + size]
    packed = pack(layout, first, *probe) if layout.record_size == size else None
    template = first if packed == data[found[1] : found[1] + size] else None
    return data[: NUMRECS.start] + len(records).to_bytes(4, "big") + data[NUMRECS.stop : end], begin, size, template


def _blank_count(data: bytes) -> bytes:
    """``data`` (a file's first bytes) with its record count read as zero."""
    return data[: NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop :]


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

    def _install(
        self, path: Path, layout: Layout, records: Sequence[tuple[Mapping[str, Any], Mapping[str, np.ndarray]]]
    ) -> None:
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
        (:func:`~shearband.io.netcdf_records.pack`, where :func:`_in_memory` found it gives the library's
        bytes), else through the library, which may write the page that holds
        the record whole and pad the file to the page's end (the file is cut
        back to its last record).  The bytes before the record are not
        changed; ``OSError`` (naming the file) if the file cannot be written
        or did not grow by one record.
        """
        start = self.begin + self.records * self.record_size
        end = start + self.record_size
        packed = None if self._template is None else pack(self.layout, self._template, values, fields)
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
                raise OSError(
                    errno.EIO,
                    f"did not grow by one record ({length - start} bytes, not {self.record_size})",
                    str(self.path),
                )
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
                put(ds, self.layout, self.records, values, fields)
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
        raise ValueError(
            f"{path} is shorter than the {records} records the checkpoint counts"
            if data.startswith(MAGIC)
            else f"{path} is not a netCDF-3 64-bit offset file"
        )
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
