"""``sweep.nc``: a sweep's results in one self-describing netCDF file, the swept keys as dimensions.

Written when a sweep invocation ends (:func:`write_sweep_dataset`, from
:func:`~shearband.sweep.execute.run_sweep`), from the files of the sweep
directory alone: ``points.json`` (where each point is and its swept values,
:func:`~shearband.io.layout.read_sweep_points`), ``sweep.csv`` (the
observables) and each point's ``fields.nc`` (the profiles).  Layout
(docs/data.md), CF-1.10::

    dimensions:  one per swept key, its dotted key with "_" for "." (loading_q, tapping_preset,
                 ...: :func:`dimension_name`), strain (the extract strains), y (cell centres)
    coordinates: the keys' values (each with its dotted key as attribute case_key), strain, y
    per point:   status, reason, directory (text); wall_time, peak_stress, the band's start
                 and end, the theory at q_b (:data:`POINT_COLUMNS`)          (keys...)
    observables: every other sweep.csv observable                          (keys..., strain)
    profiles:    chi, log10_q at the extract strains                       (keys..., strain, y)

``strain`` is named as ``sweep.csv``'s column and ``fields.nc``'s
dimension.  Text (a preset, the status) is a ``char`` array with
``_Encoding = "utf-8"``, which xarray reads as strings and a text key as
an index (``sel(tapping_preset="off")``).  When the points are not every
combination of the keys' values (axes zipped together), the keys share one
dimension ``point`` instead, each key an auxiliary coordinate along it.
Without ``[sweep.extract]`` the one strain is the final strain, or, when
the points end at different strains, ``strain`` has no coordinate and
``final_strain (keys...)`` holds each point's.  A value a point does not
have (not run, stopped before that strain, no band) is NaN; ``band`` is an
``int8`` flag (``flag_values = 0, 1``) with ``_FillValue = -1``.  Profiles
are kept when every point with a ``fields.nc`` has the same cells (else the
global attribute ``profiles`` says why not); a ``fields.nc`` written by
another case than its point's (its ``case_fingerprint``) is not gathered.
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
from ..io.netcdf import REFERENCES, netcdf4_module
from ..io.units import attributes

#: The per-point text columns of ``sweep.csv`` (not observables).
TEXT_COLUMNS = ("status", "reason", "directory")
#: The boolean columns of ``sweep.csv`` (``true``/``false``): ``int8`` flags in ``sweep.nc``.
FLAG_COLUMNS = ("band",)
#: The fields a sweep keeps as profiles at its extract strains.
PROFILE_FIELDS = ("chi", "log10_q")
#: Relative tolerance of a frame's strain against an extract strain.
STRAIN_TOLERANCE = 1e-9
#: The ``sweep.csv`` columns that are the point's, not its frame's: the same at every extract
#: strain (from ``summary.json``, and the run's wall time), so ``sweep.nc`` holds them once.
POINT_COLUMNS = (
    "peak_stress",
    "band_start_strain",
    "band_end_strain",
    "hom_chi_qb",
    "hom_s_qb",
    "hom_v_qb",
    "wall_time",
)


def dimension_name(key: str) -> str:
    """The netCDF name of a swept key (CF 2.3: letters, digits and ``_``): ``loading.q`` ->
    ``loading_q``."""
    return key.replace(".", "_")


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
        return tuple(dimension_name(k) for k in self.keys) if self.product else ("point",)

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


def _text(value: Any) -> str:
    """A swept value as text: itself if text, else its JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def _char_variable(ds: Any, name: str, dims: tuple[str, ...], values: np.ndarray) -> Any:
    """Variable ``name`` of the strings ``values`` (shape of ``dims``): a ``char`` array over
    ``dims`` and ``name_strlen``, UTF-8 (``_Encoding``, which netCDF4 and xarray decode)."""
    encoded = np.vectorize(lambda v: str(v).encode("utf-8"), otypes=[object])(values) if values.size else values
    width = max([1, *(len(v) for v in encoded.ravel())])
    ds.createDimension(f"{name}_strlen", width)
    var = ds.createVariable(name, "S1", (*dims, f"{name}_strlen"))
    var.set_auto_chartostring(False)
    chars = netcdf4_module().stringtochar(np.array(encoded.tolist(), dtype=f"S{width}").reshape(values.shape))
    var[...] = chars
    var.setncattr("_Encoding", "utf-8")
    return var


