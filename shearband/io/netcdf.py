"""``fields.nc``: the store of a run, every frame in one self-describing netCDF file (CF-1.10).

Layout (docs/data.md)::

    dimensions:  strain (unlimited: one record per frame), y (cell centres), nv = 2
    coordinates: strain(strain), y(y) with bounds y_bounds(y, nv)
    fields:      chi(strain, y), q(strain, y), ...   the frame's cell fields
    scalars:     time(strain), stress(strain), ...   the history columns
    attributes:  Conventions = "CF-1.10", history, references, the resolved case (JSON) and its
                 key scalars

What a record holds is :class:`~shearband.io.record.Layout` and
:class:`~shearband.io.record.Record`.  Every variable has ``long_name``,
``units`` (UDUNITS; ``model_units`` names the model's scale) and ``comment``
from :mod:`shearband.io.units`; a float with no value is NaN (``_FillValue =
NaN``), a boolean column is ``int8`` with ``flag_values`` (xarray reads it
back as bool).

Format and crash safety
-----------------------
netCDF-3 64-bit offset (``NETCDF3_64BIT_OFFSET``): the header, the fixed
variables, then one record per frame, each of the same size, at the end of
the file.  The netCDF4 library makes the file (its header and fixed
variables, in a private temporary directory); a record is appended as the
bytes the library lays out for it (:func:`record_bytes`: each variable's
values big-endian, padded to 4 bytes), checked against the library's own
records each time a file is made or continued.  The library does not append
to ``fields.nc`` itself: it raises the record count with no sync after the
data, and a write it cannot finish (a full disk) leaves its dataset unable
to close, which crashes the process when the dataset is collected.

* A new file (header, ``y``, no record) is made aside and installed atomically.
* :meth:`FieldsDataset.append` writes the record's bytes at the end of the
  file and fsyncs them, and only then raises the header's record count (4
  bytes) and fsyncs again: a reader never sees a count that covers a record
  not wholly on disk.  A failed append (a full disk, the file size limit) is
  undone: the file is cut back to its records, the count unchanged.
* :meth:`FieldsDataset.digest`, ``[records, begin, record size, crc32]``
  (the CRC-32 of the file up to its last record, the count read as zero), is
  what a checkpoint records; :meth:`FieldsDataset.reopen` (a resume) checks
  the file against it (:func:`check_fields`: ``ValueError``, nothing written,
  if it differs) and cuts what came after.  The records kept are byte for byte
  those first written, so a resumed run's file equals an uninterrupted run's.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
import warnings
import zlib
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from . import atomic
from .record import LEAD, Layout, Record, make_record
from .units import attributes

__all__ = ["FORMAT", "NUMRECS", "FieldsDataset", "Layout", "check_fields", "netcdf4_module", "read_fields"]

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


#: The paper the model follows (docs/model.md), the ``references`` of every file a run writes.
REFERENCES = (
    "C. K. C. Lieou, A. E. Elbanna, J. S. Langer and J. M. Carlson, Shear flow of angular grains: "
    "acoustic effects and non-monotonic rate dependence of volume, Phys. Rev. E 90, 032204 (2014), "
    "doi:10.1103/PhysRevE.90.032204; the model as solved: shearband's docs/model.md"
)
#: The global attributes :func:`define` writes before a layout's own.
GLOBALS = {
    "Conventions": "CF-1.10",
    "history": f"shearband {__version__}: shearband run, one record per frame as the run went",
    "references": REFERENCES,
}


def define(ds: Any, layout: Layout) -> None:
    """Dimensions, variables and attributes of a new dataset (``strain`` first: the coordinate).

    CF-1.10: ``strain`` and ``y`` are plain coordinates (no ``axis``: the
    strain is no time, the layer's ``y`` no latitude), ``y_bounds`` their
    boundary variable (no attribute of its own: ``y``'s are its), every other variable has the
    attributes of :func:`~shearband.io.units.attributes`.
    """
    ds.set_fill_off()
    for key, value in {**GLOBALS, **layout.attributes}.items():
        ds.setncattr(key, value)
    ds.createDimension("strain", None)
    ds.createDimension("y", layout.cells)
    ds.createDimension("nv", 2)
    strain = ds.createVariable("strain", layout.columns["strain"], ("strain",))
    strain.setncatts(attributes("strain"))
    y = ds.createVariable("y", "f8", ("y",))
    y.setncatts({**attributes("y"), "bounds": "y_bounds"})
    ds.createVariable("y_bounds", "f8", ("y", "nv"))
    for name in layout.fields:
        ds.createVariable(name, "f8", ("strain", "y"), fill_value=np.nan).setncatts(attributes(name))
    for name, kind in layout.columns.items():
        if name == "strain":
            continue
        var = ds.createVariable(name, kind, ("strain",), fill_value=np.nan if kind == "f8" else None)
        extra: dict[str, Any] = {}
        if kind == "i1":
            extra = {"flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true", "dtype": "bool"}
        var.setncatts({**attributes(name), **extra})
    faces = np.asarray(layout.y_faces, dtype=np.float64)
    y[:] = 0.5 * (faces[:-1] + faces[1:])
    ds["y_bounds"][:] = np.column_stack([faces[:-1], faces[1:]])


def put(ds: Any, layout: Layout, index: int, record: Record) -> None:
    """Record ``index``: every column and field, through the library."""
    for name, kind in layout.columns.items():
        ds[name][index] = np.asarray(record.values[name], dtype=np.float64 if kind == "f8" else None).astype(kind)
    for name in layout.fields:
        ds[name][index, :] = record.fields[name]


def record_variables(layout: Layout) -> tuple[str, ...]:
    """The record variables of ``fields.nc`` in the order :func:`define` makes them (the order
    of their values in a record): ``strain``, the fields, the other columns."""
    return ("strain", *layout.fields, *(name for name in layout.columns if name != "strain"))


def record_bytes(layout: Layout, record: Record) -> bytes:
    """``record`` as it lies in ``fields.nc``: each record variable's values in
    :func:`record_variables` order, big-endian, padded with zeros to 4 bytes (netCDF-3).

    :func:`_made` checks these bytes against the library's own record of the
    same values each time a file is made or continued (but for the padding,
    which the library leaves as its buffer held it: zeros here, so that a
    file's bytes depend on its values alone).
    """
    parts = []
    for name in record_variables(layout):
        if name in layout.columns:
            kind = layout.columns[name]
            value = np.asarray(record.values[name], dtype=np.float64 if kind == "f8" else None).astype(kind)
            data = value.astype(f">{kind}").tobytes()
        else:
            data = np.asarray(record.fields[name], dtype=">f8").tobytes()
        parts.append(data + bytes(-len(data) % 4))
    return b"".join(parts)


def _padding(layout: Layout) -> list[tuple[int, int]]:
    """Where a record's padding lies: ``(start, end)`` of each, from the record's first byte."""
    spans, offset = [], 0
    for name in record_variables(layout):
        size = np.dtype(layout.columns.get(name, "f8")).itemsize * (1 if name in layout.columns else layout.cells)
        offset += size
        if size % 4:
            spans.append((offset, offset + (-size % 4)))
            offset += -size % 4
    return spans


#: Strains of two marker records, whose big-endian bytes occur nowhere else in a file: where
#: they lie is where the records begin and how long one is.
_MARKERS = (-1.2345678901234567e-300, -7.654321098765433e-299)


def _made(layout: Layout) -> tuple[bytes, int, int]:
    """``(bytes, begin, record size)`` of a new ``fields.nc`` of ``layout`` (no record), made by the
    library in a private temporary directory; ``OSError`` if it cannot be made there.

    The file is made with two marker records (``strain``, the first record
    variable, holds :data:`_MARKERS`), whose bytes are searched for: that tells
    where the records begin and how long one is, which the file's size would
    not (the library may end a file short of where its records begin, or pad
    it to a page).  Both must be the bytes :func:`record_bytes` makes of the
    same values, so a record appended is what the library would write.  The
    bytes returned end where the records begin.
    """
    blank = {name: np.full(layout.cells, np.nan) for name in layout.fields}
    markers = [make_record(layout, {"strain": strain}, blank) for strain in _MARKERS]
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / "fields.nc"
        ds = netcdf4_module().Dataset(path, "w", format=FORMAT)
        try:
            define(ds, layout)
            for index, marker in enumerate(markers):
                put(ds, layout, index, marker)
        except (OSError, RuntimeError) as exc:
            _abandon(ds)
            raise _io_error(exc) from None
        try:
            ds.close()
        except (OSError, RuntimeError) as exc:
            _abandon(ds)
            raise _io_error(exc) from None
        data = path.read_bytes()
    found = [data.find(np.array(m, dtype=">f8").tobytes()) for m in _MARKERS]
    begin, size = found[0], found[1] - found[0]
    if begin <= NUMRECS.stop or size != layout.record_size or len(data) < begin + 2 * size:
        raise RuntimeError(f"fields.nc: unexpected layout ({len(data)} bytes, records of {size} from {begin})")
    library = bytearray(data[begin : begin + 2 * size])
    for start, end in _padding(layout):  # (bytes the library leaves as its buffer had them)
        library[start:end] = library[size + start : size + end] = bytes(end - start)
    if bytes(library) != b"".join(record_bytes(layout, m) for m in markers):
        raise RuntimeError("fields.nc: the library lays out a record otherwise than record_bytes")
    return data[: NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop : begin], begin, size


def _abandon(ds: Any) -> None:
    """Give up a dataset whose writes failed: close it if it can be, else mark it closed.

    A close that fails (a full disk, the file size limit) leaves the library's
    state of the file freed; the dataset's finalizer would close it again and
    crash the process, so it is told the file is closed.
    """
    try:
        ds.close()
    except Exception:  # noqa: BLE001 - the write's own error is the one raised
        with contextlib.suppress(Exception):
            type(ds)._isopen.__set__(ds, 0)


def _io_error(exc: Exception) -> OSError:
    """A netCDF library error as an ``OSError`` (its errno kept, else ``EIO``)."""
    if isinstance(exc, OSError) and exc.errno and exc.errno > 0:
        return OSError(exc.errno, exc.strerror or str(exc))
    text = str(exc)
    for code in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):  # (the library gives the C error's text)
        if os.strerror(code) in text:
            return OSError(code, os.strerror(code))
    return OSError(errno.EIO, f"netCDF: {text}")


def _blank_count(data: bytes) -> bytes:
    """``data`` (a file's first bytes) with its record count read as zero."""
    return data[: NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop :]


class FieldsDataset:
    """``fields.nc``: a new file with no record (``FieldsDataset(path, layout)``, replacing any
    file there), then one record per frame (:meth:`append`); :meth:`reopen` continues a
    resumed run's file, :meth:`existing` reads a finished one.  It is also the
    :class:`~shearband.io.record.RecordSource` the exports are written from.
    """

    def __init__(self, path: Path, layout: Layout):
        self.path, self.layout = Path(path), layout
        try:
            data, self.begin, self.record_size = _made(layout)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(self.path)) from None
        atomic.atomic_write_bytes(self.path, data, follow=False)
        self.records, self.writable = 0, True
        self._crc = zlib.crc32(data)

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
        try:
            _, made_begin, made_size = _made(layout)  # (the library's layout, checked against record_bytes)
        except OSError as exc:
            raise OSError(exc.errno, exc.strerror, str(path)) from None
        if (made_begin, made_size) != (begin, size):
            raise ValueError(f"{path}: its records ({size} bytes from {begin}) are not the case's")
        fd = atomic.open_own(path, os.O_WRONLY)
        try:
            _cut(fd, begin + records * size, records)
        except OSError as exc:
            raise atomic.named(exc, path) from None
        finally:
            os.close(fd)
        self = cls.__new__(cls)
        self.path, self.layout, self.records, self.writable = path, layout, records, True
        self.begin, self.record_size, self._crc = begin, size, crc
        return self

    @classmethod
    def existing(cls, path: Path) -> FieldsDataset:
        """The records of an existing ``fields.nc``, to read (its layout from the file itself);
        ``ValueError`` if it is missing or not a ``fields.nc``."""
        path = Path(path)
        with _reading(path) as ds:
            layout = _layout_of(ds, path)
            records = len(ds.dimensions["strain"])
        self = cls.__new__(cls)
        self.path, self.layout, self.records, self.writable = path, layout, records, False
        self.begin = self.record_size = self._crc = -1
        return self

    def digest(self) -> np.ndarray:
        """``[records, begin, record size, crc32]`` of the file so far (int64; see :func:`check_fields`)."""
        return np.array([self.records, self.begin, self.record_size, self._crc], dtype=np.int64)

    def append(self, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> Record:
        """Append one record (a frame's columns and fields) at the end of the file, durably, and
        return it as stored.

        The record's bytes are written and fsynced before the record count is
        raised.  ``ValueError`` (nothing written) if the values do not fit the
        layout; ``OSError`` naming the file (its ``errno`` the cause: ``ENOSPC``,
        ``EFBIG``, ...) if it cannot be written, after which the file is as it
        was before the call.
        """
        if not self.writable:
            raise ValueError(f"{self.path} was opened to be read")
        record = make_record(self.layout, values, fields)
        data = record_bytes(self.layout, record)
        start = self.begin + self.records * self.record_size
        try:
            fd = atomic.open_own(self.path, os.O_RDWR)  # a regular file, not a link
        except OSError as exc:
            raise atomic.named(exc, self.path) from None
        try:
            try:
                atomic.write_all(fd, data, start)
                os.ftruncate(fd, start + len(data))
                os.fsync(fd)  # the record on disk ...
                os.pwrite(fd, (self.records + 1).to_bytes(4, "big"), NUMRECS.start)
                os.fsync(fd)  # ... before the count that covers it
            except OSError as exc:
                with contextlib.suppress(OSError):  # the append undone: the records before it alone
                    _cut(fd, start, self.records)
                raise atomic.named(exc, self.path) from None
        finally:
            os.close(fd)
        self._crc = zlib.crc32(data, self._crc)
        self.records += 1
        return record

    # -- reading (the exports' source) ---------------------------------------------
    def values(self, count: int) -> list[dict[str, Any]]:
        """The columns of the first ``count`` records, typed as :class:`~shearband.io.record.Record` has them."""
        layout = self.layout
        with _reading(self.path) as ds:
            arrays = {name: np.asarray(ds[name][:count]) for name in layout.columns}
        return [{name: layout.typed(name, arrays[name][k]) for name in layout.columns} for k in range(count)]

    def record(self, index: int) -> Record:
        """Record ``index`` as it was stored."""
        layout = self.layout
        with _reading(self.path) as ds:
            values = {name: np.asarray(ds[name][index])[()] for name in layout.columns}
            fields = {name: np.asarray(ds[name][index, :], dtype=np.float64) for name in layout.fields}
        return make_record(layout, values, fields)

    def rows(self, name: str, indices: Sequence[int]) -> np.ndarray:
        """Field ``name`` of the records ``indices`` (ascending), shape ``(len(indices), cells)``."""
        out = np.empty((len(indices), self.layout.cells))
        with _reading(self.path) as ds:
            var = ds[name]
            for row, k in enumerate(indices):
                out[row] = var[k, :]
        return out


def _cut(fd: int, end: int, records: int) -> None:
    """Cut the file ``fd`` at ``end`` with ``records`` counted, durably."""
    os.ftruncate(fd, end)
    os.pwrite(fd, records.to_bytes(4, "big"), NUMRECS.start)
    os.fsync(fd)


@contextmanager
def _reading(path: Path) -> Iterator[Any]:
    """``path`` open to read through the library (values as stored: no masks, NaN stays NaN);
    ``ValueError`` if it is missing or not netCDF, a link included."""
    if atomic.is_link(path) or not path.is_file():
        raise ValueError(f"{path} is missing" if not atomic.is_link(path) else f"{path} is a symbolic link")
    try:
        ds = netcdf4_module().Dataset(path, "r")
    except (OSError, RuntimeError) as exc:
        raise ValueError(f"{path} is not a readable netCDF file ({exc})") from None
    try:
        ds.set_auto_mask(False)
        yield ds
    except (RuntimeError, IndexError, KeyError, OSError) as exc:  # (a file torn or edited inside)
        raise ValueError(f"{path} is not readable as a fields.nc ({type(exc).__name__}: {exc})") from None
    finally:
        ds.close()


def _layout_of(ds: Any, path: Path) -> Layout:
    """The layout of an open ``fields.nc`` (its columns in :data:`~shearband.io.record.LEAD` order first)."""
    try:
        bounds = np.asarray(ds["y_bounds"][:], dtype=np.float64)
        per_frame = [n for n, v in ds.variables.items() if v.dimensions == ("strain",)]
        fields = tuple(n for n, v in ds.variables.items() if v.dimensions == ("strain", "y"))
    except (KeyError, IndexError) as exc:
        raise ValueError(f"{path} is not a fields.nc of shearband ({exc})") from None
    if not set(LEAD) <= set(per_frame) or not fields or bounds.ndim != 2:
        raise ValueError(f"{path} is not a fields.nc of shearband (no {', '.join(LEAD)} or no fields)")
    order = [*LEAD, *(n for n in per_frame if n not in LEAD)]
    columns = {n: ds[n].dtype.str[1:] for n in order}  # (i1, i4 or f8: what define() writes)
    if not set(columns.values()) <= {"i1", "i4", "f8"}:
        raise ValueError(f"{path} is not a fields.nc of shearband (a column of type {columns})")
    faces = np.append(bounds[:, 0], bounds[-1, 1])
    attrs = {k: ds.getncattr(k) for k in ds.ncattrs() if k not in GLOBALS}
    return Layout(faces, fields, columns, attrs)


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
    """Every variable of ``fields.nc`` as a numpy array (NaN where a float has no value).

    ``ValueError`` if the file is missing or not netCDF.
    """
    with _reading(Path(path)) as ds:
        return {name: np.array(var[...]) for name, var in ds.variables.items()}
