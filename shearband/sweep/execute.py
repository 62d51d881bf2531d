"""``shearband sweep``: every point of a sweep file into its own run directory.

``DIR`` receives

* one run directory per point (``run_case``: fields, ``history.csv``,
  ``summary.json``, checkpoint);
* ``.shearband-sweep.json`` (what the sweep owns there) and, while the sweep
  runs, its lock ``.shearband.lock`` (see :mod:`shearband.sweep.directory`);
* ``points.json``: the sweep's keys and extract strains, and per point its
  directory, index, label, swept values and overrides (``key=value``);
* ``sweep.csv``: one row per point and extract strain (the final strain
  without ``[sweep.extract]``), the swept keys as columns named by their
  dotted key, then :data:`OBSERVABLES` (read by name from the point's
  ``history.csv`` row at that strain and from its ``summary.json``; a cell is
  empty when the point has no such value, e.g. it stopped before the strain),
  then ``status, wall_time, reason, directory``.  It is rewritten atomically
  as points finish; points not yet run have status ``pending``;
* ``sweep.nc``: the swept keys as dimensions, ``sweep.csv``'s observables
  and the points' chi and log10 q profiles at the extract strains
  (:mod:`shearband.sweep.dataset`), written when the invocation ends.

The point directories are the sweep's while it runs: a run into one is
refused (:func:`~shearband.run.ownership.refuse_sweep_point`), and before
anything is gathered a point whose directory holds another case's run (its
``summary.json`` or ``fields.nc``, by their case fingerprint) fails, named,
and none of that run's numbers reach ``sweep.csv`` or ``sweep.nc``.

Directories are named ``p003_q-1e-3_tapping-off``: the point's index and its
swept values, in ``[A-Za-z0-9_.-]`` only (``pNNN`` alone when a name would
be long; :func:`~shearband.io.layout.point_names`); ``points.json`` maps each
name to the point's label, values and ``--set`` overrides, and whatever looks
for a point's directory reads it there
(:func:`~shearband.io.layout.read_sweep_points`).  ``--resume`` keeps the
names ``points.json`` gives (:func:`~shearband.sweep.directory.sweep_point_names`).
All names are decided and checked before anything is created.

Modes: without ``--force`` or ``--resume`` the directory must be new or
empty; ``--force`` (only in a directory a sweep made) replaces a point's
directory only when that point starts (an interrupted ``--force`` sweep
keeps what it had not reached);
``--resume`` skips points whose ``summary.json`` says stopped for a reason
that would stop them again (with the case's fingerprint), resumes every
point with a checkpoint as ``run --resume`` does (interrupted, stopped by a
wall-time limit or an I/O error, or finished: a finished point counts as
finished only once its frames, ``fields.pvd`` and ``history.csv`` match its
checkpoint; one that does not is refused, failed with what is missing), and
starts the others.  Points run serially in this
process (``--workers 1``), in a pool of spawned processes (``--workers N``,
capped at the cores available) or on a Dask cluster (``--scheduler ADDRESS``,
or ``local`` for a ``LocalCluster`` of ``--workers`` processes): the same
loop, another :class:`concurrent.futures.Executor` (:mod:`shearband.sweep.backend`).
Any exception of a point becomes a failed point; the others go on.  The
result is a :class:`~shearband.sweep.result.SweepResult` (exit code 3 if a
point did not finish); what happens is told to a
:class:`~shearband.sweep.result.SweepReporter` (the library prints nothing).

SIGINT, SIGTERM, SIGHUP and SIGUSR1 stop the sweep: queued points are
cancelled (they stay ``pending``), the running ones are asked to checkpoint
(SIGTERM to the pool's workers; on Dask an event the points poll) and
record themselves ``interrupted``; what is left after
:data:`~shearband.sweep.backend.GRACE_S` seconds is killed.  The exit code is
128 + the signal number, and ``--resume`` continues.  A stop is seen however
early it comes: while the sweep is read or connects (it then ends before it
creates anything), while a worker warms up (the worker ends, its point stays
``pending``), while a point sets up (it checkpoints before its first step).
A remote Dask cluster's workers must see ``DIR`` (a shared file system);
Dask's own warnings are not shown.  A worker process that dies (killed, out
of memory) fails the point it was running; the points its pool stopped with
it (checkpointed) continue in a new pool, which runs the rest, and
``--resume`` continues the failed ones from their checkpoints.  A pool
worker whose sweep dies (``kill -9``) checkpoints its point and exits
(:mod:`shearband.sweep.point`).
"""

