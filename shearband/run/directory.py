"""``shearband run``: a case to files, safe against kills, bad input and other writers.

Writes into the output directory (the names: :mod:`shearband.io.layout`)
the run itself:

* ``fields.nc`` (every frame's fields and scalars in one netCDF file,
  :mod:`shearband.io.netcdf`; one record appended per frame), the store
  every other file of frames is written from,
* ``checkpoint.npz`` (to resume), ``summary.json`` (how the run ended),
* ``.shearband-run.json`` (what the run owns there) and, while a process
  writes the directory, ``.shearband.lock`` (see :mod:`shearband.run.ownership`
  and :mod:`shearband.run.lock`);

and the exports of the store, each record written to them as it is stored:

* ``history.csv`` (one row per frame),
* ``fields.pvd`` + ``frames/frame_NNNNN.vtu`` (ParaView time series) and
  ``kymograph.vtr`` (the fields over strain and y, written when the run
  ends, however it ends; a failure to write it is a warning, never a lost
  run), unless ``output.vtk = false``.

The case is validated before the directory is created.  The loop is
:meth:`~shearband.run.simulation.Simulation.run`; the files are written by
the trackers of :mod:`shearband.run.files`.  SIGINT, SIGTERM, SIGHUP,
SIGUSR1 and the other signals that would end the process
(:func:`~shearband.run.trackers.stop_signals`) end the run after the
current step with a checkpoint; a solver
failure or the wall-time limit stops it with a named reason (exit 3), an OS
error while writing with reason ``"I/O error"`` (exit 4); either way every
frame so far and the last good state are kept, and ``summary.json`` says
whether ``--resume`` continues.  A resume checks ``fields.nc`` against the
checkpoint (its digest: a store that differs is refused, exit 2), cuts it to
the checkpoint's frames, then brings the exports to those records: what is
missing, damaged or past them is written again or removed, not refused.  It
needs no ``--set``: the manifest keeps the run's.
``--force`` deletes only the files a run's manifest lists, never a directory
without one, the current directory or one above it.

:func:`run_case` returns a :class:`~shearband.run.outcome.RunOutcome` and
raises the project's errors (:mod:`shearband.errors`); it prints nothing:
what a caller wants to show goes to the
:class:`~shearband.run.trackers.Progress` it passes.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..case.validation import Case, load_case
from ..errors import InputError, OutputFailed, one_line
from ..io.atomic import atomic_write_json, remove_temp_files
from ..io.checkpoint import Checkpoint, check_fits, read_checkpoint
from ..io.layout import CHECKPOINT, FIELDS_NC, FRAMES_DIR, MANIFEST, RUN_FILES, SUMMARY, read_summary
from ..io.netcdf import FieldsDataset, check_fields
from ..io.record import Export, Layout
from ..physics.jit import reporting
from ..solvers.controller import SolverState
from .band import BandTracker
from .files import (
    CheckpointTracker,
    Clock,
    StoreTracker,
    dataset_layout,
    export_warning,
    exports,
)
from .forecast import projected_steps_warning
from .lock import RunLock
from .outcome import RunOutcome, output_failure
from .ownership import (
    check_directory,
    prepare_directory,
    refuse_sweep_point,
    remove_if_bare,
    remove_listed,
    resume_overrides,
    run_manifest,
)
from .ownership import write_manifest as _write_manifest
from .simulation import Simulation
from .steady import SteadyTracker
from .summary import summary
from .trackers import BadEntry, InterruptFlag, Progress, Tracker, WallTimeLimit, check_state

__all__ = ["RESUMABLE", "RunDirectory", "run_case", "run_case_file"]

#: Stops after which ``--resume`` continues the run (the others would stop again).
RESUMABLE = ("wall-time limit", "I/O error")


class RunDirectory:
    """One run's directory: start or resume, run the loop, write the summary."""

    def __init__(
        self,
        case: Case,
        out_dir: Path,
        max_wall: float | None = None,
        progress: Progress | None = None,
        overrides: Sequence[str] = (),
    ):
        self.case = case
        self.overrides = tuple(overrides)  # the case's --set texts, kept in the manifest for --resume
        self.out = Path(out_dir)
        self.sim = Simulation(case)
        self.progress = progress if progress is not None else Progress()
        self.max_wall = max_wall if max_wall is not None else case.numerics.max_wall
        self.interrupts = InterruptFlag()
        self._warnings: list[str] = []
        self.fingerprint = case.fingerprint()
        self.last = len(self.sim.times) - 1
        self.template = self.sim.frame(0, self.sim.initial_state())

    def layout(self) -> Layout:
        """What the run's ``fields.nc`` holds (its fields and columns, as frame 0 has them)."""
        return dataset_layout(self.case, self.sim.output_grid.faces, self.template, len(self.sim.times))

    def analysis_trackers(self) -> list[Tracker]:
        """Trackers whose results go into ``summary.json``: the band's life, the segments' settling."""
        return [BandTracker(), SteadyTracker()]

    def exports(self, layout: Layout) -> list[Export]:
        """The exports of this run's store: ``history.csv`` and, unless ``output.vtk = false``,
        the VTU/PVD series and the kymograph."""
        return exports(self.out, layout, vtk=self.case.output.vtk, limit=len(self.sim.times))

    # -- lifecycle -----------------------------------------------------------
    def start(self) -> RunOutcome:
        state = self.sim.initial_state()
        self._remove_leftovers()
        self.clock = Clock(0.0)
        analysis = self.analysis_trackers()
        checkpoints = self._checkpoints(0, analysis)
        layout = self.layout()
        try:
            checkpoints.save((state, self.sim.evaluations()), {})  # resumable from here on
            # (a resume writes it if a kill came first)
            _write_manifest(self.out, run_manifest(len(self.sim.times), self.overrides))
            store = FieldsDataset(self.out / FIELDS_NC, layout)
            chosen = self.exports(layout)
            for export in chosen:
                export.sync(store, 0)
        except OSError as exc:  # nothing computed yet: leave nothing behind
            remove_listed(self.out, run_manifest(len(self.sim.times)))
            raise output_failure(exc) from None
        return self._run(state, 0, analysis, store, chosen, checkpoints)

    def resume(self) -> RunOutcome:
        where = str(self.out / CHECKPOINT)
        try:
            ck = read_checkpoint(self.out)
            check_fits(ck, self.sim.times)
        except ValueError as exc:
            raise InputError(f"cannot resume: {one_line(str(exc))}", source=where) from None
        except OSError as exc:
            raise InputError(f"cannot resume: {exc.strerror or exc}", source=where) from None
        if ck.fingerprint != self.fingerprint:
            raise InputError(
                f"the case differs from the one {self.out} was started with; "
                "run it unchanged to resume, or use --force to start over",
                source=self.case.source,
            )
        if ck.state.u.shape != (self.sim.grid.cells + 1,):
            raise InputError("cannot resume: the checkpoint does not fit the case", source=where)
        analysis = self.analysis_trackers()
        states = {name: _entries(ck, name) for name in [*(t.name for t in analysis), StoreTracker.name]}
        try:
            for tracker in analysis:
                check_state(tracker.name, states[tracker.name], tracker.state_spec(self.sim.context))
            check_state(StoreTracker.name, states[StoreTracker.name], StoreTracker.STATE)
        except BadEntry as exc:
            raise InputError(f"cannot resume: not a valid checkpoint: {exc}", source=where) from None
        self._check_store(ck)
        try:
            _write_manifest(self.out, run_manifest(len(self.sim.times), self.overrides))
        except OSError as exc:
            raise output_failure(exc) from None
        self._remove_leftovers()
        self.sim.count_evaluations_from(ck.evaluations)
        self.clock = Clock(ck.wall_time)
        for tracker in analysis:
            tracker.restore(states[tracker.name])
        n, layout = ck.n_frames, self.layout()
        try:
            if n == 0:
                store = FieldsDataset(self.out / FIELDS_NC, layout)
            else:
                store = FieldsDataset.reopen(self.out / FIELDS_NC, layout, n, ck.trackers.get("netcdf.digest"))
            chosen = self.exports(layout)
            known = states[StoreTracker.name]
            rebuilt = [name for e in chosen if not e.at_end for name in e.sync(store, n, known=known.get(e.key))]
            links = [name for e in chosen for name in getattr(e, "replaced_links", ())]
            if links:
                self._warn(
                    f"warning: {self.out}: {', '.join(links)} {'was a link' if len(links) == 1 else 'were links'} "
                    f"(not followed, the target left alone): rebuilt from {FIELDS_NC}"
                )
        except ValueError as exc:  # (checked above: only if the file changed since)
            raise InputError(f"cannot resume: {one_line(str(exc))}", source=str(self.out)) from None
        except OSError as exc:
            raise output_failure(exc) from None
        if n == self.last + 1:
            return self._already_finished(ck.state, analysis, store, chosen, rebuilt)
        return self._run(ck.state, n, analysis, store, chosen, self._checkpoints(n, analysis))

    def _check_store(self, ck: Checkpoint) -> None:
        """``fields.nc`` holds the records ``ck`` counts, byte for byte (else exit 2, nothing written)."""
        n = ck.n_frames
        try:
            if n > 0:
                check_fields(self.out / FIELDS_NC, n, ck.trackers.get("netcdf.digest"))
        except ValueError as exc:
            raise InputError(
                f"cannot resume: {one_line(str(exc))} (the checkpoint counts {n} frames); use --force to start over",
                source=str(self.out),
            ) from None

    def _checkpoints(self, n_frames: int, analysis: list[Tracker]) -> CheckpointTracker:
        return CheckpointTracker(self.out, self.fingerprint, self.clock, n_frames, self.sim.evaluations, analysis)

    def _run(
        self,
        state: SolverState,
        first: int,
        analysis: list[Tracker],
        store: FieldsDataset,
        chosen: list[Export],
        checkpoints: CheckpointTracker,
    ) -> RunOutcome:
        stored = StoreTracker(store, chosen)
        checkpoints.trackers = [*analysis, stored]  # the store's digest, to check on resume
        trackers = [*analysis, stored, checkpoints, self.progress, self.interrupts]
        if self.max_wall is not None:
            trackers.append(WallTimeLimit(self.max_wall))
        try:
            result = self.sim.run(trackers, state, first)
        except Exception as exc:  # a programming error: the summary still says how far the run got
            self._summarize_failure(exc, state, checkpoints, analysis)
            raise
        state, status = result.state, result.as_status()
        final = state
        if result.bad_frame:  # report the last frame's state, with the run's counters
            final = replace(
                checkpoints.kept_state(bad_frame=True),
                steps=state.steps,
                rejected=state.rejected,
                newton_iterations=state.newton_iterations,
            )
        if status["status"] == "stopped":
            status["resumable"] = status["reason"] in RESUMABLE
        unwritten = self._write_summary(final, status, checkpoints.n_frames, analysis)
        if stored.warning:  # told at once only when the run finished (a resume writes it again)
            self._warn(stored.warning, tell=status["status"] == "finished")
        outcome = replace(self._outcome(status, checkpoints.n_frames, final, analysis), warnings=tuple(self._warnings))
        if status["status"] == "stopped":
            stop = result.stop
            assert stop is not None
            hint = "; continue with --resume" if status["resumable"] else ""
            if isinstance(stop, OutputFailed):
                hint = "; fix the cause, then continue with --resume"
            return replace(
                outcome, exit_code=stop.exit_code, message=f"run stopped: {one_line(str(stop))}{unwritten}{hint}"
            )
        if unwritten:
            return replace(outcome, exit_code=OutputFailed.exit_code, message=f"run {status['status']}, but{unwritten}")
        if status["status"] == "interrupted":
            return replace(
                outcome,
                exit_code=128 + int(status["signal"]),
                message=f"interrupted by {status['reason']}; continue with --resume",
            )
        return outcome

    def _summarize_failure(
        self, exc: Exception, state: SolverState, checkpoints: CheckpointTracker, analysis: list[Tracker]
    ) -> None:
        """``summary.json`` of a run an unexpected error ended: stopped, reason ``internal error``,
        its frames and wall time so far (resumable from the last checkpoint); best effort."""
        kept = checkpoints.kept_state() if hasattr(checkpoints, "accepted") else state
        status = {
            "status": "stopped",
            "reason": "internal error",
            "detail": one_line(f"{type(exc).__name__}: {exc}"),
            "resumable": True,
        }
        with contextlib.suppress(Exception):  # (the error that ended the run is the one to tell)
            self._write_summary(kept, status, checkpoints.n_frames, analysis)

    def _outcome(
        self, status: dict[str, Any], n_frames: int, state: SolverState, analysis: list[Tracker]
    ) -> RunOutcome:
        band = next((t.summary() for t in analysis if t.name == "band"), None)
        return RunOutcome(
            status=status["status"],
            exit_code=0,
            out_dir=self.out,
            n_frames=n_frames,
            final_state=state,
            strain=self.sim.strain_at(state.t),
            band=band,
            reason=status.get("reason"),
            detail=status.get("detail"),
            resumable=bool(status.get("resumable", status["status"] == "interrupted")),
        )

    def _already_finished(
        self,
        state: SolverState,
        analysis: list[Tracker],
        store: FieldsDataset,
        chosen: list[Export],
        rebuilt: list[str],
    ) -> RunOutcome:
        """A resume of a finished run: the exports brought to the store (those written at the end
        too), and the summary if a kill came before it."""
        self.sim.use_segment(self.sim.schedule.segment_at_time(state.t).index)  # (its final frame's model)
        done = (read_summary(self.out) or {}).get("status") == "finished"
        count = self.last + 1
        sample = self.sim.sample(state)
        for tracker in analysis:  # (restored: they see the run, but no step and no frame of it)
            tracker.start(self.sim.context, sample, count)
        for export in (e for e in chosen if e.at_end):
            try:
                rebuilt += export.sync(store, count)
            except Exception as exc:  # noqa: BLE001 - told as a warning, as at the end of a run
                self._warn(export_warning(export, exc, store))
        outcome = replace(self._outcome({"status": "finished"}, count, state, analysis), nothing_to_do=True)
        outcome = replace(outcome, warnings=tuple(self._warnings))
        if not done:  # killed between the last checkpoint and the summary
            unwritten = self._write_summary(state, {"status": "finished"}, count, analysis)
            if unwritten:
                return replace(
                    outcome,
                    exit_code=OutputFailed.exit_code,
                    message=f"{self.out}: the run has finished, but{unwritten}",
                )
        said = f"; rebuilt from {FIELDS_NC}: {rebuilt_text(rebuilt)}" if rebuilt else "; nothing to do"
        return replace(outcome, message=f"{self.out}: the run has already finished ({count} frames){said}")

    def _warn(self, text: str | None, tell: bool = True) -> None:
        """A warning that does not stop the run: to the outcome and (``tell``) the progress."""
        if text:
            self._warnings.append(text)
            if tell:
                self.progress.warn(text)

    def _remove_leftovers(self) -> None:
        """Temporary files of writes that a kill cut short (the writers clean frames/)."""
        remove_temp_files(self.out, (*RUN_FILES, MANIFEST))

    def _write_summary(self, state: SolverState, status: dict[str, Any], n_frames: int, analysis: list[Tracker]) -> str:
        """Write ``summary.json``; returns "" or, if it could not be written, a clause saying so."""
        status = {k: v for k, v in status.items() if k != "signal"}
        try:
            atomic_write_json(
                self.out / SUMMARY,
                summary(
                    self.case,
                    self.sim,
                    state,
                    status,
                    self.clock(),
                    n_frames,
                    {t.name: s for t in analysis if (s := t.summary()) is not None},
                ),
                follow=False,
            )
        except OSError as exc:
            return f" ({output_failure(exc).detail}: {SUMMARY} not written)"
        return ""


