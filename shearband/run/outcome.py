"""How a run ends: the :class:`RunResult` of the loop, the :class:`RunOutcome` of a run directory.

:meth:`~shearband.run.simulation.Simulation.run` returns a :class:`RunResult`
(the final state, how the run ended, its statistics); an OS error while a
tracker writes its files ends it as the stop :func:`output_failure` makes
of it, which names the user's file.  :func:`~shearband.run.directory.run_case`
returns a :class:`RunOutcome`: how the run ended as the command line tells
it (exit code, message, warnings), and where its files are
(:meth:`RunOutcome.to_xarray`: ``fields.nc`` as an ``xarray.Dataset``).
"""

from __future__ import annotations

import errno
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import OutputFailed, SolverStopped
from ..io.atomic import user_path
from ..io.history import read_history
from ..io.labelled import open_dataset
from ..io.layout import CHECKPOINT, FIELDS_NC, HISTORY, KYMOGRAPH, PVD, SUMMARY, frame_path, read_summary
from ..solvers.controller import SolverState


@dataclass(frozen=True)
class RunResult:
    """How a run of :meth:`~shearband.run.simulation.Simulation.run` ended.

    ``status`` is ``"finished"``, ``"stopped"`` (``reason`` and ``detail`` of
    the :class:`~shearband.errors.SolverStopped` kept as ``stop``) or
    ``"interrupted"`` (``reason`` names the signal, ``signal`` is its number).
    ``state`` is the state the loop ended in; ``bad_frame`` says the run
    stopped on a frame with non-finite values, so that ``state`` is past the
    last good frame and what is kept is that frame's state.
    """

    state: SolverState
    status: str
    reason: str | None = None
    detail: str | None = None
    signal: int | None = None
    stop: SolverStopped | None = None
    bad_frame: bool = False
    #: what the steady-state tracker found (``summary.json["segments"]``), when it ran
    segments: dict[str, Any] | None = None

    @property
    def finished(self) -> bool:
        return self.status == "finished"

    @property
    def stats(self) -> dict[str, int]:
        """Steps, rejected steps and Newton iterations (or sweeps) of the run."""
        return self.state.stats()

    def as_status(self) -> dict[str, Any]:
        """The status as a dict: ``status``, and ``reason`` with ``detail`` or ``signal``."""
        if self.status == "stopped":
            return {"status": "stopped", "reason": self.reason, "detail": self.detail}
        if self.status == "interrupted":
            return {"status": "interrupted", "reason": self.reason, "signal": self.signal}
        return {"status": self.status}


#: What an ``errno`` of a failed write means for the user, said after its text.
CAUSES = {
    errno.ENOSPC: "the disk is full",
    errno.EDQUOT: "the disk quota is used up",
    errno.EFBIG: "the file would pass the file size limit, ulimit -f",
}


def output_failure(exc: OSError) -> OutputFailed:
    """An OS error as a stop that names the user's file (never a temporary one) and, for a full
    disk or the file size limit, the cause."""
    what = exc.strerror or type(exc).__name__
    cause = CAUSES.get(exc.errno) if exc.errno is not None else None
    if cause and cause not in what:
        what = f"{what} ({cause})"
    if exc.filename is None:
        return OutputFailed(what)
    path = user_path(exc.filename)
    parent = os.path.dirname(path)
    if parent and not os.path.isdir(parent):  # the directory went away while the run wrote it
        return OutputFailed(f"{parent}: {what} (the directory was removed while the run wrote it)", parent)
    return OutputFailed(f"{path}: {what}", path)


@dataclass(frozen=True)
class RunOutcome:
    """How a run into a directory ended, and where its files are.

    ``status`` is ``"finished"``, ``"stopped"`` (``reason`` names why,
    ``detail`` says more; ``resumable`` whether ``--resume`` continues) or
    ``"interrupted"`` (``reason`` names the signal).  ``exit_code`` is the
    command line's: 0, 3 (stopped), 4 (an I/O error, or ``summary.json`` not
    written), 128 + the signal.  ``message`` is the one line the command line
    reports on stderr (None: nothing to report).  ``band`` is the band
    section of ``summary.json``; ``final_state`` the state the run kept and
    ``strain`` its nominal strain.  ``nothing_to_do``: a resume found the
    run finished.  ``warnings``: one-line warnings that did not stop the run
    (e.g. ``kymograph.vtr`` not written), also passed to the run's
    :class:`~shearband.run.trackers.Progress`.
    """

    status: str
    exit_code: int
    out_dir: Path
    n_frames: int
    final_state: SolverState
    strain: float
    band: dict[str, Any] | None = None
    reason: str | None = None
    detail: str | None = None
    resumable: bool = False
    message: str | None = None
    nothing_to_do: bool = False
    warnings: tuple[str, ...] = ()

    @property
    def summary_path(self) -> Path:
        return self.out_dir / SUMMARY

    @property
    def history_path(self) -> Path:
        return self.out_dir / HISTORY

    @property
    def checkpoint_path(self) -> Path:
        return self.out_dir / CHECKPOINT

    @property
    def pvd_path(self) -> Path:
        return self.out_dir / PVD

    @property
    def dataset_path(self) -> Path:
        """``fields.nc``."""
        return self.out_dir / FIELDS_NC

    @property
    def kymograph_path(self) -> Path:
        return self.out_dir / KYMOGRAPH

    @property
    def frame_paths(self) -> list[Path]:
        """The frame files, in order."""
        return [frame_path(self.out_dir, k) for k in range(self.n_frames)]

    def history(self) -> dict[str, np.ndarray]:
        """``history.csv`` as float64 arrays, one per column."""
        return read_history(self.history_path)

    def summary(self) -> dict[str, Any] | None:
        """``summary.json`` (None if it could not be written)."""
        return read_summary(self.out_dir)

    def to_xarray(self) -> Any:
        """``fields.nc`` as an ``xarray.Dataset`` in memory (``ImportError`` naming the ``[data]``
        extra without xarray)."""
        return open_dataset(self.dataset_path)
