"""``sweep.nc``: a sweep's results in one self-describing netCDF file, the swept keys as dimensions.

Written when a sweep invocation ends (:func:`write_sweep_dataset`, from
:func:`~shearband.sweep.execute.run_sweep`), from the files of the sweep
directory alone: ``points.json`` (where each point is and its swept values,
:func:`~shearband.io.layout.read_sweep_points`), ``sweep.csv`` (the
observables) and each point's ``fields.nc`` (the profiles).  Layout
(docs/data.md)::

    dimensions:  one per swept key, named by its dotted key (loading.q, tapping.preset, ...),
                 extract_strain, y (cell centres)
    coordinates: the keys' values, extract_strain, y
    per point:   status, reason, directory (text), wall_time       (keys...)
    observables: every sweep.csv observable                         (keys..., extract_strain)
    profiles:    chi, log10_q at the extract strains                (keys..., extract_strain, y)

When the points are not every combination of the keys' values (axes zipped
together), the keys share one dimension ``point`` instead, each key a
coordinate along it.  A value a point does not have (not run, stopped
before that strain, no band) is NaN; a boolean column is ``int8`` with
``flag_values``.  Profiles are kept when every point with a ``fields.nc``
has the same cells (else the global attribute ``profiles`` says why not);
a ``fields.nc`` written by another case than its point's (its
``case_fingerprint``) is not gathered.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..io import atomic
from ..io.layout import FIELDS_NC, SWEEP_DATASET, SWEEP_TABLE, SweepPoints, read_sweep_points
from ..io.netcdf import netcdf4_module, read_fields
from ..io.units import attributes

#: The per-point text columns of ``sweep.csv`` (not observables).
TEXT_COLUMNS = ("status", "reason", "directory")
#: The fields a sweep keeps as profiles at its extract strains.
PROFILE_FIELDS = ("chi", "log10_q")
#: Relative tolerance of a frame's strain against an extract strain.
STRAIN_TOLERANCE = 1e-9


def _read_table(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    try:
        text = atomic.read_own_text(path)
    except FileNotFoundError:
        return [], []
    reader = csv.DictReader(io.StringIO(text))
    return list(reader.fieldnames or []), list(reader)


def _number(text: str | None) -> float:
    """A ``sweep.csv`` cell as a number: empty (missing) is NaN, ``true``/``false`` 1/0."""
    if text is None or text.strip() == "":
        return math.nan
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)
    except ValueError:
        return math.nan


class Grid:
    """Where each point sits: the keys' value lists and, per point, its index tuple."""

    def __init__(self, keys: Sequence[str], values: Sequence[dict[str, Any]]):
        self.keys = tuple(keys)
        self.axes: dict[str, list[Any]] = {k: [] for k in self.keys}
        for point in values:
            for key in self.keys:
                if point.get(key) not in self.axes[key]:
                    self.axes[key].append(point.get(key))
        spots = [tuple(self.axes[k].index(p.get(k)) for k in self.keys) for p in values]
        size = math.prod(len(v) for v in self.axes.values())
        self.product = bool(self.keys) and len(set(spots)) == len(spots) == size
        self.spots = spots if self.product else [(i,) for i in range(len(values))]
        self.values = list(values)

    @property
    def dims(self) -> tuple[str, ...]:
        return self.keys if self.product else ("point",)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(self.axes[k]) for k in self.keys) if self.product else (len(self.values),)


def _strains(points: SweepPoints, table: list[dict[str, str]]) -> list[float]:
    if points.extract_strains:
        return list(points.extract_strains)
    finals = sorted({_number(row.get("strain")) for row in table} - {math.nan})
    return finals[:1] if len(finals) == 1 else [math.nan]