def _entries(ck: Checkpoint, name: str) -> dict[str, Any]:
    """Tracker ``name``'s entries of checkpoint ``ck`` (its ``name.`` prefix taken off)."""
    prefix = f"{name}."
    return {k[len(prefix) :]: v for k, v in ck.trackers.items() if k.startswith(prefix)}


def rebuilt_text(names: Sequence[str]) -> str:
    """What a resume rebuilt, in a few words: ``history.csv, fields.pvd, 3 frames``."""
    frames = [n for n in names if n.startswith(f"{FRAMES_DIR}/")]
    others = [n for n in names if n not in frames]
    return ", ".join([*others, *([f"{len(frames)} frame{'s' if len(frames) != 1 else ''}"] if frames else [])])


def run_case(
    case: Case,
    out_dir: Path,
    *,
    force: bool = False,
    resume: bool = False,
    max_wall: float | None = None,
    progress: Progress | None = None,
    overrides: Sequence[str] = (),
    sweep_point: bool = False,
) -> RunOutcome:
    """Run a validated case into ``out_dir``; returns how it ended (:class:`RunOutcome`).

    The directory is locked for the whole run: a second writer is refused
    (:class:`~shearband.errors.InputError`, exit 2) and changes nothing.  A
    directory that cannot be used (not empty without ``force``, a link where
    a run's file goes, a resume whose files do not match its checkpoint)
    raises :class:`~shearband.errors.InputError`; an OS error before the
    run starts :class:`~shearband.errors.OutputFailed`.  ``overrides``: the
    ``--set`` texts the case was made with, kept in the manifest for a resume
    (:func:`run_case_file`).  A point's directory of a running sweep is refused
    (:func:`~shearband.run.ownership.refuse_sweep_point`) unless ``sweep_point``: the run is
    that sweep's.
    """
    out_dir = Path(out_dir)
    progress = progress if progress is not None else Progress()
    with reporting(progress.warn, progress.note):  # the compiler's lines: a first compile, an unusable cache
        return _run_case(case, out_dir, force, resume, max_wall, progress, overrides, sweep_point)


