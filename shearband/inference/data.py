"""Reading a data set: a CSV (or netCDF) file of one observable against a control variable.

CSV: ``#`` lines are comments; the first other line is the header, one name per
column, each optionally with its unit in brackets::

    # sand, tapping off (van der Elst et al. 2012)
    omega [rad/s], thickness_change [mm], sigma [mm]
    0.01, 0.000, 0.004

netCDF: one-dimensional variables of the same length, named as the columns, each
with a ``units`` attribute.  The columns are the control (``omega`` or ``q``), the
observable and ``sigma`` (its one-standard-deviation uncertainty, in the
observable's unit); the fit file may rename them (``columns``) and give units the
file does not (``units``).  Every problem is one :class:`~shearband.errors.InputError`
naming the file, and the row (with its line) and column where there is one.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..case.messages import show, suggest
from ..errors import InputError
from .observables import CONTROLS, OBSERVABLES, SIGMA

#: Most rows a data file may hold (a rheometer curve has tens).
MAX_ROWS = 100_000
#: Largest data file read (bytes).
MAX_BYTES = 50 * 10**6


@dataclass(frozen=True)
class DataTable:
    """One data set as read: the control (in rad/s or 1/tau), the observable and its sigma
    (in ``unit``), and each row's place in the file (for messages)."""

    path: str
    control: str
    observable: str
    unit: str
    x: np.ndarray
    y: np.ndarray
    sigma: np.ndarray
    rows: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.x)


def _split_header(name: str) -> tuple[str, str | None]:
    """``"omega [rad/s]"`` to ``("omega", "rad/s")``; ``"omega"`` to ``("omega", None)``."""
    text = name.strip()
    if text.endswith("]") and "[" in text:
        head, _, unit = text[:-1].partition("[")
        return head.strip(), unit.strip()
    return text, None


def _read_csv(path: Path) -> tuple[list[str], list[list[str]], list[int]]:
    """Header names, rows of strings and each row's line number."""
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as err:
        raise InputError(f"cannot read data file: {err.strerror or err}", source=str(path)) from None
    if len(raw) > MAX_BYTES:
        raise InputError(f"cannot read data file: larger than {MAX_BYTES // 10**6} MB", source=str(path))
    try:
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as err:
        raise InputError(f"not UTF-8 text (bad byte at offset {err.start})", source=str(path)) from None
    header: list[str] | None = None
    rows: list[list[str]] = []
    lines: list[int] = []
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = next(csv.reader(io.StringIO(line)))
        if header is None:
            header = cells
            continue
        if len(rows) >= MAX_ROWS:
            raise InputError(f"more than {MAX_ROWS} rows", source=str(path))
        rows.append(cells)
        lines.append(number)
    if header is None:
        raise InputError("no header line (and no data)", source=str(path))
    return header, rows, lines


def _read_netcdf(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str | None]]:
    import netCDF4

    try:
        dataset = netCDF4.Dataset(str(path))
    except OSError as err:
        raise InputError(f"cannot read data file as netCDF: {err}", source=str(path)) from None
    with dataset:
        values, units = {}, {}
        for name, var in dataset.variables.items():
            if var.ndim != 1:
                raise InputError(
                    f"variable {name}: must be one-dimensional, has {var.ndim} dimensions", source=str(path)
                )
            values[name] = np.ma.filled(var[:].astype(float), np.nan)
            units[name] = getattr(var, "units", None)
    return values, units