def fields_fingerprint(path: Path) -> str | None:
    """The fingerprint of the case a ``fields.nc`` was written by (its ``case_fingerprint``
    attribute), or None if it has none or cannot be read."""
    try:
        ds = netcdf4_module().Dataset(Path(path), "r")
    except (OSError, RuntimeError):
        return None
    try:
        value = ds.getncattr("case_fingerprint") if "case_fingerprint" in ds.ncattrs() else None
    finally:
        ds.close()
    return value if isinstance(value, str) else None


def _profiles(
    sweep_dir: Path, points: SweepPoints, strains: list[float], fingerprints: Mapping[str, str]
) -> tuple[np.ndarray | None, dict[int, dict[str, np.ndarray]], str]:
    """``(y, {point: {field: (extract, y)}}, note)`` from the points' ``fields.nc`` (each only
    if it was written by the point's case, where ``fingerprints`` gives the point's)."""
    y: np.ndarray | None = None
    found: dict[int, dict[str, np.ndarray]] = {}
    for k, entry in enumerate(points.points):
        path = sweep_dir / entry.directory / FIELDS_NC
        if not path.is_file() or atomic.is_link(path):
            continue
        expected = fingerprints.get(entry.directory)
        if expected is not None and fields_fingerprint(path) != expected:
            continue  # another case's run: not this point's profile
        try:
            data = read_fields(path)
        except (OSError, ValueError):
            continue
        if y is None:
            y = data["y"]
        elif data["y"].shape != y.shape or not np.array_equal(data["y"], y):
            return None, {}, "omitted: the points' cells differ"
        grids = {name: np.full((len(strains), y.size), np.nan) for name in PROFILE_FIELDS if name in data}
        for j, strain in enumerate(strains):
            hits = np.flatnonzero(np.abs(data["strain"] - strain) <= STRAIN_TOLERANCE * max(abs(strain), 1e-12))
            if hits.size:
                for name, grid in grids.items():
                    grid[j] = data[name][hits[-1]]
        found[k] = grids
    return y, found, "" if y is not None else "omitted: no point has a fields.nc"


def _coordinate(ds: Any, key: str, values: list[Any]) -> None:
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        kind = "i8" if all(isinstance(v, int) for v in values) else "f8"
        var = ds.createVariable(key, kind, (key,))
        var[:] = np.array(values, dtype=kind)
    else:
        var = ds.createVariable(key, str, (key,))
        var[:] = np.array([v if isinstance(v, str) else json.dumps(v) for v in values], dtype=object)
    var.setncatts(attributes(key))


def _define(ds: Any, grid: Grid, points: SweepPoints, strains: list[float], y: np.ndarray | None, note: str) -> None:
    ds.setncatts(
        {
            "Conventions": "CF-1.10",
            "title": "shearband sweep: observables and profiles over the swept keys",
            "source": f"shearband {__version__}",
            "sweep_file": points.source,
            "swept_keys": json.dumps(list(grid.keys)),
            "grid": "product" if grid.product else "points",
            "profiles": note or "chi, log10_q over y at the extract strains",
        }
    )
    if grid.product:
        for key in grid.keys:
            ds.createDimension(key, len(grid.axes[key]))
            _coordinate(ds, key, grid.axes[key])
    else:
        ds.createDimension("point", len(grid.values))
        for key in grid.keys:
            var = ds.createVariable(key, str, ("point",))
            var[:] = np.array(
                [json.dumps(p.get(key)) if not isinstance(p.get(key), str) else p.get(key) for p in grid.values],
                dtype=object,
            )
            var.setncatts({**attributes(key), "note": "the point's value (JSON text unless text)"})
    ds.createDimension("extract_strain", len(strains))
    var = ds.createVariable("extract_strain", "f8", ("extract_strain",))
    var[:] = np.array(strains)
    var.setncatts(attributes("extract_strain"))
    if y is not None:
        ds.createDimension("y", y.size)
        var = ds.createVariable("y", "f8", ("y",))
        var[:] = y
        var.setncatts({**attributes("y"), "axis": "Y"})


