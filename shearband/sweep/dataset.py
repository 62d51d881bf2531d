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

from .._version import __version__
from ..io import atomic
from ..io.layout import FIELDS_NC, SWEEP_DATASET, SWEEP_TABLE, SweepPoints, read_sweep_points
from ..io.netcdf import netcdf4_module
from ..io.units import attributes

#: The per-point text columns of ``sweep.csv`` (not observables).
TEXT_COLUMNS = ("status", "reason", "directory")
#: The fields a sweep keeps as profiles at its extract strains.
PROFILE_FIELDS = ("chi", "log10_q")
#: Relative tolerance of a frame's strain against an extract strain.
STRAIN_TOLERANCE = 1e-9


def _read_table(path: Path) -> dict[str, list[str]]:
    """``sweep.csv`` as its columns (each a list of cells, in the rows' order); {} if absent."""
    try:
        text = atomic.read_own_text(path)
    except FileNotFoundError:
        return {}
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    return {name: [row[i] if i < len(row) else "" for row in body] for i, name in enumerate(header)}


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


#: Cells that :func:`_numbers` reads as numbers before numpy parses the rest.
_SPELLED = {"": "nan", "true": "1", "false": "0"}


def _numbers(cells: Sequence[str]) -> np.ndarray:
    """A column of ``sweep.csv`` as numbers (:func:`_number` of each cell), parsed at once."""
    try:
        return np.array([_SPELLED.get(c.strip(), c) for c in cells], dtype=float)
    except ValueError:  # a cell that is no number: NaN, as _number says
        return np.array([_number(c) for c in cells], dtype=float)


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


def _strains(points: SweepPoints, table: dict[str, list[str]]) -> list[float]:
    if points.extract_strains:
        return list(points.extract_strains)
    finals = sorted({e for e in _numbers(table.get("strain", [])).tolist() if not math.isnan(e)})
    return finals[:1] if len(finals) == 1 else [math.nan]


def match_strains(strains: Any, targets: Any, last: bool = False) -> np.ndarray:
    """For each of ``targets``, the index in ``strains`` (increasing: the frames' strains) of the
    first frame at it (``last``: the last), within :data:`STRAIN_TOLERANCE` of it; -1 where none.

    One sorted search for all of them: O((frames + targets) log frames).
    """
    strains = np.asarray(strains, dtype=float)
    targets = np.asarray(targets, dtype=float)
    if not strains.size:
        return np.full(targets.shape, -1, dtype=np.int64)
    order = np.argsort(strains, kind="stable")
    ordered = strains[order]
    with np.errstate(invalid="ignore"):
        tolerance = STRAIN_TOLERANCE * np.maximum(np.abs(targets), 1e-12)
        low = np.searchsorted(ordered, targets - tolerance, side="left")
        high = np.searchsorted(ordered, targets + tolerance, side="right")
    found = high > low
    pick = np.where(found, high - 1 if last else low, 0)
    return np.where(found, order[np.minimum(pick, strains.size - 1)], -1)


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


