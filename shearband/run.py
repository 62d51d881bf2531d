"""``shearband run``: a case to files, safe against kills and bad input.

Writes into the output directory:

* ``fields.pvd`` + ``frames/frame_NNNNN.vtu`` (ParaView time series),
* ``history.csv`` (one row per frame),
* ``checkpoint.npz`` (to resume), ``summary.json`` (how the run ended).

Every file is written atomically.  The case is validated before the
directory is created.  SIGINT and SIGTERM end the run at the next step with
a checkpoint; a solver failure stops it with a named reason (exit 3) and
keeps every frame so far and the last good state.
"""
from __future__ import annotations

import shutil
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from .case import Case, load_case, load_sweep
from .checkpoint import FILENAME as CHECKPOINT, load_checkpoint, save_checkpoint
from .controller import SolverState
from .errors import InputError, SolverStopped
from .output import FieldWriter, HistoryWriter, atomic_write_json
from .simulation import Frame, Simulation
from .summary import summary

HISTORY_COLUMNS = ["frame", "time", "strain", "stress", "band_width", "band_center", "band_chi",
                   "mean_chi", "dilation", "steps"]


class Interrupted(Exception):
    def __init__(self, signum: int):
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


@contextmanager
def _signals_raise_flag(flag: dict[str, int]) -> Iterator[None]:
    """SIGINT/SIGTERM set ``flag['signum']``; the run stops at the next step."""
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
            self.bar.n = state.t * self.q_b
            self.bar.set_postfix(steps=state.steps, refresh=False)
            self.bar.refresh() if self.bar.n >= self.bar.total else self.bar.update(0)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class RunDirectory:
    """The files of one run and the loop that fills them."""

    def __init__(self, case: Case, out_dir: Path, quiet: bool = True):
        self.case = case
        self.out = out_dir
        self.sim = Simulation(case)
        self.quiet = quiet
        self.flag: dict[str, int] = {}
        self.fingerprint = case.fingerprint()

    # -- lifecycle -----------------------------------------------------------
    def start(self) -> int:
        self.out.mkdir(parents=True, exist_ok=True)
        faces = self.sim.output_grid.faces
        self.fields = FieldWriter(self.out, faces)
        self.history = HistoryWriter(self.out / "history.csv", HISTORY_COLUMNS)
        state = self.sim.initial_state()
        self.wall_before = 0.0
        self.t_start = time.perf_counter()
        self._record(self.sim.frame(0, state))
        self._checkpoint(state, 1)
        return self._loop(state, 1)

    def resume(self) -> int:
        state, n_frames, fingerprint, wall = load_checkpoint(self.out)
        if fingerprint != self.fingerprint:
            raise InputError("the case differs from the one this run started with; "
                             "use --force to start over", source=self.case.source, key=None)
        faces = self.sim.output_grid.faces
        self.fields = FieldWriter.reopen(self.out, faces, n_frames)
        self.history = HistoryWriter.reopen(self.out / "history.csv", HISTORY_COLUMNS, n_frames)
        self.wall_before = wall
        self.t_start = time.perf_counter()
        return self._loop(state, n_frames)

    def wall_time(self) -> float:
        return self.wall_before + time.perf_counter() - self.t_start

    # -- the frame loop --------------------------------------------------------
    def _loop(self, state: SolverState, next_frame: int) -> int:
        sim = self.sim
        progress = Progress(self.case.loading.strain, self.case.loading.q,
                            enabled=not self.quiet and sys.stderr.isatty(), initial=state.t * self.case.loading.q)
        self.last_checkpoint_wall = time.perf_counter()
        self.last_checkpoint_strain = sim.strains[next_frame - 1]
        status: dict[str, Any] = {"status": "finished"}
        code = 0
        try:
            with _signals_raise_flag(self.flag):
                for index in range(next_frame, len(sim.times)):
                    sim.advance(state, index, lambda st: self._on_step(st, progress))
                    self._record(sim.frame(index, state))
                    self._maybe_checkpoint(state, index)
                    self._check_flag()
        except SolverStopped as stop:
            status = {"status": "stopped", "reason": stop.reason, "detail": stop.detail}
            code = stop.exit_code
            print(f"shearband: run stopped: {stop}", file=sys.stderr)
        except Interrupted as intr:
            status = {"status": "interrupted", "reason": str(intr)}
            code = 128 + intr.signum
            print(f"shearband: interrupted by {intr}; resume with --resume", file=sys.stderr)
        finally:
            progress.close()
        self._checkpoint(state, self.fields.n_frames)
        atomic_write_json(self.out / "summary.json",
                          summary(self.case, sim, state, status, self.wall_time(), self.fields.n_frames))
        return code

    def _on_step(self, state: SolverState, progress: Progress) -> None:
        progress.update(state)
        self._check_flag()
        if (self.sim.exact_restart_anywhere
                and time.perf_counter() - self.last_checkpoint_wall >= self.case.output.checkpoint_wall):
            self._checkpoint(state, self.fields.n_frames)

    def _check_flag(self) -> None:
        if "signum" in self.flag:
            raise Interrupted(self.flag["signum"])

    def _record(self, frame: Frame) -> None:
        self.fields.write_frame(frame.index, frame.time, frame.strain, frame.stress, frame.fields)
        self.history.append({"frame": frame.index, "time": frame.time, "strain": frame.strain,
                             "stress": frame.stress, **frame.observables})

    def _maybe_checkpoint(self, state: SolverState, index: int) -> None:
        strain = self.sim.strains[index]
        due_strain = strain - self.last_checkpoint_strain >= self.case.output.checkpoint_every * (1 - 1e-9)
        due_wall = time.perf_counter() - self.last_checkpoint_wall >= self.case.output.checkpoint_wall
        if due_strain or due_wall or index == len(self.sim.times) - 1:
            self._checkpoint(state, index + 1)
            self.last_checkpoint_strain = strain

    def _checkpoint(self, state: SolverState, n_frames: int) -> None:
        save_checkpoint(self.out, state, n_frames, self.fingerprint, self.wall_time())
        self.last_checkpoint_wall = time.perf_counter()


