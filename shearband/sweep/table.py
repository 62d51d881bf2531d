"""``sweep.csv``: each point's outcome and results, read back from its directory.

A point's row is read by column name from its ``history.csv`` row at each
extract strain (:func:`~shearband.io.history.read_history`) and from its
``summary.json`` (:func:`~shearband.io.layout.read_summary`, used only when
its fingerprint is the point's case).  Cells follow history.csv's convention
(docs/model.md, "Missing values"): a cell is empty when the point has no such
value (no band, no theory at the band's rate, a point not run), ``band`` is
``true``/``false``.  See :mod:`shearband.sweep.execute` for the layout of ``DIR``.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..case.validation import Case
from ..errors import one_line
from ..io.atomic import atomic_write_text, is_link
from ..io.history import read_history
from ..io.layout import FIELDS_NC, HISTORY, SUMMARY, SWEEP_TABLE, read_summary
from .dataset import fields_fingerprint, match_strains
from .plan import SweepPlan, SweepPoint
from .result import PointOutcome

#: Columns of ``sweep.csv`` after the swept keys (history.csv row, then summary.json).
HISTORY_OBSERVABLES = [
    "band",
    "band_width",
    "participation_width",
    "band_contrast",
    "band_flow_fraction",
    "band_rate",
    "band_center",
    "band_chi",
    "band_v",
    "band_extent",
    "band_count",
    "stress",
    "dilation",
]
BAND_KEYS = ["peak_stress", "band_start_strain", "band_end_strain"]
THEORY_COLUMNS = {
    "hom_chi_qb": ("at_q_b", "chi_ss"),
    "hom_s_qb": ("at_q_b", "s_over_p"),
    "hom_v_qb": ("at_q_b", "v_over_v0"),
    "hom_chi_qband": ("at_band_rate", "chi_ss"),
    "hom_s_qband": ("at_band_rate", "s_over_p"),
    "hom_v_qband": ("at_band_rate", "v_over_v0"),
}
OBSERVABLES = ["strain", *HISTORY_OBSERVABLES, *BAND_KEYS, *THEORY_COLUMNS]
TRAILER = ["status", "wall_time", "reason", "directory"]
# ----------------------------------------------------------------------------- reading results


def point_summary(directory: Path, case: Case) -> dict[str, Any] | None:
    """The point's ``summary.json`` if it is readable and of this case (its fingerprint), else None."""
    summary = read_summary(directory)
    if summary is None or summary.get("fingerprint") != case.fingerprint():
        return None
    return summary


def foreign_files(directory: Path, case: Case) -> str:
    """What in a point's directory was written by another case than the point's (its
    ``summary.json``, its ``fields.nc``: ``"summary.json and fields.nc"``), or ""."""
    fingerprint = case.fingerprint()
    foreign = []
    summary = read_summary(directory)
    if summary is not None and summary.get("fingerprint") != fingerprint:
        foreign.append(SUMMARY)
    fields = directory / FIELDS_NC
    if fields.is_file() and not is_link(fields):
        written_by = fields_fingerprint(fields)
        if written_by is not None and written_by != fingerprint:
            foreign.append(FIELDS_NC)
    return " and ".join(foreign)


def stop_reason(summary: dict[str, Any]) -> str:
    """Why a run ended early, from its summary (``reason: detail``), or ""."""
    return one_line(": ".join(str(summary[k]) for k in ("reason", "detail") if summary.get(k)))


def _history(directory: Path) -> dict[str, np.ndarray]:
    try:
        return read_history(directory / HISTORY)
    except (OSError, ValueError):
        return {}


def _rows_at(history: dict[str, np.ndarray], strains: tuple[float, ...]) -> list[dict[str, float]]:
    """The history row at each of ``strains`` (frames fall on extract strains exactly), or {}."""
    column = history.get("strain")
    if column is None or not len(column):
        return [{} for _ in strains]
    frames = match_strains(column, strains)
    return [{name: float(values[i]) for name, values in history.items()} if i >= 0 else {} for i in frames]


def _history_cell(name: str, value: float | None) -> Any:
    """A history value as a sweep.csv value: None where missing (NaN), ``band`` a bool and
    ``band_count`` an int as history.csv writes them."""
    if value is None or math.isnan(value):
        return None
    if name == "band":
        return value != 0.0
    if name == "band_count":
        return int(value)
    return value


