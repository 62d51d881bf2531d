"""``shearband run``: a case to files, safe against kills and bad input.

Writes into the output directory:

* ``fields.pvd`` + ``frames/frame_NNNNN.vtu`` (ParaView time series),
* ``history.csv`` (one row per frame),
* ``checkpoint.npz`` (to resume), ``summary.json`` (how the run ended).

Every file is written atomically, and in an order that keeps the directory
resumable after a kill at any instant: a checkpoint of the initial state
comes first, and each checkpoint is written after the frames and history rows
it counts (a resume truncates the series to the checkpoint's frame count).
The case is validated before the directory is created.  SIGINT and SIGTERM
end the run after the current step with a checkpoint; a solver failure stops
it with a named reason (exit 3) and keeps every frame so far and the last
good state.
"""
from __future__ import annotations

import json
import math
import shutil
import signal
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..errors import InputError, SolverStopped
from ..io.atomic import atomic_write_json
from ..io.case import Case, load_case
from ..io.checkpoint import FILENAME as CHECKPOINT
from ..io.checkpoint import read_checkpoint, save_checkpoint
from ..io.history import HistoryWriter
from ..io.messages import one_line
from ..io.vtk import FieldWriter
from ..solvers.controller import SolverState
from .simulation import Frame, Simulation
from .summary import summary

HISTORY_COLUMNS = ["frame", "time", "strain", "stress", "band_width", "band_center", "band_chi",
                   "mean_chi", "dilation", "steps"]
#: Files by which a directory is recognised as a run's (``--force`` deletes only such).
RUN_FILES = (CHECKPOINT, "summary.json", "fields.pvd", "history.csv")


class Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextmanager
def _signals_set_flag(flag: dict[str, int]) -> Iterator[None]:
    """SIGINT/SIGTERM set ``flag['signum']``; the run stops after the current step."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, _frame):
        flag["signum"] = signum

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class Progress:
    """A tqdm bar over nominal strain, only on a terminal."""

    def __init__(self, total: float, q_b: float, enabled: bool, initial: float = 0.0):
        self.bar = None
        self.q_b = q_b
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="strain", unit_scale=False,
                            bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} strain [{elapsed}<{remaining}]")

    def update(self, state: SolverState) -> None:
        if self.bar is not None:
            self.bar.n = min(state.t * self.q_b, self.bar.total)
            self.bar.set_postfix(steps=state.steps, refresh=False)
            self.bar.refresh() if self.bar.n >= self.bar.total else self.bar.update(0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _snapshot(state: SolverState) -> SolverState:
    """An independent copy of ``state`` (the controller replaces, never edits, its arrays)."""
    history = {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in state.history.items()}
    return replace(state, u=state.u.copy(), history=history)


def _finite(frame: Frame) -> bool:
    numbers = [frame.time, frame.strain, frame.stress, *frame.observables.values()]
    return all(math.isfinite(float(x)) for x in numbers) and all(
        bool(np.all(np.isfinite(v))) for v in frame.fields.values())


class RunDirectory:
    """The files of one run and the loop that fills them."""

    def __init__(self, case: Case, out_dir: Path, quiet: bool = True):
        self.case = case
        self.out = out_dir
        self.sim = Simulation(case)
        self.quiet = quiet
        self.flag: dict[str, int] = {}
        self.fingerprint = case.fingerprint()
        self.exact = self.sim.exact_restart_anywhere
        self.last = len(self.sim.times) - 1

    # -- lifecycle -----------------------------------------------------------
    def start(self) -> int:
        state = self.sim.initial_state()
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create the output directory: {exc.strerror}", source=str(self.out)) from None
        self._remove_leftovers()
        self._clock(0.0)
        self.n_frames = 0
        self._checkpoint(state, 0)  # resumable from here on
        self.fields = FieldWriter(self.out, self.sim.output_grid.faces)
        self.history = HistoryWriter(self.out / "history.csv", HISTORY_COLUMNS)
        return self._loop(state, 0)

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
        state, self.n_frames = ck.state, ck.n_frames
        self._remove_leftovers()
        for name, count in ck.evaluations.items():
            if hasattr(self.sim.model, name):
                setattr(self.sim.model, name, count)
        self._clock(ck.wall_time)
        if self.n_frames == self.last + 1:
            return self._already_finished(state)
        faces = self.sim.output_grid.faces
        try:
            self.fields = FieldWriter.reopen(self.out, faces, self.n_frames)
            self.history = HistoryWriter.reopen(self.out / "history.csv", HISTORY_COLUMNS, self.n_frames)
        except ValueError as exc:
            raise InputError(f"cannot resume: {one_line(str(exc))}", source=str(self.out)) from None
        return self._loop(state, self.n_frames)

    def _already_finished(self, state: SolverState) -> int:
        try:
            done = json.loads((self.out / "summary.json").read_text())["status"] == "finished"
        except (OSError, ValueError, KeyError, TypeError):
            done = False
        if not done:  # killed between the last checkpoint and the summary
            self._write_summary(state, {"status": "finished"})
        print(f"shearband: {self.out}: the run has already finished ({self.n_frames} frames); "
              "nothing to do", file=sys.stderr)
        return 0

    def _remove_leftovers(self) -> None:
        """Temporary files of writes that a kill cut short (the writers clean frames/)."""
        for leftover in self.out.glob(".*.tmp"):
            leftover.unlink(missing_ok=True)

    def _clock(self, wall_before: float) -> None:
        self.wall_before = wall_before
        self.t_start = self.last_checkpoint_wall = time.perf_counter()

    def wall_time(self) -> float:
        return self.wall_before + time.perf_counter() - self.t_start

    # -- the frame loop --------------------------------------------------------
    def _loop(self, state: SolverState, first: int) -> int:
        sim, q = self.sim, self.case.loading.q
        self.accepted = self.at_frame = (_snapshot(state), self._evaluations())
        self.bad_frame = False
        progress = Progress(self.case.loading.strain, q, enabled=not self.quiet and sys.stderr.isatty(),
                            initial=state.t * q)
        status: dict[str, Any] = {"status": "finished"}
        code, message = 0, None
        try:
            for index in range(first, self.last + 1):
                sim.advance(state, index, lambda st: self._on_step(st, progress))
                self._record(index, state)
                if index < self.last:
                    self._check_flag()
        except SolverStopped as stop:
            status = {"status": "stopped", "reason": stop.reason, "detail": stop.detail}
            code, message = stop.exit_code, f"shearband: run stopped: {one_line(str(stop))}"
        except Interrupted as intr:
            status = {"status": "interrupted", "reason": str(intr)}
            code = 128 + intr.signum
            message = f"shearband: interrupted by {intr}; continue with --resume"
        finally:
            progress.close()
        self._finish(state, status)
        if message:
            print(message, file=sys.stderr)
        return code

    def _on_step(self, state: SolverState, progress: Progress) -> None:
        self.accepted = (_snapshot(state), self._evaluations())
        progress.update(state)
        self._check_flag()
        if self.exact and self._wall_due():
            self._checkpoint(state, self.n_frames)

    def _check_flag(self) -> None:
        if "signum" in self.flag:
            raise Interrupted(self.flag["signum"])

    def _record(self, index: int, state: SolverState) -> None:
        """Frame, history row, then (when due) the checkpoint that counts them."""
        frame = self.sim.frame(index, state)
        if not _finite(frame):
            self.bad_frame = True
            raise SolverStopped("non-finite values", f"in the fields of frame {index} "
                                f"at t = {state.t:.6g}")
        self.fields.write_frame(frame.index, frame.time, frame.strain, frame.stress, frame.fields)
        self.history.append({"frame": frame.index, "time": frame.time, "strain": frame.strain,
                             "stress": frame.stress, **frame.observables})
        self.n_frames = index + 1
        self.at_frame = (_snapshot(state), self._evaluations())
        if self._frame_checkpoint_due(index):
            self._checkpoint(state, self.n_frames)

    def _frame_checkpoint_due(self, index: int) -> bool:
        """At the first and last frame, on crossing a multiple of checkpoint_every, or by wall time."""
        if index in (0, self.last):
            return True
        every, strains = self.case.output.checkpoint_every, self.sim.strains
        slot = lambda e: math.floor(e / every * (1.0 + 1e-9))  # noqa: E731
        return slot(strains[index]) > slot(strains[index - 1]) or self._wall_due()

    def _wall_due(self) -> bool:
        return time.perf_counter() - self.last_checkpoint_wall >= self.case.output.checkpoint_wall

    def _evaluations(self) -> dict[str, int]:
        model = self.sim.model
        return {"rate_evaluations": model.rate_evaluations,
                "jacobian_evaluations": model.jacobian_evaluations}

    def _checkpoint(self, state: SolverState, n_frames: int,
                    evaluations: dict[str, int] | None = None) -> None:
        save_checkpoint(self.out, state, n_frames, self.fingerprint, self.wall_time(),
                        evaluations or self._evaluations())
        self.last_checkpoint_wall = time.perf_counter()

    def _finish(self, state: SolverState, status: dict[str, Any]) -> None:
        """The last good state as checkpoint (exact to continue), then the summary."""
        exact_here = self.exact and not self.bad_frame
        kept, evaluations = self.accepted if exact_here else self.at_frame
        self._checkpoint(kept, self.n_frames, evaluations)
        final = state
        if self.bad_frame:  # report the last frame's state, with the run's counters
            final = replace(self.at_frame[0], steps=state.steps, rejected=state.rejected,
                            newton_iterations=state.newton_iterations)
        self._write_summary(final, status)

    def _write_summary(self, state: SolverState, status: dict[str, Any]) -> None:
        atomic_write_json(self.out / "summary.json",
                          summary(self.case, self.sim, state, status, self.wall_time(), self.n_frames))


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
    with _signals_set_flag(run.flag):
        return run.resume() if resume else run.start()


def run_case_file(path: str, out_dir: Path, overrides: list[str], *, force: bool = False,
                  resume: bool = False, quiet: bool = False) -> int:
    """``shearband run``: load and validate, then run."""
    case = load_case(path, overrides)
    return run_case(case, out_dir, force=force, resume=resume, quiet=quiet)
