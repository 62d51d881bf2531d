"""``history.csv``: one row of observables per saved frame, and its one reader.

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
import zlib
from collections.abc import Collection
from pathlib import Path

import numpy as np

from ..physics.observables import MISSING_COLUMNS
from . import atomic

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
    """Write ``history.csv``: one row per saved frame.

    A new or reopened file is written whole and atomically; each row after
    that is appended in place (:func:`~shearband.io.atomic.durable_write_at`),
    so a row costs the same however many came before.  The file is never
    written through a link.  :meth:`digest` is the file's row count, size and
    CRC-32 so far, kept as a running value (O(1) per row), which a checkpoint
    records so that a resume can check every row, not only the last.

    Parameters
    ----------
    path : Path
        The CSV file; a new writer replaces it by a file with only the header.
    columns : list of str
        Column names, in order.
    missing : collection of str
        The columns whose value may be missing (NaN, written as an empty cell).
    """

    def __init__(self, path: Path, columns: list[str], missing: Collection[str] = MISSING_COLUMNS):
        self._setup(path, columns, missing)
        self._lines: list[list[str]] = []
        self._write()

    def _setup(self, path: Path, columns: list[str], missing: Collection[str]) -> None:
        if not columns or len(set(columns)) != len(columns):
            raise ValueError("history columns must be a non-empty list of distinct names")
        self.path = Path(path)
        self.columns = list(columns)
        self.missing = frozenset(missing)
        self._size = 0  # bytes written, and their CRC-32 (set by _write, kept by append)
        self._crc = 0

    @classmethod
    def reopen(
        cls,
        path: Path,
        columns: list[str],
        n_rows: int,
        last_row: np.ndarray | None = None,
        missing: Collection[str] = MISSING_COLUMNS,
    ) -> HistoryWriter:
        """Continue ``path`` after its first ``n_rows`` rows, dropping later ones.

        Raises ``ValueError`` if the header differs from ``columns``, the file
        has fewer rows, a kept row is malformed or not of its frame (a
        ``frame`` column counting 0, 1, ...), or the last kept row differs
        from ``last_row`` (its values, as a checkpoint recorded them).  A
        missing file is only accepted for ``n_rows = 0``.
        """
        self = cls.__new__(cls)
        self._setup(path, columns, missing)
        self._lines = check_history(self.path, self.columns, n_rows, last_row)
        self._write()
        atomic.remove_temp_files(self.path.parent, [self.path.name])
        return self

    def digest(self) -> np.ndarray:
        """``[rows, size, crc32]`` of the file as written so far (int64; see :func:`check_history`)."""
        return np.array([len(self._lines), self._size, self._crc], dtype=np.int64)

    def last_values(self) -> np.ndarray:
        """The last row written, as float64 (empty before the first row; NaN: a missing value)."""
        return _values(self._lines[-1] if self._lines else [])

    def append(self, row: dict[str, float | int]) -> None:
        """Append one row at the end of the file (the rows before it are not rewritten).

        Raises ``KeyError`` if a column is missing or unknown, ``ValueError``
        if a value is not finite, other than NaN in a ``missing`` column (the
        file is then unchanged).
        """
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown history columns: {sorted(unknown)}")
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise KeyError(f"history row lacks columns: {missing}")
        line = [_format_value(c, row[c], self.missing) for c in self.columns]
        text = (",".join(line) + "\n").encode("utf-8")
        atomic.durable_write_at(self.path, text, self._size, follow=False)  # earlier rows untouched
        self._size += len(text)
        self._crc = zlib.crc32(text, self._crc)
        self._lines.append(line)

    def _write(self) -> None:
        """The whole file, atomically (a new series, or a resume cutting it to its checkpoint)."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows(self._lines)
        data = buffer.getvalue().encode("utf-8")
        atomic.atomic_write_bytes(self.path, data, follow=False)
        self._size = len(data)
        self._crc = zlib.crc32(data)


def _values(line: list[str]) -> np.ndarray:
    return np.array([float(_parse_value(v)) for v in line], dtype=np.float64)


