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
netCDF-3 64-bit offset (``NETCDF3_64BIT_OFFSET``), written through the
netCDF4 library: the header, the fixed variables, then one record per frame,
each of the same size, at the end of the file.

* A new file (header, ``y``, no record) is made aside and installed atomically.
* :meth:`FieldsDataset.append` writes a record through the library, which
  writes the record's bytes before it rewrites the header's record count (at
  close): a reader never sees a count that covers a record not yet written.
  The file is then cut to its last record (the library may pad it to a page)
  and fsynced; a failed append is undone (the file cut back, its count restored).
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


#: Strains of two marker records, whose big-endian bytes occur nowhere else in a file: where
#: they lie is where the records begin and how long one is.
_MARKERS = (-1.2345678901234567e-300, -7.654321098765433e-299)


def _made(layout: Layout) -> tuple[bytes, int, int]:
    """``(bytes, begin, record size)`` of a new ``fields.nc`` of ``layout`` (no record), made by the
    library in a private temporary directory.

    The file is made with two marker records (``strain``, the first record
    variable, holds :data:`_MARKERS`), whose bytes are searched for: that tells
    where the records begin and how long one is, which the file's size would
    not (the library may end a file short of where its records begin, or pad
    it to a page).  The bytes returned end where the records begin.
    """
    blank = {name: np.full(layout.cells, np.nan) for name in layout.fields}
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / "fields.nc"
        ds = netcdf4_module().Dataset(path, "w", format=FORMAT)
        try:
            define(ds, layout)
            for index, strain in enumerate(_MARKERS):
                put(ds, layout, index, make_record(layout, {"strain": strain}, blank))
        finally:
            ds.close()
        data = path.read_bytes()
    found = [data.find(np.array(m, dtype=">f8").tobytes()) for m in _MARKERS]
    begin, size = found[0], found[1] - found[0]
    if begin <= NUMRECS.stop or size != layout.record_size:
        raise RuntimeError(f"fields.nc: unexpected layout ({len(data)} bytes, records of {size} from {begin})")
    return data[: NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop : begin], begin, size


def _blank_count(data: bytes) -> bytes:
    """``data`` (a file's first bytes) with its record count read as zero."""
    return data[: NUMRECS.start] + b"\0\0\0\0" + data[NUMRECS.stop :]


def _io_error(exc: Exception, path: Path) -> OSError:
    """A netCDF library error as an ``OSError`` naming ``path`` (so the run stops as an I/O error)."""
    if isinstance(exc, OSError) and exc.errno and exc.errno > 0:
        return type(exc)(exc.errno, exc.strerror or str(exc), str(path))
    return OSError(errno.EIO, f"netCDF: {exc}", str(path))


class FieldsDataset:
    """``fields.nc``: a new file with no record (``FieldsDataset(path, layout)``, replacing any
    file there), then one record per frame (:meth:`append`); :meth:`reopen` continues a
    resumed run's file, :meth:`existing` reads a finished one.  It is also the
    :class:`~shearband.io.record.RecordSource` the exports are written from.
    """

    def __init__(self, path: Path, layout: Layout):
        self.path, self.layout = Path(path), layout
        data, self.begin, self.record_size = _made(layout)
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

        ``ValueError`` (nothing written) if the values do not fit the layout;
        ``OSError`` naming the file if it cannot be written or did not grow by
        one record, after which the file is as it was before the call.
        """
        if not self.writable:
            raise ValueError(f"{self.path} was opened to be read")
        record = make_record(self.layout, values, fields)
        start = self.begin + self.records * self.record_size
        end = start + self.record_size
        fd = atomic.open_own(self.path, os.O_RDWR)  # a regular file, not a link
        try:
            try:
                self._library_append(record)
                length = os.fstat(fd).st_size
                if length < end:
                    raise OSError(
                        errno.EIO,
                        f"did not grow by one record ({length - start} bytes, not {self.record_size})",
                        str(self.path),
                    )
                if length > end:  # the library pads to its page: cut back to the record
                    os.ftruncate(fd, end)
                os.fsync(fd)
                data = os.pread(fd, self.record_size, start)
            except OSError as exc:
                with contextlib.suppress(OSError):  # the append undone: the records before it alone
                    _cut(fd, start, self.records)
                raise atomic.named(exc, self.path) from None
        finally:
            os.close(fd)
        self._crc = zlib.crc32(data, self._crc)
        self.records += 1
        return record

    def _library_append(self, record: Record) -> None:
        netcdf4 = netcdf4_module()
        try:
            ds = netcdf4.Dataset(self.path, "a")
        except (OSError, RuntimeError) as exc:
            raise _io_error(exc, self.path) from None
        try:
            try:
                ds.set_fill_off()
                put(ds, self.layout, self.records, record)
            finally:
                ds.close()
        except (OSError, RuntimeError) as exc:
            raise _io_error(exc, self.path) from None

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