class _Profiles:
    """Where the profiles come from: per point (its index) the ``fields.nc`` of its case and its
    frames at the extract strains; ``y`` the points' cells (None with ``note`` saying why)."""

    def __init__(self, sweep_dir: Path, points: SweepPoints, strains: list[float], fingerprints: Mapping[str, str]):
        self.y: np.ndarray | None = None
        self.note = ""
        self.sources: dict[int, tuple[Path, np.ndarray]] = {}
        netCDF4 = netcdf4_module()
        for k, entry in enumerate(points.points):
            path = sweep_dir / entry.directory / FIELDS_NC
            if not path.is_file() or atomic.is_link(path):
                continue
            expected = fingerprints.get(entry.directory)
            try:
                ds = netCDF4.Dataset(path, "r")
            except (OSError, RuntimeError):
                continue
            try:
                ds.set_auto_mask(False)
                if expected is not None and _attribute(ds, "case_fingerprint") != expected:
                    continue  # another case's run: not this point's profiles
                y, strain = np.array(ds.variables["y"][:]), np.array(ds.variables["strain"][:])
            except (KeyError, IndexError, OSError, RuntimeError):
                continue
            finally:
                ds.close()
            if self.y is None:
                self.y = y
            elif y.shape != self.y.shape or not np.array_equal(y, self.y):
                self.y, self.note, self.sources = None, "omitted: the points' cells differ", {}
                return
            self.sources[k] = (path, match_strains(strain, strains, last=True))
        if self.y is None:
            self.note = "omitted: no point has a fields.nc"

    def of(self, k: int, names: Sequence[str]) -> dict[str, np.ndarray]:
        """Point ``k``'s ``names`` fields at the extract strains, ``(extract, y)`` (NaN where it has
        no frame), read from its ``fields.nc``: those frames only."""
        path, frames = self.sources[k]
        assert self.y is not None
        hit = frames >= 0
        wanted = np.unique(frames[hit])
        out = {name: np.full((frames.size, self.y.size), np.nan) for name in names}
        try:
            ds = netcdf4_module().Dataset(path, "r")
        except (OSError, RuntimeError):
            return out
        try:
            ds.set_auto_mask(False)
            for name in names:
                if name in ds.variables and wanted.size:
                    values = np.array(ds.variables[name][wanted, :])
                    out[name][hit] = values[np.searchsorted(wanted, frames[hit])]
        finally:
            ds.close()
        return out


def _attribute(ds: Any, name: str) -> Any:
    return ds.getncattr(name) if name in ds.ncattrs() else None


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
    table = _read_table(sweep_dir / SWEEP_TABLE)
    keys = [k for k in points.keys if k]
    grid = Grid(keys, [p.values for p in points.points])
    strains = _strains(points, table)
    profiles = _Profiles(sweep_dir, points, strains, fingerprints or {})
    observables = [c for c in table if c not in (*keys, *TEXT_COLUMNS)]
    # each row's place: its point (its spot in the grid) and its extract strain
    index = {p.directory: k for k, p in enumerate(points.points)}
    ks = [index.get(name, -1) for name in table.get("directory", [])]
    rows = np.array([i for i, k in enumerate(ks) if k >= 0], dtype=np.int64)
    seen: dict[int, int] = {}
    order = []  # a row without its strain is placed by its order among its point's rows
    for i in rows:
        order.append(seen.get(ks[i], 0))
        seen[ks[i]] = order[-1] + 1
    places = match_strains(strains, _numbers(table.get("strain", []))[rows]) if rows.size else rows
    at = np.where(places >= 0, places, np.array(order, dtype=np.int64))
    spots = np.array([grid.spots[ks[i]] for i in rows], dtype=np.int64).reshape(rows.size, len(grid.shape))
    inside = at < len(strains)
    cell = tuple(spots.T)
    place = (*spots[inside].T, at[inside])
    texts = {c: np.full(grid.shape, "", dtype=object) for c in TEXT_COLUMNS}
    for c in TEXT_COLUMNS:
        if c in table and rows.size:
            texts[c][cell] = np.array([table[c][i] for i in rows], dtype=object)
    numbers = {c: np.full((*grid.shape, len(strains)), np.nan) for c in observables}
    flags = set()
    for c in observables:
        cells = table[c]
        if cells and set(cells) <= {"true", "false", ""} and set(cells) & {"true", "false"}:
            flags.add(c)
        if rows.size:
            numbers[c][place] = _numbers(cells)[rows][inside]
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / SWEEP_DATASET
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
        try:
            _define(ds, grid, points, strains, profiles.y, profiles.note)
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
            if profiles.y is not None:
                variables = {}
                for name in PROFILE_FIELDS:
                    variables[name] = ds.createVariable(name, "f8", (*dims, "y"), fill_value=np.nan, zlib=True)
                    variables[name].setncatts(attributes(name))
                for k in profiles.sources:  # one point's profiles in memory at a time
                    for name, values in profiles.of(k, PROFILE_FIELDS).items():
                        variables[name][grid.spots[k]] = values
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
