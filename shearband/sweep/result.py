"""What a sweep returns and what it tells as it goes.

:class:`SweepResult` is the value of :func:`~shearband.sweep.execute.run_sweep`:
one :class:`PointOutcome` per point (in the plan's order), the path of
``sweep.csv``, the signal that stopped the sweep (if any) and the exit code
the command line gives for it; :meth:`SweepResult.to_xarray` and
:meth:`SweepResult.to_dataframe` read ``sweep.nc`` (the ``[data]`` extra).  A :class:`SweepReporter` is told each event
(the default tells nobody: the library prints nothing; the command line
passes :class:`~shearband.sweep.report.ConsoleReporter`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..io.labelled import open_dataset
from ..io.layout import SWEEP_DATASET

#: Statuses of a point that has run to an end (the others: ``interrupted``, ``pending``).
ENDED = ("finished", "stopped", "failed")


@dataclass(frozen=True)
class PointOutcome:
    """How one point of a sweep stands.

    ``status`` is ``"finished"``, ``"stopped"`` (``reason`` says why;
    ``resumable``: ``--resume`` continues it, e.g. after a wall-time limit),
    ``"failed"`` (an exception, or no ``summary.json``), ``"interrupted"``
    (by a signal: resumable) or ``"pending"`` (not run by this sweep and not
    done before).  ``code`` is the point's exit code (0 finished, 3 stopped
    or failed, 4 an I/O error, 128 + N a signal; 0 for a pending point).
    """

    index: int
    label: str
    directory: Path
    status: str
    reason: str = ""
    code: int = 0
    resumable: bool = False

    @property
    def ended(self) -> bool:
        """Whether the point ran to an end (finished, stopped or failed)."""
        return self.status in ENDED

    @property
    def unsuccessful(self) -> bool:
        """Whether the point ended without finishing (what makes a sweep exit 3)."""
        return self.ended and self.status != "finished"


@dataclass(frozen=True)
class SweepResult:
    """Every point's outcome, ``sweep.csv``, and how the sweep ended.

    ``signal`` is the number of the signal that stopped the sweep (None: it
    ran every point it had to); ``workers`` how many points ran at once.
    """

    directory: Path
    table: Path
    points: tuple[PointOutcome, ...]
    signal: int | None = None
    workers: int = 1

    @property
    def dataset(self) -> Path:
        """``sweep.nc``."""
        return self.directory / SWEEP_DATASET

    def to_xarray(self) -> Any:
        """``sweep.nc`` as an ``xarray.Dataset`` (in memory): the observables over the swept keys'
        dimensions (``loading_q``, ``tapping_preset``, ...) and ``strain``, the profiles over ``y``.

        ``ImportError`` naming the ``[data]`` extra without xarray.
        """
        return open_dataset(self.dataset)

    def to_dataframe(self) -> Any:
        """``sweep.nc`` without its profiles as a ``pandas.DataFrame``: one row per point and
        extract strain, indexed by the swept keys' dimensions and ``strain`` (a point's own values
        repeated on its rows); ``band`` a nullable boolean, ``band_count`` a nullable integer (NA:
        no value), the text columns strings (``reason`` ``""`` where there is none).

        ``ImportError`` naming the ``[data]`` extra without xarray (which brings pandas).
        """
        ds = self.to_xarray()
        table = ds.drop_dims("y") if "y" in ds.dims else ds
        frame = table.to_dataframe()
        kinds = {"band": "boolean", "band_count": "Int64"}
        return frame.astype({name: kind for name, kind in kinds.items() if name in frame.columns})

    @property
    def done(self) -> int:
        """Points that ran to an end (now or in an earlier run of the sweep)."""
        return sum(1 for p in self.points if p.ended)

    @property
    def unsuccessful(self) -> tuple[PointOutcome, ...]:
        """The points that ended without finishing (stopped or failed)."""
        return tuple(p for p in self.points if p.unsuccessful)

    @property
    def exit_code(self) -> int:
        """The command line's code: 128 + the signal, 3 if a point did not finish, else 0."""
        if self.signal is not None:
            return 128 + self.signal
        return 3 if self.unsuccessful else 0


class SweepReporter:
    """Hooks a sweep calls as it goes; this one does nothing (subclass it to tell a user)."""

    def workers_capped(self, requested: int, cores: int) -> None:
        """``--workers`` was more than the cores available: ``cores`` run at once."""

    def begin(self, total: int, done: list[PointOutcome]) -> None:
        """The points start: ``total`` in the sweep, ``done`` those that ended in an earlier run."""

    def point(self, outcome: PointOutcome) -> None:
        """A point that this sweep ran has ended (or was interrupted)."""

    def end(self) -> None:
        """No more points will end (normally, or the sweep is stopping)."""