from __future__ import annotations

import os
import signal
import threading
import warnings
from collections import deque
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ..errors import InputError, one_line
from ..io.atomic import atomic_write_json
from ..io.layout import CHECKPOINT, SUMMARY, SWEEP_POINTS
from ..run.lock import RunLock
from ..run.ownership import remove_if_bare
from ..run.trackers import stop_signals
from . import backend as backends
from .axes import label_value
from .dataset import write_sweep_dataset
from .directory import check_sweep_directory, point_actions, sweep_point_names, write_sweep_manifest
from .plan import SweepPlan, load_sweep_plan
from .point import StopRequest, run_point
from .result import PointOutcome, SweepReporter, SweepResult
from .table import SweepTable, foreign_files, point_summary


@contextmanager
def _stop_on_signals(stop: StopRequest) -> Iterator[None]:
    """The stop signals (every one that would end the process, as for a run) set ``stop``:
    the sweep stops at its next turn, and a point it runs in this process at its next step."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, _frame: Any) -> None:
        stop.request(signum)

    previous = {s: signal.signal(s, handler) for s in stop_signals()}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _points_json(plan: SweepPlan, names: list[str]) -> dict[str, Any]:
    """``points.json``: per point its directory name, and what it is (label, values, overrides)."""
    return {
        "written_by": "shearband",
        "source": plan.source,
        "keys": list(plan.keys),
        "extract_strains": list(plan.extract),
        "points": [
            {
                "directory": name,
                "index": p.index,
                "label": p.label,
                "values": p.values,
                "overrides": [f"{k}={label_value(v)}" for k, v in p.values.items()],
                "fingerprint": p.case.fingerprint(),
            }
            for p, name in zip(plan.points, names)
        ],
    }


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    force: bool = False,
    resume: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    reporter: SweepReporter | None = None,
) -> SweepResult:
    """Run every point of ``plan`` into ``out_dir``; returns every point's outcome.

    Raises :class:`~shearband.errors.InputError` (nothing created) for a
    directory the sweep may not write, another process writing it, bad
    ``workers`` or an unreachable scheduler.  A stop signal from here on
    stops the sweep (see the module docstring).
    """
    stop = StopRequest()
    with _stop_on_signals(stop):
        return _run_sweep(plan, Path(out_dir), force, resume, workers, scheduler, reporter, stop)


@contextmanager
def _quiet_dask() -> Iterator[None]:
    """Dask's own warnings (a port taken, a large graph) are not the user's: not shown."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=r"(distributed|dask)(\..*)?$")
        yield


def _run_sweep(
    plan: SweepPlan,
    out_dir: Path,
    force: bool,
    resume: bool,
    workers: int,
    scheduler: str | None,
    reporter: SweepReporter | None,
    stop: StopRequest,
) -> SweepResult:
    reporter = reporter if reporter is not None else SweepReporter()
    if workers < 1:
        raise InputError(f"must be >= 1, got {workers}", key="--workers")
    if force and resume:
        raise InputError("--force and --resume exclude each other", key="--force")
    check_sweep_directory(out_dir, force, resume)
    names = sweep_point_names(plan, out_dir, resume)
    actions = point_actions(plan, out_dir, names, force, resume)
    cores = backends.cores_available()
    if scheduler in (None, "local") and workers > cores:
        reporter.workers_capped(workers, cores)
        workers = cores
    with _quiet_dask():
        # connects before anything is created; each worker warms up once for the points' cases
        backend = backends.Backend(
            workers, scheduler, warm=[p.case for p in plan.points], stopping=lambda: stop.signum is not None
        )
        try:
            if stop.signum is not None:  # stopped before anything was created: nothing is
                table = SweepTable(plan, out_dir, names)
                for index in (i for i, a in enumerate(actions) if a == "done"):
                    _record_done(table, index)
            else:
                table = _run_in(plan, out_dir, force, resume, backend, stop, reporter)
        finally:
            backend.close()
    return _result(table, stop, workers)


