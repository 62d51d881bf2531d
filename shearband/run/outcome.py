"""How a run ends: the :class:`RunResult` of the loop.

:meth:`~shearband.run.simulation.Simulation.run` returns a :class:`RunResult`
(the final state, how the run ended, its statistics); an OS error while a
tracker writes its files ends it as the stop :func:`output_failure` makes
of it, which names the user's file.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

from ..errors import OutputFailed, SolverStopped
from ..io.atomic import user_path
from ..solvers.controller import SolverState


@dataclass(frozen=True)
class RunResult:
    """How a run of :meth:`Simulation.run` ended.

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


def output_failure(exc: OSError) -> OutputFailed:
    """An OS error as a stop that names the user's file (never a temporary one)."""
    what = exc.strerror or type(exc).__name__
    if exc.filename is None:
        return OutputFailed(what)
    path = user_path(exc.filename)
    parent = os.path.dirname(path)
    if parent and not os.path.isdir(parent):  # the directory went away while the run wrote it
        return OutputFailed(f"{parent}: {what} (the directory was removed while the run wrote it)", parent)
    return OutputFailed(f"{path}: {what}", path)
