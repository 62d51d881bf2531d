"""``history.csv``: one row of observables per saved frame (an export of ``fields.nc``), and its one reader.

Cells (docs/model.md, "Missing values"): an integer as itself, a float by
``repr`` (it reads back bit for bit), a boolean as ``true``/``false``, and a
missing value (NaN, allowed only in the columns a writer is given as
``missing``: by default :data:`~shearband.physics.observables.MISSING_COLUMNS`)
as an empty cell.  :func:`read_history` gives NaN for an empty cell and 1.0/0.0
for ``true``/``false``.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..physics.observables import MISSING_COLUMNS
from . import atomic
from .record import Record, RecordSource

#: The cells of a boolean column.
TRUE, FALSE = "true", "false"


def _format_value(column: str, value: float | int | bool, missing: Collection[str]) -> str:
    if isinstance(value, (bool, np.bool_)):
        return TRUE if value else FALSE
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    if math.isnan(number) and column in missing:
        return ""
    if not math.isfinite(number):
        raise ValueError(f"history column {column!r} is not finite ({value!r})")
    return repr(number)


def _parse_value(text: str) -> float | int:
    """One cell: an int, a float, NaN (empty) or 1/0 (``true``/``false``)."""
    if text == "":
        return math.nan
    if text in (TRUE, FALSE):
        return int(text == TRUE)
    try:
        return int(text)
    except ValueError:
        return float(text)


class HistoryWriter:
    """Write ``history.csv``: one row per saved frame (an export of the store's records).

    ``HistoryWriter(path, columns)`` starts a new file (only the header);
    :meth:`attach` writes nothing, for :meth:`sync` to bring the file to the
    store's records.  A whole file is written atomically; each row after that
    is appended in place (:func:`~shearband.io.atomic.durable_write_at`), so a
    row costs the same however many came before.  The file is never written
    through a link.

    Parameters
    ----------
    path : Path
        The CSV file.
    columns : list of str
        Column names, in order.
    missing : collection of str
        The columns whose value may be missing (NaN, written as an empty cell).
    """

    at_end = False
    key = "history"

    def __init__(self, path: Path, columns: list[str], missing: Collection[str] = MISSING_COLUMNS):
        self._setup(path, columns, missing)
        self._write(self._text([]))

    @classmethod
    def attach(cls, path: Path, columns: list[str], missing: Collection[str] = MISSING_COLUMNS) -> HistoryWriter:
        """A writer of ``path`` that has written nothing yet (:meth:`sync` it to the store)."""
        self = cls.__new__(cls)
        self._setup(path, columns, missing)
        return self

    def _setup(self, path: Path, columns: list[str], missing: Collection[str]) -> None:
        if not columns or len(set(columns)) != len(columns):
            raise ValueError("history columns must be a non-empty list of distinct names")
        self.path = Path(path)
        self.columns = list(columns)
        self.missing = frozenset(missing)
        self._size = 0  # bytes written (set by _write, kept by append)

    def sync(self, source: RecordSource, count: int, force: bool = False, known: Any = None) -> list[str]:
        """Make the file hold the first ``count`` records of ``source`` (rewritten whole, atomically,
        unless it holds exactly them, byte for byte); returns ``[path name]`` if it was written."""
        text = self._text(source.values(count))
        atomic.remove_temp_files(self.path.parent, [self.path.name])
        try:
            same = not force and atomic.read_own_bytes(self.path) == text
        except OSError:
            same = False
        if same:
            self._size = len(text)
            return []
        self._write(text)
        return [self.path.name]

    def append(self, row: Record | Mapping[str, Any]) -> None:
        """Append one row (a record, or values by column) at the end of the file (the rows before
        it are not rewritten).

        Raises ``KeyError`` if a column is missing or unknown, ``ValueError``
        if a value is not finite, other than NaN in a ``missing`` column (the
        file is then unchanged).
        """
        text = self._line(row.values if isinstance(row, Record) else row)
        atomic.durable_write_at(self.path, text, self._size, follow=False)  # earlier rows untouched
        self._size += len(text)

    def finish(self, source: RecordSource, count: int) -> None:
        """Nothing is left to write when a run ends."""

    def state(self) -> None:
        """Nothing: :meth:`sync` compares the whole file with the records."""

    def _line(self, row: Mapping[str, Any]) -> bytes:
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown history columns: {sorted(unknown)}")
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise KeyError(f"history row lacks columns: {missing}")
        return (",".join(_format_value(c, row[c], self.missing) for c in self.columns) + "\n").encode("utf-8")

    def _text(self, rows: list[dict[str, Any]]) -> bytes:
        return (",".join(self.columns) + "\n").encode("utf-8") + b"".join(self._line(r) for r in rows)

    def _write(self, data: bytes) -> None:
        """The whole file, atomically."""
        atomic.atomic_write_bytes(self.path, data, follow=False)
        self._size = len(data)


def read_history(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read ``history.csv`` into a dict of float64 arrays, one per column.

    An empty cell (a missing value) reads as NaN, ``true``/``false`` as
    1.0/0.0.  The one reader of the file (not followed if a link).  Raises
    ``ValueError`` if it is empty, a line has the wrong number of fields or
    a value is not a number; ``OSError`` if it cannot be read.
    """
    try:
        records = list(csv.reader(io.StringIO(atomic.read_own_text(path), newline="")))
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a UTF-8 text file") from None
    if not records:
        raise ValueError(f"{path} is empty (no header)")
    header, body = records[0], records[1:]
    for number, line in enumerate(body, start=2):
        if len(line) != len(header):
            raise ValueError(f"{path}: line {number} has {len(line)} fields, not {len(header)}")
    try:
        return {
            name: np.array([float(_parse_value(line[k])) for line in body], dtype=np.float64)
            for k, name in enumerate(header)
        }
    except ValueError as exc:
        raise ValueError(f"{path}: a value is not a number ({exc})") from None