def _run_in(
    plan: SweepPlan,
    out_dir: Path,
    force: bool,
    resume: bool,
    backend: backends.Backend,
    stop: StopRequest,
    reporter: SweepReporter,
) -> SweepTable:
    """The sweep in its directory, locked: names, manifest, the points, then what is gathered."""
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with RunLock(out_dir):
            check_sweep_directory(out_dir, force, resume)  # again, holding the lock
            names = sweep_point_names(plan, out_dir, resume)
            actions = point_actions(plan, out_dir, names, force, resume)
            write_sweep_manifest(out_dir, names)
            atomic_write_json(out_dir / SWEEP_POINTS, _points_json(plan, names), follow=False)
            table = SweepTable(plan, out_dir, names)
            done = [_record_done(table, index) for index, a in enumerate(actions) if a == "done"]
            table.write()
            _loop(plan, out_dir, names, actions, backend, table, stop, reporter, done)
            for outcome in _disown_foreign(table):
                reporter.point(outcome)
            table.write()
            fingerprints = {name: p.case.fingerprint() for p, name in zip(plan.points, names)}
            write_sweep_dataset(out_dir, fingerprints)  # sweep.nc: however the invocation ended
            return table
    finally:
        if created:
            remove_if_bare(out_dir)


def _result(table: SweepTable, stop: StopRequest, workers: int) -> SweepResult:
    return SweepResult(
        directory=table.out,
        table=table.path,
        signal=stop.signum,
        workers=workers,
        points=tuple(table.outcome(i) for i in range(len(table.plan.points))),
    )


def _disown_foreign(table: SweepTable) -> list[PointOutcome]:
    """Fail the points whose directory holds another case's run (written there after the point
    ended), before anything is gathered from them; their new outcomes."""
    failed = []
    for index, outcome in sorted(table.outcomes.items()):
        if outcome.status == "failed":
            continue
        foreign = foreign_files(outcome.directory, table.plan.points[index].case)
        if foreign:
            reason = f"its directory holds a run of another case (its {foreign}): not gathered"
            failed.append(table.record(index, 3, "failed", reason))
    return failed


def _record_done(table: SweepTable, index: int) -> PointOutcome:
    """A point finished (or stopped for good) before this sweep: recorded from its summary."""
    point = table.plan.points[index]
    summary = point_summary(table.out / table.names[index], point.case) or {}
    return table.record(index, 0 if summary.get("status") == "finished" else 3)