def _coordinate(ds: Any, key: str, dim: str, values: list[Any]) -> Any:
    """The values of swept ``key`` along ``dim`` (numbers, else their text); its dotted key
    kept as ``case_key``."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        kind = "i8" if all(isinstance(v, int) for v in values) else "f8"
        var = ds.createVariable(dimension_name(key), kind, (dim,))
        var[:] = np.array(values, dtype=kind)
    else:
        var = _char_variable(ds, dimension_name(key), (dim,), np.array([_text(v) for v in values], dtype=object))
    var.setncatts({**attributes(key), "case_key": key})
    return var


def _define(
    ds: Any, grid: Grid, points: SweepPoints, strains: list[float], y: np.ndarray | None, note: str
) -> list[str]:
    """The dimensions, coordinates and global attributes; returns the auxiliary coordinates the
    variables list (CF 5: the keys along ``point``).  A text key's ``char`` array named as its
    dimension is its coordinate as xarray writes one (a string index), not listed."""
    ds.setncatts(
        {
            "Conventions": "CF-1.10",
            "title": "shearband sweep: observables and profiles over the swept keys",
            "history": f"shearband {__version__}: shearband sweep, from sweep.csv and the points' fields.nc",
            "references": REFERENCES,
            "source": f"shearband {__version__}",
            "sweep_file": points.source,
            "swept_keys": json.dumps(list(grid.keys)),
            "grid": "product" if grid.product else "points",
            "profiles": note or "chi, log10_q over y at the extract strains",
        }
    )
    auxiliary: list[str] = []
    if grid.product:
        for key, dim in zip(grid.keys, grid.dims):
            ds.createDimension(dim, len(grid.axes[key]))
            _coordinate(ds, key, dim, grid.axes[key])
    else:
        ds.createDimension("point", len(grid.values))
        auxiliary = [dimension_name(k) for k in grid.keys]
        for key in grid.keys:
            var = _coordinate(ds, key, "point", [p.get(key) for p in grid.values])
            var.setncattr(
                "comment",
                f"{var.getncattr('comment')}; the point's value" if "comment" in var.ncattrs() else "the point's value",
            )
    ds.createDimension("strain", len(strains))
    if all(math.isfinite(e) for e in strains):
        var = ds.createVariable("strain", "f8", ("strain",))
        var[:] = np.array(strains)
        var.setncatts(
            {**attributes("strain"), "comment": "the extract strains: where the sweep keeps rows and profiles"}
        )
    if y is not None:
        ds.createDimension("y", y.size)
        var = ds.createVariable("y", "f8", ("y",))
        var[:] = y
        var.setncatts(attributes("y"))
    return auxiliary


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
    observables = [c for c in table if c not in (*keys, *TEXT_COLUMNS, "strain")]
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
    if not all(math.isfinite(e) for e in strains):  # the points end at different strains
        observables = ["final_strain", *observables]
        table = {**table, "final_strain": table.get("strain", [])}
    numbers: dict[str, np.ndarray] = {}
    for c in observables:
        once = c in POINT_COLUMNS or c == "final_strain"
        numbers[c] = np.full(grid.shape if once else (*grid.shape, len(strains)), np.nan)
        if rows.size:  # (a point's value: the same on each of its rows)
            values = _numbers(table[c])[rows]
            numbers[c][cell if once else place] = values if once else values[inside]
    with tempfile.TemporaryDirectory(prefix="shearband-nc-") as scratch:
        path = Path(scratch) / SWEEP_DATASET
        ds = netCDF4.Dataset(path, "w", format="NETCDF4")
        try:
            auxiliary = _define(ds, grid, points, strains, profiles.y, profiles.note)
            labels = {"coordinates": " ".join(auxiliary)} if auxiliary else {}
            dims = (*grid.dims, "strain")
            for c in TEXT_COLUMNS:
                var = _char_variable(ds, c, grid.dims, texts[c])
                var.setncatts({"long_name": f"point {c}", "comment": f"the point's {c} (sweep.csv)", **labels})
            for c in observables:
                where = grid.dims if numbers[c].ndim == len(grid.dims) else dims
                if c in FLAG_COLUMNS:
                    var = ds.createVariable(c, "i1", where, fill_value=np.int8(-1))
                    var[...] = np.where(np.isnan(numbers[c]), -1, numbers[c]).astype(np.int8)
                    flags = {"flag_values": np.array([0, 1], dtype=np.int8), "flag_meanings": "false true"}
                    var.setncatts({**attributes(c), **flags, **labels})
                else:
                    var = ds.createVariable(c, "f8", where, fill_value=np.nan)
                    var[...] = numbers[c]
                    var.setncatts({**attributes(c), **labels})
            if profiles.y is not None:
                variables = {}
                for name in PROFILE_FIELDS:
                    variables[name] = ds.createVariable(name, "f8", (*dims, "y"), fill_value=np.nan, zlib=True)
                    variables[name].setncatts({**attributes(name), **labels})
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
