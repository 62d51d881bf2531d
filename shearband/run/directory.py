"""``shearband run``: a case to files, safe against kills and bad input.

Writes into the output directory:

* ``fields.pvd`` + ``frames/frame_NNNNN.vtu`` (ParaView time series),
* ``history.csv`` (one row per frame),
* ``checkpoint.npz`` (to resume), ``summary.json`` (how the run ended).

The case is validated before the directory is created.  The loop is
:meth:`~shearband.run.simulation.Simulation.run`; the files are written by
the trackers of :mod:`shearband.run.files`.  SIGINT and SIGTERM end the run
after the current step with a checkpoint; a solver failure stops it with a
named reason (exit 3) and keeps every frame so far and the last good state.
"""
from __future__ import annotations

import json
import shutil
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..io.atomic import atomic_write_json
from ..io.case import Case, load_case
from ..io.checkpoint import FILENAME as CHECKPOINT
from ..io.checkpoint import read_checkpoint
from ..io.history import HistoryWriter
from ..io.messages import one_line
from ..io.vtk import FieldWriter
from ..solvers.controller import SolverState
from .band import BandTracker
from .files import CheckpointTracker, Clock, FieldsTracker, HistoryTracker, history_columns
from .simulation import Simulation
from .summary import summary
from .trackers import InterruptFlag, Progress, Tracker

#: Files by which a directory is recognised as a run's (``--force`` deletes only such).
RUN_FILES = (CHECKPOINT, "summary.json", "fields.pvd", "history.csv")


class RunDirectory:
    """One run's directory: start or resume, run the loop, write the summary."""

    def __init__(self, case: Case, out_dir: Path, quiet: bool = True):
        self.case = case
        self.out = out_dir
        self.sim = Simulation(case)
        self.quiet = quiet
        self.interrupts = InterruptFlag()
        self.fingerprint = case.fingerprint()
        self.last = len(self.sim.times) - 1
        self.columns = history_columns(self.sim.frame(0, self.sim.initial_state()).observables)

    def analysis_trackers(self) -> list[Tracker]:
        """Trackers whose results go into ``summary.json``: the band's life."""
        return [BandTracker()]

    # -- lifecycle -----------------------------------------------------------
    def start(self) -> int:
        state = self.sim.initial_state()
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the output directory: {exc.strerror}", source=str(self.out)) from None
        self._remove_leftovers()
        self.clock = Clock(0.0)
        analysis = self.analysis_trackers()
        checkpoints = self._checkpoints(0, analysis)
        checkpoints.sim = self.sim
        checkpoints.save(checkpoints.point(state))  # resumable from here on
        fields = FieldWriter(self.out, self.sim.output_grid.faces)
        history = HistoryWriter(self.out / "history.csv", self.columns)
        return self._run(state, 0, analysis, fields, history, checkpoints)

    def resume(self) -> int:
        where = str(self.out / CHECKPOINT)
        try:
            ck = read_checkpoint(self.out)
        except ValueError as exc:
            raise InputError(f"cannot resume: {one_line(str(exc))}", source=where) from None
        if ck.fingerprint != self.fingerprint:
            raise InputError(f"the case differs from the one {self.out} was started with; "
                             "run it unchanged to resume, or use --force to start over",
                             source=self.case.source)
        if not 0 <= ck.n_frames <= self.last + 1 or ck.state.u.shape != (self.sim.grid.cells + 1,):
            raise InputError("cannot resume: the checkpoint does not fit the case", source=where)
        self._remove_leftovers()
        for name, count in ck.evaluations.items():
            if hasattr(self.sim.model, name):
                setattr(self.sim.model, name, count)
        self.clock = Clock(ck.wall_time)
        analysis = self.analysis_trackers()
        for tracker in analysis:
            prefix = f"{tracker.name}."
            tracker.restore({k[len(prefix):]: v for k, v in ck.trackers.items() if k.startswith(prefix)})
        if ck.n_frames == self.last + 1:
            return self._already_finished(ck.state, analysis)
        faces = self.sim.output_grid.faces
        try:
            fields = FieldWriter.reopen(self.out, faces, ck.n_frames)
            history = HistoryWriter.reopen(self.out / "history.csv", self.columns, ck.n_frames)
        except ValueError as exc:
            raise InputError(f"cannot resume: {one_line(str(exc))}", source=str(self.out)) from None
        return self._run(ck.state, ck.n_frames, analysis, fields, history,
                         self._checkpoints(ck.n_frames, analysis))

    def _checkpoints(self, n_frames: int, analysis: list[Tracker]) -> CheckpointTracker:
        return CheckpointTracker(self.out, self.fingerprint, self.clock, n_frames, self._evaluations, analysis)

    def _run(self, state: SolverState, first: int, analysis: list[Tracker], fields: FieldWriter,
             history: HistoryWriter, checkpoints: CheckpointTracker) -> int:
        progress = Progress(enabled=not self.quiet and sys.stderr.isatty())
        trackers = [*analysis, FieldsTracker(fields), HistoryTracker(history), checkpoints,
                    progress, self.interrupts]
        state, status = self.sim.run(trackers, state, first)
        final = state
        if self.sim.bad_frame:  # report the last frame's state, with the run's counters
            final = replace(checkpoints.at_frame[0], steps=state.steps, rejected=state.rejected,
                            newton_iterations=state.newton_iterations)
        self._write_summary(final, status, checkpoints.n_frames, analysis)
        if status["status"] == "stopped":
            print(f"shearband: run stopped: {one_line(str(self.sim.stop))}", file=sys.stderr)
            return self.sim.stop.exit_code
        if status["status"] == "interrupted":
            print(f"shearband: interrupted by {status['reason']}; continue with --resume", file=sys.stderr)
            return 128 + int(status["signal"])
        return 0

    def _already_finished(self, state: SolverState, analysis: list[Tracker]) -> int:
        try:
            done = json.loads((self.out / "summary.json").read_text())["status"] == "finished"
        except (OSError, ValueError, KeyError, TypeError):
            done = False
        if not done:  # killed between the last checkpoint and the summary
            for tracker in analysis:
                tracker.start(self.sim, state, self.last + 1)
            self._write_summary(state, {"status": "finished"}, self.last + 1, analysis)
        print(f"shearband: {self.out}: the run has already finished ({self.last + 1} frames); "
              "nothing to do", file=sys.stderr)
        return 0

    def _remove_leftovers(self) -> None:
        """Temporary files of writes that a kill cut short (the writers clean frames/)."""
        for leftover in self.out.glob(".*.tmp"):
            leftover.unlink(missing_ok=True)

    def _evaluations(self) -> dict[str, int]:
        model = self.sim.model
        return {"rate_evaluations": model.rate_evaluations,
                "jacobian_evaluations": model.jacobian_evaluations}

    def _write_summary(self, state: SolverState, status: dict[str, Any], n_frames: int,
                       analysis: list[Tracker]) -> None:
        status = {k: v for k, v in status.items() if k != "signal"}
        atomic_write_json(self.out / "summary.json",
                          summary(self.case, self.sim, state, status, self.clock(), n_frames,
                                  {t.name: t.summary() for t in analysis if t.summary() is not None}))


