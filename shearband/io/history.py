"""``history.csv``: one row of observables per saved frame."""
from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import numpy as np

from . import atomic


def _format_value(column: str, value: float | int) -> str:
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"history column {column!r}: a boolean is not a number")
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"history column {column!r} is not finite ({value!r})")
    return repr(number)


def _parse_value(text: str) -> float | int:
    try:
        return int(text)
    except ValueError:
        return float(text)


class HistoryWriter:
    """Write ``history.csv``: one row per saved frame.

    A new or reopened file is written whole and atomically; each row after
    that is appended in place (:func:`~shearband.io.atomic.durable_write_at`),
    so a row costs the same however many came before.

    Parameters
    ----------
    path : Path
        The CSV file; a new writer replaces it by a file with only the header.
    columns : list of str
        Column names, in order.
    """

    def __init__(self, path: Path, columns: list[str]):
        self._setup(path, columns)
        self._rows: list[dict[str, float | int]] = []
        self._lines: list[list[str]] = []
        self._write()

    def _setup(self, path: Path, columns: list[str]) -> None:
        if not columns or len(set(columns)) != len(columns):
            raise ValueError("history columns must be a non-empty list of distinct names")
        self.path = Path(path)
        self.columns = list(columns)

    @classmethod
    def reopen(cls, path: Path, columns: list[str], n_rows: int) -> HistoryWriter:
        """Continue ``path`` after its first ``n_rows`` rows, dropping later ones.

        Raises ``ValueError`` if the header differs from ``columns`` or the
        file has fewer rows.
        """
        self = cls.__new__(cls)
        self._setup(path, columns)
        if n_rows < 0:
            raise ValueError(f"n_rows must be >= 0, got {n_rows}")
        records: list[list[str]] = []
        if self.path.exists():
            with open(self.path, newline="", encoding="utf-8") as handle:
                records = list(csv.reader(handle))
            if not records or records[0] != self.columns:
                raise ValueError(f"{self.path}: header does not match columns {self.columns}")
            records = records[1:]
        if len(records) < n_rows:
            raise ValueError(f"{self.path} has {len(records)} rows, need {n_rows}")
        self._lines = records[:n_rows]
        try:
            self._rows = [
                {c: _parse_value(v) for c, v in zip(self.columns, line, strict=True)}
                for line in self._lines
            ]
        except ValueError as exc:
            raise ValueError(f"{self.path}: malformed row ({exc})") from exc
        self._write()
        atomic.remove_temp_files(self.path)
        return self

    @property
    def rows(self) -> list[dict[str, float | int]]:
        """The rows written so far, as dicts of numbers."""
        return [dict(row) for row in self._rows]

    def append(self, row: dict[str, float | int]) -> None:
        """Append one row and rewrite the file.

        Raises ``KeyError`` if a column is missing or unknown, ``ValueError``
        if a value is not finite (the file is then unchanged).
        """
        unknown = set(row) - set(self.columns)
        if unknown:
            raise KeyError(f"unknown history columns: {sorted(unknown)}")
        missing = [c for c in self.columns if c not in row]
        if missing:
            raise KeyError(f"history row lacks columns: {missing}")
        line = [_format_value(c, row[c]) for c in self.columns]
        record = {c: _parse_value(v) for c, v in zip(self.columns, line)}
        text = (",".join(line) + "\n").encode("utf-8")
        atomic.durable_write_at(self.path, text, self._size)  # appended: earlier rows untouched
        self._size += len(text)
        self._lines.append(line)
        self._rows.append(record)

    def _write(self) -> None:
        """The whole file, atomically (a new series, or a resume cutting it to its checkpoint)."""
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.columns)
        writer.writerows(self._lines)
        data = buffer.getvalue().encode("utf-8")
        atomic.atomic_write_bytes(self.path, data)
        self._size = len(data)


def read_history(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read ``history.csv`` into a dict of float64 arrays, one per column."""
    with open(path, newline="", encoding="utf-8") as handle:
        records = list(csv.reader(handle))
    if not records:
        raise ValueError(f"{path} is empty (no header)")
    header, body = records[0], records[1:]
    for number, line in enumerate(body, start=2):
        if len(line) != len(header):
            raise ValueError(f"{path}: line {number} has {len(line)} fields, not {len(header)}")
    return {
        name: np.array([float(line[k]) for line in body], dtype=np.float64)
        for k, name in enumerate(header)
    }