def _prepare_directory(out_dir: Path, force: bool, resume: bool) -> None:
    if resume:
        if not (out_dir / CHECKPOINT).is_file():
            raise InputError("no checkpoint to resume from (run without --resume first)", source=str(out_dir))
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        if not force:
            raise InputError("output directory exists and is not empty; "
                             "use --force to replace it or --resume to continue it", source=str(out_dir))
        shutil.rmtree(out_dir)


def run_case(case: Case, out_dir: Path, *, force: bool = False, resume: bool = False,
             quiet: bool = True) -> int:
    """Run a validated case into ``out_dir``; returns the exit code."""
    _prepare_directory(out_dir, force, resume)
    run = RunDirectory(case, out_dir, quiet=quiet)
    if not quiet and case.q_source != "q":
        print(f"shearband: q_b = {case.loading.q:.6g} from omega = {case.loading.omega} rad/s "
              f"(tau = {case.tau:.4g} s)", file=sys.stderr)
    return run.resume() if resume else run.start()


def run_case_file(path: str, out_dir: Path, overrides: list[str], *, force: bool = False,
                  resume: bool = False, quiet: bool = False) -> int:
    """``shearband run``: load and validate, then run."""
    case = load_case(path, overrides)
    return run_case(case, out_dir, force=force, resume=resume, quiet=quiet)


def _run_point(args: tuple[Case, Path, bool]) -> int:
    case, out_dir, force = args
    return run_case(case, out_dir, force=force, quiet=True)


def run_sweep_file(path: str, out_dir: Path, overrides: list[str], *, force: bool = False,
                   workers: int = 1) -> int:
    """``shearband sweep``: every point into ``out_dir/<label>``; the worst exit code."""
    points = load_sweep(path, overrides)
    if workers < 1:
        raise InputError("must be >= 1", key="--workers")
    jobs = [(case, out_dir / _safe(label), force) for label, case in points]
    for _, directory, _ in jobs:
        _prepare_directory(directory, force, resume=False)
    from tqdm import tqdm

    bar = dict(total=len(jobs), disable=not sys.stderr.isatty(), unit="case")
    if workers == 1:
        codes = [_run_point(job) for job in tqdm(jobs, **bar)]
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:
            codes = list(tqdm(pool.map(_run_point, jobs), **bar))
    return max(codes, default=0)


def _safe(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._=-," else "_" for ch in label)