def _run_case(
    case: Case,
    out_dir: Path,
    force: bool,
    resume: bool,
    max_wall: float | None,
    progress: Progress,
    overrides: Sequence[str],
    sweep_point: bool,
) -> RunOutcome:
    run = RunDirectory(case, out_dir, max_wall=max_wall, progress=progress, overrides=overrides)
    check_directory(out_dir, force, resume)
    if not sweep_point:
        refuse_sweep_point(out_dir)
    warning = projected_steps_warning(case)
    if warning:
        progress.warn(warning)
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"cannot create the output directory: {exc.strerror}", source=str(out_dir)) from None
    try:
        with RunLock(out_dir):
            try:
                prepare_directory(out_dir, force, resume, frames=len(run.sim.times))
            except OSError as exc:
                raise output_failure(exc) from None
            if case.q_source != "q":
                progress.note(
                    f"q_b = {case.loading.q:.6g} from omega = {case.loading.omega} rad/s (tau = {case.tau:.4g} s)"
                )
            with run.interrupts.installed():
                return run.resume() if resume else run.start()
    finally:
        if created:
            remove_if_bare(out_dir)


def run_case_file(
    path: str,
    out_dir: Path,
    overrides: list[str],
    *,
    force: bool = False,
    resume: bool = False,
    max_wall: float | None = None,
    progress: Progress | None = None,
) -> RunOutcome:
    """``shearband run``: load and validate, then run (:func:`run_case`).

    A resume applies the ``--set`` overrides the run was started with (kept in
    its manifest), so ``overrides`` may be left out; one that differs from
    them changes the case, and the resume is refused.
    """
    if resume:
        overrides = resume_overrides(Path(out_dir), overrides)
    case = load_case(path, overrides)
    return run_case(
        case, out_dir, force=force, resume=resume, max_wall=max_wall, progress=progress, overrides=overrides
    )