def _dig(data: Any, *keys: str) -> Any:
    for key in keys:
        if not isinstance(data, dict):
            return None
        data = data.get(key)
    return data


class SweepTable:
    """``sweep.csv`` and the outcome of each point."""

    def __init__(self, plan: SweepPlan, out_dir: Path, names: list[str]):
        self.plan, self.out, self.names = plan, out_dir, names
        self.outcomes: dict[int, PointOutcome] = {}
        self.columns = [*plan.keys, *OBSERVABLES, *TRAILER]
        #: each point's rows as sweep.csv text: a point's files are read, and its rows written, once
        self._lines: dict[int, str] = {}

    @property
    def path(self) -> Path:
        return self.out / SWEEP_TABLE

    def record(self, index: int, code: int, status: str | None = None, reason: str | None = None) -> PointOutcome:
        """Record how point ``index`` ended; ``status`` None: what its ``summary.json`` says.

        ``reason`` None: the summary's (for a stopped point).  A point without
        a summary of its case has failed.
        """
        point = self.plan.points[index]
        directory = self.out / self.names[index]
        summary = point_summary(directory, point.case)
        if status is None and summary is None:  # the run ended without a summary of this case
            status = "failed"
            if reason is None:
                other = read_summary(directory) is not None
                reason = f"its {SUMMARY} is another case's" if other else f"it left no {SUMMARY}"
        status = status or _dig(summary, "status") or "failed"
        if reason is None:
            reason = stop_reason(summary) if summary is not None and status == "stopped" else ""
        resumable = status == "interrupted" or (status == "stopped" and bool(_dig(summary, "resumable")))
        outcome = PointOutcome(
            index=index,
            label=point.label,
            directory=directory,
            status=status,
            reason=reason,
            code=int(code),
            resumable=resumable,
        )
        self.outcomes[index] = outcome
        self._lines[index] = self._text(self._rows(point, outcome, summary))
        return outcome

    def outcome(self, index: int) -> PointOutcome:
        """The recorded outcome of point ``index`` (``pending`` if none)."""
        point = self.plan.points[index]
        return self.outcomes.get(index) or PointOutcome(
            index=index, label=point.label, directory=self.out / self.names[index], status="pending"
        )

    def _rows(
        self, point: SweepPoint, outcome: PointOutcome | None, summary: dict[str, Any] | None
    ) -> list[dict[str, Any]]:
        history = _history(self.out / self.names[point.index]) if summary is not None else {}
        status = outcome.status if outcome is not None else "pending"
        reason = outcome.reason if outcome is not None else ""
        strains = self.plan.extract or (point.case.loading.strain,)
        rows = []
        for strain, found in zip(strains, _rows_at(history, strains)):
            row: dict[str, Any] = {**point.values, "strain": strain}
            row.update({k: _history_cell(k, found.get(k)) for k in HISTORY_OBSERVABLES})
            row.update({k: _dig(summary, "band", k) for k in BAND_KEYS})
            row.update(
                {c: _dig(summary, "homogeneous_theory", *p) for c, p in THEORY_COLUMNS.items() if c.endswith("_qb")}
            )
            # the theory at the band's rate at this strain (empty in history.csv for "none")
            row.update({c: _history_cell(c, found.get(c)) for c in THEORY_COLUMNS if c.endswith("_qband")})
            row.update(
                status=status,
                wall_time=_dig(summary, "run", "wall_time_s"),
                reason=reason,
                directory=self.names[point.index],
            )
            rows.append(row)
        return rows

    def _text(self, rows: list[dict[str, Any]] | None = None) -> str:
        """``rows`` as lines of sweep.csv (None: its header line)."""
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, self.columns, lineterminator="\n", extrasaction="ignore")
        if rows is None:
            writer.writeheader()
        for row in rows or ():
            writer.writerow({k: _cell(v) for k, v in row.items()})
        return buffer.getvalue()

    def write(self) -> None:
        """Write ``sweep.csv`` atomically (never through a link)."""
        for point in self.plan.points:
            if point.index not in self._lines:  # pending: its rows change only when it is recorded
                self._lines[point.index] = self._text(self._rows(point, None, None))
        text = self._text() + "".join(self._lines[p.index] for p in self.plan.points)
        atomic_write_text(self.path, text, follow=False)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)
