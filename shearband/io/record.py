"""One frame as the run stores it: the :class:`Layout` of ``fields.nc``, a :class:`Record`, and
the :class:`Export` interface of the files written from records.

``fields.nc`` (:mod:`shearband.io.netcdf`) holds one record per frame: its
per-frame columns (``frame``, ``time``, ``strain``, ``stress`` and the
observables, the columns of ``history.csv``) and its cell fields.  The VTU/PVD
series (:mod:`shearband.io.vtk`), ``history.csv`` (:mod:`shearband.io.history`)
and ``kymograph.vtr`` (:mod:`shearband.io.kymograph`) are exports: each is
written from the same records, frame by frame as they are stored, and can be
rebuilt from the store at any time (a resume, ``shearband export``).

A record's values are typed by its layout's columns (:func:`column_kind`):
``i1`` a bool, ``i4`` an int, ``f8`` a float (NaN: no value), but an int for
a whole number of :data:`LARGE_COUNTS`; a record read back from the file
equals the one stored.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol

import numpy as np

#: The columns every record begins with, in this order; the others are the frame's observables.
LEAD = ("frame", "time", "strain", "stress")
#: Integer columns that may outgrow int32 (stored as float64, exact to 2**53).
LARGE_COUNTS = frozenset({"steps"})


def column_kind(name: str, value: Any) -> str:
    """The netCDF type of a column from one of its values: ``i1`` (bool), ``i4`` (int), ``f8``."""
    if isinstance(value, (bool, np.bool_)):
        return "i1"
    if isinstance(value, (int, np.integer)) and name not in LARGE_COUNTS:
        return "i4"
    return "f8"


@dataclass(frozen=True)
class Layout:
    """What a record holds: the cell faces, the field names, the columns (:data:`LEAD` first,
    each with its type, :func:`column_kind`) and the global attributes of ``fields.nc``."""

    y_faces: np.ndarray
    fields: tuple[str, ...]
    columns: dict[str, str]
    attributes: dict[str, Any] = field(default_factory=dict)

    @property
    def cells(self) -> int:
        return int(self.y_faces.size - 1)

    @property
    def y_centres(self) -> np.ndarray:
        faces = np.asarray(self.y_faces, dtype=np.float64)
        return 0.5 * (faces[1:] + faces[:-1])

    @property
    def observables(self) -> tuple[str, ...]:
        """The columns after :data:`LEAD`."""
        return tuple(c for c in self.columns if c not in LEAD)

    @property
    def record_size(self) -> int:
        """Bytes of one record of ``fields.nc`` (netCDF-3: each record variable padded to 4 bytes)."""
        sizes = [np.dtype(kind).itemsize for kind in self.columns.values()]
        sizes += [8 * self.cells] * len(self.fields)
        return sum(-(-size // 4) * 4 for size in sizes)

    def typed(self, name: str, value: Any) -> bool | int | float:
        """Column ``name``'s ``value`` as a record holds it (missing: NaN, or 0 for an integer);
        ``ValueError`` for an integer column given a value that is not a finite number."""
        kind = self.columns[name]
        if value is None:
            value = math.nan if kind == "f8" else 0
        if kind == "i1":
            return bool(value)
        number = float(value)
        if kind == "i4":
            if not math.isfinite(number):
                raise ValueError(f"column {name!r} is an integer column, got {value!r}")
            return int(value)
        return int(number) if name in LARGE_COUNTS and number.is_integer() else number


@dataclass(frozen=True)
class Record:
    """One frame: every column's value (typed by the layout) and every cell field (float64,
    read-only)."""

    values: Mapping[str, Any]
    fields: Mapping[str, np.ndarray]

    @property
    def index(self) -> int:
        return int(self.values["frame"])

    @property
    def time(self) -> float:
        return float(self.values["time"])

    @property
    def strain(self) -> float:
        return float(self.values["strain"])

    @property
    def stress(self) -> float:
        return float(self.values["stress"])

    @property
    def observables(self) -> dict[str, Any]:
        """The values after :data:`LEAD` (in the layout's order)."""
        return {k: v for k, v in self.values.items() if k not in LEAD}


def make_record(layout: Layout, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> Record:
    """A record of ``layout`` from a frame's ``values`` (by column) and ``fields``; ``ValueError``
    if a field is missing or has the wrong shape, or an integer column is not a finite number."""
    typed = {name: layout.typed(name, values.get(name)) for name in layout.columns}
    arrays = {}
    for name in layout.fields:
        if name not in fields:
            raise ValueError(f"field {name!r} is missing")
        array = np.array(fields[name], dtype=np.float64)
        if array.shape != (layout.cells,):
            raise ValueError(f"field {name!r} has shape {array.shape}, expected ({layout.cells},)")
        array.flags.writeable = False
        arrays[name] = array
    return Record(MappingProxyType(typed), MappingProxyType(arrays))


class RecordSource(Protocol):
    """Where an export reads records from: the store (:class:`~shearband.io.netcdf.FieldsDataset`)."""

    layout: Layout

    def values(self, count: int) -> list[dict[str, Any]]:
        """The columns of the first ``count`` records, one dict per record."""
        ...

    def record(self, index: int) -> Record:
        """Record ``index``."""
        ...

    def rows(self, name: str, indices: Sequence[int]) -> np.ndarray:
        """Field ``name`` of the records ``indices``: shape ``(len(indices), cells)``."""
        ...


class Export(Protocol):
    """A file (or series of files) of a run directory written from the store's records.

    ``sync(source, count)`` makes it hold exactly the first ``count`` records,
    rewriting only what is missing, damaged or different (everything with
    ``force``), and returns the names it wrote; ``append(record)`` adds the
    next record; ``finish(source, count)`` is called when the run ends (an
    export written at the end, ``at_end``, the kymograph, is written then).
    ``state()`` is what a checkpoint keeps of it (None: nothing) under
    ``key``, which ``sync`` takes back as ``known`` to check its files by.
    A failed write raises ``OSError`` naming the file.
    """

    #: written when a run ends (a failure to write it is a warning, not a stop)
    at_end: bool
    #: the name of its state in a checkpoint
    key: str

    def sync(self, source: RecordSource, count: int, force: bool = False, known: Any = None) -> list[str]: ...

    def append(self, record: Record) -> None: ...

    def finish(self, source: RecordSource, count: int) -> None: ...

    def state(self) -> np.ndarray | None: ...