def read_data(
    path: Path,
    observable: str | None = None,
    units: Mapping[str, str] | None = None,
    columns: Mapping[str, str] | None = None,
) -> DataTable:
    """Read and check one data file (see the module docstring).

    ``columns`` maps a role (``omega``/``q``, an observable, ``sigma``) to the
    file's column name; ``units`` gives a column's unit where the file does not.
    """
    units = dict(units or {})
    rename = {v: k for k, v in (columns or {}).items()}
    source = str(path)
    is_netcdf = path.suffix.lower() in (".nc", ".nc4", ".netcdf")
    if is_netcdf:
        values, file_units = _read_netcdf(path)
        names = list(values)
    else:
        header, rows, lines = _read_csv(path)
        names = []
        file_units = {}
        for cell in header:
            name, unit = _split_header(cell)
            names.append(name)
            file_units[name] = unit
    roles = [rename.get(n, n) for n in names]
    known = (*CONTROLS, *OBSERVABLES, SIGMA)
    for name, role in zip(names, roles):
        if role not in known:
            hint = suggest(role, list(known))
            raise InputError(
                f"column {show(name)}: unknown column (known: {', '.join(known)})"
                + (f"; did you mean {hint!r}?" if hint else ""),
                source=source,
            )
    if len(set(roles)) != len(roles):
        twice = next(r for r in roles if roles.count(r) > 1)
        raise InputError(f"column {twice}: given twice", source=source)
    controls = [r for r in roles if r in CONTROLS]
    if len(controls) != 1:
        raise InputError(
            f"needs exactly one control column, omega (rad/s) or q (1/tau); has {', '.join(controls) or 'none'}",
            source=source,
        )
    control = controls[0]
    present = [r for r in roles if r in OBSERVABLES]
    if observable is None:
        if len(present) != 1:
            raise InputError(
                f"has {len(present)} observable columns ({', '.join(present) or 'none'}): name one with "
                f"observable = ... (known: {', '.join(OBSERVABLES)})",
                source=source,
            )
        observable = present[0]
    elif observable not in present:
        raise InputError(f"has no column {observable} (its columns: {', '.join(names)})", source=source)
    if SIGMA not in roles:
        raise InputError(f"has no column {SIGMA} (the uncertainty of {observable}, in its unit)", source=source)

    def unit_of(role: str) -> str:
        name = names[roles.index(role)]
        given, in_file = units.get(role, units.get(name)), file_units.get(name)
        if given is not None and in_file is not None and given != in_file:
            raise InputError(f"column {name}: unit {in_file!r} in the file, {given!r} in the fit file", source=source)
        unit = given or in_file
        allowed = tuple(CONTROLS[role]) if role in CONTROLS else OBSERVABLES[observable].units
        if unit is None:
            if len(allowed) == 1 or role == "omega":
                return allowed[0]
            raise InputError(
                f"column {name}: give its unit ({', '.join(allowed)}), as '{name} [{allowed[0]}]' in the header "
                f"or in the fit file's units",
                source=source,
            )
        if unit not in allowed:
            raise InputError(f"column {name}: unknown unit {unit!r} (known: {', '.join(allowed)})", source=source)
        return unit

    control_unit = unit_of(control)
    unit = unit_of(observable)
    sigma_name = names[roles.index(SIGMA)]
    sigma_unit = units.get(SIGMA, units.get(sigma_name)) or file_units.get(sigma_name)
    if sigma_unit is not None and sigma_unit != unit:
        raise InputError(
            f"column {sigma_name}: unit {sigma_unit!r}, but {observable} is in {unit!r} (give both in one unit)",
            source=source,
        )
    wanted = (control, observable, SIGMA)
    index = {role: roles.index(role) for role in wanted}
    if is_netcdf:
        columns_values = {role: values[names[index[role]]] for role in wanted}
        n = len(columns_values[control])
        for role in wanted:
            if len(columns_values[role]) != n:
                raise InputError(f"variable {names[index[role]]}: length differs from {control}'s", source=source)
        row_names = tuple(f"row {i + 1}" for i in range(n))
        table = np.column_stack([columns_values[r] for r in wanted]) if n else np.zeros((0, 3))
    else:
        row_names = tuple(f"row {i + 1} (line {line})" for i, line in enumerate(lines))
        table = np.zeros((len(rows), 3))
        for i, cells in enumerate(rows):
            if len(cells) != len(names):
                raise InputError(f"{row_names[i]}: has {len(cells)} cells, the header {len(names)}", source=source)
            for j, role in enumerate(wanted):
                text = cells[index[role]].strip()
                try:
                    table[i, j] = float(text)
                except ValueError:
                    raise InputError(
                        f"{row_names[i]}, column {names[index[role]]}: not a number: {show(text)}", source=source
                    ) from None
    for i in range(table.shape[0]):
        for j, role in enumerate(wanted):
            value = table[i, j]
            column = names[index[role]]
            if not math.isfinite(value):
                raise InputError(
                    f"{row_names[i]}, column {column}: must be finite, got {float(value)!r}", source=source
                )
            if role == SIGMA and not value > 0.0:
                raise InputError(f"{row_names[i]}, column {column}: must be > 0, got {float(value)!r}", source=source)
            if role in CONTROLS and not value > 0.0:
                raise InputError(f"{row_names[i]}, column {column}: must be > 0, got {float(value)!r}", source=source)
    x = table[:, 0] * CONTROLS[control][control_unit]
    return DataTable(source, control, observable, unit, x, table[:, 1].copy(), table[:, 2].copy(), row_names)