def _entries(directory: Path) -> list[Path]:
    """Entries of ``directory`` other than temporary files of an interrupted write."""
    return [p for p in directory.iterdir() if not (p.name.startswith(".") and p.name.endswith(".tmp"))]


def _prepare_directory(out_dir: Path, force: bool, resume: bool) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("exists and is not a directory", source=str(out_dir))
    if resume:
        if not (out_dir / CHECKPOINT).is_file():
            raise InputError("no checkpoint to resume from (run without --resume first)", source=str(out_dir))
        return
    if out_dir.exists() and _entries(out_dir):
        if not force:
            raise InputError("output directory exists and is not empty; "
                             "use --force to replace it or --resume to continue it", source=str(out_dir))
        if not any((out_dir / name).exists() for name in RUN_FILES):
            raise InputError("is not the output of a run (no checkpoint, summary, fields.pvd or "
                             "history.csv): not deleting it with --force", source=str(out_dir))
        shutil.rmtree(out_dir)


def run_case(case: Case, out_dir: Path, *, force: bool = False, resume: bool = False,
             quiet: bool = True) -> int:
    """Run a validated case into ``out_dir``; returns the exit code."""
    out_dir = Path(out_dir)
    run = RunDirectory(case, out_dir, quiet=quiet)
    _prepare_directory(out_dir, force, resume)
    if not quiet and case.q_source != "q":
        print(f"shearband: q_b = {case.loading.q:.6g} from omega = {case.loading.omega} rad/s "
              f"(tau = {case.tau:.4g} s)", file=sys.stderr)
    with run.interrupts.installed():
        return run.resume() if resume else run.start()


def run_case_file(path: str, out_dir: Path, overrides: list[str], *, force: bool = False,
                  resume: bool = False, quiet: bool = False) -> int:
    """``shearband run``: load and validate, then run."""
    case = load_case(path, overrides)
    return run_case(case, out_dir, force=force, resume=resume, quiet=quiet)
