"""What a ``fields.nc`` record holds, and its bytes: the layout, the dataset's definition, a record's values.

The file itself (made, appended, checked, resumed) is :mod:`shearband.io.netcdf`;
``docs/data.md`` describes both.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from .units import COORDINATES, attributes

#: Integer columns that may outgrow int32 (written as float64, exact to 2**53).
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

    @cached_property
    def slots(self) -> tuple[tuple[str, str, int], ...]:
        """``(name, type, offset)`` of every record variable within a record.

        netCDF-3 lays a record out as its record variables in the order they
        were defined (:func:`define`: ``strain``, the fields, the other
        columns), each padded to 4 bytes.  ``fields.nc``'s writer checks this
        against a record the library wrote before it relies on it.
        """
        return self._slots_and_size[0]

    @property
    def record_size(self) -> int:
        """Bytes of one record, from :attr:`slots`."""
        return self._slots_and_size[1]

    @cached_property
    def _slots_and_size(self) -> tuple[tuple[tuple[str, str, int], ...], int]:
        order = [
            ("strain", self.columns["strain"], 1),
            *((n, "f8", self.cells) for n in self.fields),
            *((n, k, 1) for n, k in self.columns.items() if n != "strain"),
        ]
        slots, offset = [], 0
        for name, kind, count in order:
            slots.append((name, kind, offset))
            offset += -(-np.dtype(kind).itemsize * count // 4) * 4
        return tuple(slots), offset


def define(ds: Any, layout: Layout) -> None:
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
            extra = {"flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true", "dtype": "bool"}
        var.setncatts({**attributes(name), **extra})
    faces = np.asarray(layout.y_faces, dtype=np.float64)
    y[:] = 0.5 * (faces[:-1] + faces[1:])
    ds["y_bounds"][:] = np.column_stack([faces[:-1], faces[1:]])


def column_value(name: str, kind: str, values: Mapping[str, Any]) -> np.ndarray:
    """Column ``name`` of a record as a 0-d array of its type (missing: NaN, or 0 for an integer)."""
    value = values.get(name)
    if value is None:
        value = np.nan if kind == "f8" else 0
    number = np.asarray(value, dtype=np.float64 if kind == "f8" else None)
    if kind != "f8" and not np.all(np.isfinite(number)):
        raise ValueError(f"column {name!r} is an integer column, got {value!r}")
    return number.astype(kind)


def field_value(layout: Layout, name: str, fields: Mapping[str, np.ndarray]) -> np.ndarray:
    array = np.asarray(fields[name], dtype=np.float64)
    if array.shape != (layout.cells,):
        raise ValueError(f"field {name!r} has shape {array.shape}, expected ({layout.cells},)")
    return array


def put(ds: Any, layout: Layout, index: int, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> None:
    """Record ``index``: every column and field, through the library."""
    for name, kind in layout.columns.items():
        ds[name][index] = column_value(name, kind, values)
    for name in layout.fields:
        ds[name][index, :] = field_value(layout, name, fields)


def pack(layout: Layout, template: bytes, values: Mapping[str, Any], fields: Mapping[str, np.ndarray]) -> bytes:
    """One record's bytes, written here (big-endian, as the library would) over ``template``
    (a record the library wrote: it supplies the padding)."""
    out = bytearray(template)
    for name, kind, offset in layout.slots:
        value = field_value(layout, name, fields) if name in layout.fields else column_value(name, kind, values)
        data = value.astype(np.dtype(kind).newbyteorder(">")).tobytes()
        out[offset : offset + len(data)] = data
    return bytes(out)