def sweep_dataset_bytes(sweep_dir: Path, fingerprints: Mapping[str, str] | None = None) -> bytes | None:
    """The bytes of ``sweep.nc`` for ``sweep_dir`` (None: it has no ``points.json``).

    ``fingerprints``: each point's case fingerprint by its directory's name; a ``fields.nc``
    of another case is left out (its profiles NaN).
    """
    netCDF4 = netcdf4_module()

    sweep_dir = Path(sweep_dir)
    points = read_sweep_points(sweep_dir)
    if points is None:
        return None
    columns, table = _read_table(sweep_dir / SWEEP_TABLE)
    keys = [k for k in points.keys if k]
    grid = Grid(keys, [p.values for p in points.points])
    strains = _strains(points, table)
    y, profiles, note = _profiles(sweep_dir, points, strains, fingerprints or {})
    observables = [c for c in columns if c not in (*keys, *TEXT_COLUMNS)]
    index = {p.directory: k for k, p in enumerate(points.points)}
    numbers = {c: np.full((*grid.shape, len(strains)), np.nan) for c in observables}
    texts = {c: np.full(grid.shape, "", dtype=object) for c in TEXT_COLUMNS}
    flags = {
        c
        for c in observables
        if table
        and all(r.get(c) in ("true", "false", "") for r in table)
        and any(r.get(c) in ("true", "false") for r in table)
    }
    seen: dict[int, int] = {}
    for row in table:
        k = index.get(row.get("directory", ""))
        if k is None:
            continue
        spot = grid.spots[k]
        j = seen.get(k, 0)
        seen[k] = j + 1
        for c in TEXT_COLUMNS:
            texts[c][spot] = row.get(c) or ""
        strain = _number(row.get("strain"))
        at = next((i for i, e in enumerate(strains) if math.isclose(e, strain, rel_tol=STRAIN_TOLERANCE)), j)
        if at < len(strains):
            for c in observables:
                numbers[c][(*spot, at)] = _number(row.get(c))
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / SWEEP_DATASET
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
        try:
            _define(ds, grid, points, strains, y, note)
            dims = (*grid.dims, "extract_strain")
            for c in TEXT_COLUMNS:
                var = ds.createVariable(c, str, grid.dims)
                var[...] = texts[c]
                var.setncatts({"long_name": f"the point's {c} (sweep.csv)"})
            for c in observables:
                if c in flags:
                    var = ds.createVariable(c, "i1", dims, fill_value=np.int8(-1))
                    var[...] = np.where(np.isnan(numbers[c]), -1, numbers[c]).astype(np.int8)
                    var.setncatts(
                        {**attributes(c), "flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true"}
                    )
                else:
                    var = ds.createVariable(c, "f8", dims, fill_value=np.nan)
                    var[...] = numbers[c]
                    var.setncatts(attributes(c))
            if y is not None:
                for name in PROFILE_FIELDS:
                    grid_values = np.full((*grid.shape, len(strains), y.size), np.nan)
                    for k, fields in profiles.items():
                        if name in fields:
                            grid_values[grid.spots[k]] = fields[name]
                    var = ds.createVariable(name, "f8", (*dims, "y"), fill_value=np.nan, zlib=True)
                    var[...] = grid_values
                    var.setncatts(attributes(name))
        finally:
            ds.close()
        return path.read_bytes()


def write_sweep_dataset(sweep_dir: Path, fingerprints: Mapping[str, str] | None = None) -> Path | None:
    """Write ``sweep_dir/sweep.nc`` atomically (never through a link); None if there are no points.

    ``fingerprints`` as for :func:`sweep_dataset_bytes`.  ``CorruptFile``/``ValueError`` for an
    unreadable ``points.json``, ``OSError`` if the write fails.
    """
    data = sweep_dataset_bytes(Path(sweep_dir), fingerprints)
    if data is None:
        return None
    target = Path(sweep_dir) / SWEEP_DATASET
    atomic.atomic_write_bytes(target, data, follow=False)
    return target