def _loop(
    plan: SweepPlan,
    out_dir: Path,
    names: list[str],
    actions: list[str],
    backend: backends.Backend,
    table: SweepTable,
    stop: StopRequest,
    reporter: SweepReporter,
    done: list[PointOutcome],
) -> None:
    queue = deque(i for i, a in enumerate(actions) if a != "done")
    running: dict[Future, int] = {}
    pools: dict[Future, Executor] = {}  # the executor each running point was given to
    stamps: dict[int, tuple[int, int] | None] = {}  # each point's summary.json when it was submitted
    executor = backend.new_executor()
    reporter.begin(len(plan.points), done)

    def finish(index: int, result: dict[str, Any]) -> None:
        if result["code"] >= 128:  # the point itself was interrupted (or not started): the sweep stops
            stop.request(result["code"] - 128)
        if result["status"] == "pending":  # not started, its directory untouched
            return
        outcome = table.record(index, result["code"], result["status"], result["reason"])
        table.write()
        reporter.point(outcome)

    try:
        while (queue or running) and stop.signum is None:
            while queue and len(running) < backend.workers and stop.signum is None:
                index = queue.popleft()
                job = {
                    "case": plan.points[index].case,
                    "directory": str(out_dir / names[index]),
                    "action": actions[index],
                    "stop_event": backend.stop_event,
                }
                if backend.in_process:  # the point sees the sweep's stop request itself
                    job["stop"] = stop
                stamps[index] = _stamp(out_dir / names[index] / SUMMARY)
                try:
                    future = executor.submit(run_point, job)
                except BrokenExecutor:
                    queue.appendleft(index)
                    executor = backend.new_executor()
                else:
                    running[future], pools[future] = index, executor
            finished, _ = wait(list(running), timeout=0.2, return_when=FIRST_COMPLETED)
            broken = any(_broke(f) and pools[f] is executor for f in finished)
            if broken:  # the pool's other workers checkpoint their points and end: then all are done
                backend.retire()
                wait([f for f in running if pools[f] is executor], timeout=backends.GRACE_S)
                finished = {f for f in running if f.done()}
            for future in finished:
                index = running.pop(future)
                pools.pop(future)
                try:
                    result = future.result()
                except BrokenExecutor as exc:
                    said = _said_since(table, index, stamps[index])
                    if said == "interrupted" and stop.signum is None:
                        actions[index] = "resume"  # stopped cleanly with its pool: continued in the next
                        queue.appendleft(index)
                        continue
                    if said is not None:  # it ended (or checkpointed) before its pool broke: as it says
                        code = {"finished": 0, "interrupted": 128 + signal.SIGTERM}.get(said, 3)
                        result = {"code": code, "status": None, "reason": None}
                    else:
                        result = {"code": 1, "status": "failed", "reason": one_line(f"worker process died ({exc})")}
                except Exception as exc:  # noqa: BLE001 - e.g. a task that could not be sent
                    result = {"code": 1, "status": "failed", "reason": one_line(f"{type(exc).__name__}: {exc}")}
                finish(index, result)
            if broken and stop.signum is None:
                executor = backend.new_executor()
    finally:
        reporter.end()
        if stop.signum is not None or running:
            backend.stop(list(running))
            for future, index in running.items():
                _record_stopped(table, index, future, stop.signum or signal.SIGTERM)


def _stamp(path: Path) -> tuple[int, int] | None:
    """Which file ``path`` is (inode, modification time), None if absent: a rewrite changes it."""
    try:
        info = os.lstat(path)
    except OSError:
        return None
    return info.st_ino, info.st_mtime_ns


def _broke(future: Future) -> bool:
    """Whether ``future`` (done) failed because its pool broke (a worker process died)."""
    return not future.cancelled() and isinstance(future.exception(), BrokenExecutor)


def _said_since(table: SweepTable, index: int, stamp: tuple[int, int] | None) -> str | None:
    """The status of point ``index``'s ``summary.json`` if it was written (for its case) since the
    point was submitted (``stamp``: the file then), else None; ``interrupted`` only with a checkpoint."""
    directory = table.out / table.names[index]
    if _stamp(directory / SUMMARY) == stamp:
        return None
    status = (point_summary(directory, table.plan.points[index].case) or {}).get("status")
    if status == "interrupted" and not (directory / CHECKPOINT).is_file():
        return None
    return status if status in ("finished", "stopped", "interrupted") else None


def _record_stopped(table: SweepTable, index: int, future: Future, signum: int) -> None:
    """What a point that was running when the sweep stopped says of itself (pending if it never started)."""
    if future.cancelled():
        return
    point = table.plan.points[index]
    directory = table.out / table.names[index]
    summary = point_summary(directory, point.case)
    status = (summary or {}).get("status")
    if status in ("finished", "stopped"):  # it ended before it could be stopped
        table.record(index, 0 if status == "finished" else 3)
    elif status == "interrupted" or (directory / CHECKPOINT).is_file():
        table.record(index, 128 + signum, "interrupted", str((summary or {}).get("reason", "")))


def run_sweep_file(
    path: str | Path,
    out_dir: str | Path,
    overrides: list[str] | tuple[str, ...] = (),
    *,
    force: bool = False,
    resume: bool = False,
    workers: int = 1,
    scheduler: str | None = None,
    reporter: SweepReporter | None = None,
) -> SweepResult:
    """``shearband sweep``: load and validate the sweep (:func:`load_sweep_plan`), then run it.

    A stop signal while the sweep is loaded is kept: the sweep then stops before it creates anything.
    """
    stop = StopRequest()
    with _stop_on_signals(stop):
        plan = load_sweep_plan(path, overrides)
        return _run_sweep(plan, Path(out_dir), force, resume, workers, scheduler, reporter, stop)