def check_history(
    path: Path,
    columns: list[str],
    n_rows: int,
    last_row: np.ndarray | None = None,
    digest: np.ndarray | None = None,
    rows_max: int | None = None,
) -> list[list[str]]:
    """The first ``n_rows`` rows of ``path`` (as text fields), checked; nothing is written.

    Raises ``ValueError`` if the header differs from ``columns``, the file
    has fewer rows, a kept row is malformed or not of its frame (a ``frame``
    column counting 0, 1, ...), or the last kept row differs from
    ``last_row``.  With ``digest`` (``[rows, size, crc32]`` as
    :meth:`HistoryWriter.digest` gave it after ``n_rows`` rows) the header and
    those rows must be byte for byte what was written.  With ``rows_max``
    (the rows the whole run writes) what follows them may only be rows of
    the next frames (written after the checkpoint, before a kill) and a torn
    last row, and nothing at all after ``rows_max`` rows.  A missing file is
    only accepted for ``n_rows = 0``.
    """
    if n_rows < 0:
        raise ValueError(f"n_rows must be >= 0, got {n_rows}")
    records: list[list[str]] = []
    data: bytes | None = None
    try:
        data = atomic.read_own_bytes(path)
        records = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
        if not records or records[0] != columns:
            raise ValueError(f"{path}: header does not match columns {columns}")
        records = records[1:]
    except FileNotFoundError:
        pass
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a UTF-8 text file") from None
    if len(records) < n_rows:
        raise ValueError(f"{path} has {len(records)} rows, need {n_rows}")
    lines = records[:n_rows]
    frame = columns.index("frame") if "frame" in columns else None
    for number, line in enumerate(lines):
        try:
            values = [_parse_value(v) for v in line]
        except ValueError as exc:
            raise ValueError(f"{path}: row {number + 1} is malformed ({exc})") from None
        if len(values) != len(columns) or (frame is not None and values[frame] != number):
            raise ValueError(f"{path}: row {number + 1} is not the row of frame {number}")
    if last_row is not None and lines and not np.array_equal(_values(lines[-1]), last_row, equal_nan=True):
        raise ValueError(f"{path}: row {n_rows} is not the one the checkpoint recorded")
    if data is not None and (digest is not None or rows_max is not None):
        _check_bytes(Path(path), data, columns, n_rows, digest, rows_max)
    return lines


def _line_ends(data: bytes, count: int) -> int | None:
    """The offset just after the first ``count`` lines of ``data`` (None: fewer lines)."""
    position = 0
    for _ in range(count):
        end = data.find(b"\n", position)
        if end < 0:
            return None
        position = end + 1
    return position


def _check_bytes(
    path: Path, data: bytes, columns: list[str], n_rows: int, digest: np.ndarray | None, rows_max: int | None
) -> None:
    """The header and first ``n_rows`` rows against ``digest``, and what follows them."""
    end = _line_ends(data, n_rows + 1)
    if end is None:
        raise ValueError(f"{path} has fewer than {n_rows} whole rows")
    if digest is not None:
        rows, size, crc = (int(v) for v in np.asarray(digest).ravel()[:3])
        if rows != n_rows or size != end or crc != zlib.crc32(data[:end]):
            raise ValueError(
                f"{path}: its first {n_rows} rows are not the ones the run wrote (a row was edited, added or removed)"
            )
    if rows_max is None:
        return
    tail = data[end:]
    if n_rows >= rows_max:
        if tail:
            raise ValueError(f"{path} has more than the run's {rows_max} rows")
        return
    *whole, _torn = tail.split(b"\n")  # (the last piece: empty, or a row torn by a kill)
    frame = columns.index("frame") if "frame" in columns else None
    for offset, line in enumerate(whole):
        number = n_rows + offset
        fields = line.decode("utf-8", "replace").split(",")
        if number >= rows_max or len(fields) != len(columns) or (frame is not None and fields[frame] != str(number)):
            raise ValueError(
                f"{path}: row {number + 1} is not a row the run wrote (of frame {number}, of at most {rows_max})"
            )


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
