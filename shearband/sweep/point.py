"""One point of a sweep, run where the executor puts it, and the set-up of a pool worker.

:func:`run_point` never raises: it returns ``{"code", "status", "reason"}``
(``status`` None: the point's ``summary.json`` says; ``"pending"``: it did
not start, its sweep is stopping).  A pool worker (:func:`worker_init`)
ignores SIGINT (the sweep stops it with SIGTERM) and ends with its parent:
on Linux the kernel sends it SIGTERM when the sweep dies
(``prctl(PR_SET_PDEATHSIG)``), and everywhere a thread watches the parent's
pid; a running point then checkpoints (resumable, ``interrupted``) and the
worker exits instead of waiting forever for work.

**A stop is seen however early it comes.**  A stop signal is kept in a
:class:`StopRequest` (the worker's own, or the sweep's when its points run
in its process) as well as by a running point's loop, so that it cannot be
lost in the moments no loop watches: a worker warming up or waiting for work
ends at once; a point that has not started returns ``"pending"`` without
touching its directory; a point between its start and its first step (its
set-up) stops at that step, checkpointed (:class:`StopWatch`).  A point on a
Dask worker runs outside the main thread, where no signal reaches it: it
polls a Dask event named in its job instead.

**Warm workers.**  What a point pays only on the first run of its process
(the imports of the run, its solvers and writers; the compiled kernel, which
numba loads from its cache; the chihat table of each material; the first
call of the homogeneous theory) is paid once per worker before its first
point, by :func:`warm_up` (the pool's initializer, a task on every Dask
worker): a small run of :data:`WARM_CASE` in a temporary directory, then
the tables of each material of the sweep.  Every one of these is kept by
the process, so no later point of the worker builds them again.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import one_line
from ..run.trackers import Interrupted, Progress, stop_signals

if TYPE_CHECKING:
    from ..case.validation import Case

#: Seconds between two looks at the parent's pid (and at a Dask stop event).
POLL_S = 0.5
#: ``PR_SET_PDEATHSIG`` of ``prctl(2)``.
_PR_SET_PDEATHSIG = 1
#: Set in a worker whose parent (the sweep) has died.
_orphaned = threading.Event()


class StopRequest:
    """The first stop signal a process was sent (``signum``; None: none yet)."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def request(self, signum: int) -> None:
        if self.signum is None:
            self.signum = int(signum)


#: A pool worker's own stop request (set by its signal handler, :func:`worker_init`).
_worker_stop = StopRequest()
#: Whether this worker is inside :func:`run_point` (a stop then waits for the point to checkpoint).
_in_point = False
#: The small case a worker runs to warm up: Table I sand, a seeded layer of 8 cells, two frames.
WARM_CASE: dict[str, dict[str, Any]] = {
    "layer": {"width": 10.0, "cells": 8},
    "loading": {"q": 1e-3, "strain": 2e-4},
    "initial": {"chi": 0.1, "perturbation": 0.1, "center": 5.0, "width": 2.0},
    "output": {"every": 1e-4},
}


def run_point(job: dict[str, Any]) -> dict[str, Any]:
    """Run one point (in a worker); never raises: returns ``{"code", "status", "reason"}``.

    ``job["stop"]``: the sweep's :class:`StopRequest` when the point runs in the sweep's process.
    """
    from ..run.directory import run_case

    global _in_point
    _in_point = True
    try:
        watch = StopWatch(job.get("stop"), job.get("stop_event"))
        signum = watch.requested()
        if signum is not None:  # the sweep is stopping: the point is not started
            return {"code": 128 + signum, "status": "pending", "reason": "not started: the sweep is stopping"}
        result = _run(run_case, job, watch)
    finally:
        _in_point = False
    if _orphaned.is_set():  # nobody reads the result: end here, the point is resumable
        os._exit(128 + signal.SIGTERM)
    return result


def _run(run_case: Any, job: dict[str, Any], watch: StopWatch) -> dict[str, Any]:
    try:
        outcome = run_case(
            job["case"],
            Path(job["directory"]),
            force=job["action"] == "start",
            resume=job["action"] == "resume",
            progress=watch,
            sweep_point=True,
        )
    except Exception as exc:  # noqa: BLE001 - any failure is this point's, not the sweep's
        return {
            "code": getattr(exc, "exit_code", 1),
            "status": "failed",
            "reason": one_line(f"{type(exc).__name__}: {exc}"),
        }
    code = int(outcome.exit_code)
    reason = one_line(": ".join(str(x) for x in (outcome.reason, outcome.detail) if x))
    if code != 0 and not reason:
        reason = one_line(outcome.message) if outcome.message else f"exit code {code}"
    return {"code": code, "status": None, "reason": reason if code != 0 else ""}


class StopWatch(Progress):
    """Stops a point's run (as SIGTERM would: checkpointed, ``interrupted``) once its sweep is
    told to stop: before its first step too (a stop during its set-up), then after any step.

    It looks at this worker's :class:`StopRequest`, the sweep's (``stop``, a point in the
    sweep's process) and the Dask event ``event`` (every :data:`POLL_S` seconds); it shows nothing.
    """

    def __init__(self, stop: StopRequest | None = None, event: str | None = None):
        super().__init__()
        self.stop, self.event_name = stop, event
        self.event: Any = None
        self.next_look = 0.0
        self.last = -1

    def requested(self, now: bool = True) -> int | None:
        """The stop signal asked for (None: go on); ``now``: look at the Dask event at once."""
        for request in (_worker_stop, self.stop):
            if request is not None and request.signum is not None:
                return request.signum
        if self.event_name is None or (not now and time.monotonic() < self.next_look):
            return None
        self.next_look = time.monotonic() + POLL_S
        if self.event is None:
            from distributed import Event

            self.event = Event(self.event_name)
        return int(signal.SIGTERM) if self.event.is_set() else None

    def _check(self, now: bool = False) -> None:
        signum = self.requested(now)
        if signum is not None:
            raise Interrupted(signum)

    def start(self, sim: Any, state: Any, first: int) -> None:
        self.last = len(sim.times) - 1
        self._check(now=True)

    def step(self, state: Any) -> None:
        self._check()

    def frame(self, frame: Any, state: Any) -> None:
        if frame.index < self.last:  # (a stop during the last frame lets the point finish)
            self._check()


def warm_up(cases: Sequence[Case] = (), stop: StopRequest | None = None) -> int:
    """Pay in this process what a point pays on the first run of its process only.

    A run of :data:`WARM_CASE` (into a temporary directory, removed after)
    imports the run, its stepper and writers and loads the compiled kernel;
    then, for each distinct material of ``cases`` (their
    :class:`~shearband.physics.params.Parameters`), its chihat table and the
    homogeneous theory at its first point's ``q_b``.  Never raises: what
    fails here is left for the point to pay (and report).  Returns the
    number of materials warmed.  A stop signal that the warm-up's run takes
    is kept in ``stop`` (the warm-up then ends there).
    """
    from ..case.validation import case_from_dict
    from ..physics.chihat_table import chihat_table
    from ..physics.observables import theory_at
    from ..run.directory import run_case

    try:
        with tempfile.TemporaryDirectory(prefix="shearband-warm-") as tmp:
            outcome = run_case(case_from_dict(WARM_CASE, "warm-up"), Path(tmp) / "run")
        if outcome.status == "interrupted" and stop is not None:  # a stop signal its run took: kept
            stop.request(outcome.exit_code - 128)
    except Exception:  # noqa: BLE001 - a warm-up that fails costs the first point its set-up, no more
        pass
    if stop is not None and stop.signum is not None:
        return 0
    warmed: set[Any] = set()
    for case in cases:
        if case.params in warmed:
            continue
        warmed.add(case.params)
        try:
            chihat_table(case.params)
            theory_at(case.loading.q, case.params)
        except Exception:  # noqa: BLE001 - as above
            pass
    return len(warmed)


def worker_init(parent: int, warm: Sequence[Case] = (), threads: int | None = None) -> None:
    """Set up a pool worker of the sweep process ``parent`` (see the module docstring):
    signals, the parent watch, at most ``threads`` threads for the compiled kernel (the
    workers' share of the cores), then :func:`warm_up` for the sweep's cases ``warm``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for signum in stop_signals():
        if signum != signal.SIGINT:
            signal.signal(signum, _on_stop_signal)
    if threads is not None:
        from ..model.kernel import limit_kernel_threads

        limit_kernel_threads(threads)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):
            pass  # the watcher below still notices
    threading.Thread(target=_watch_parent, args=(parent,), name="shearband-parent-watch", daemon=True).start()
    warm_up(warm, _worker_stop)
    if _orphaned.is_set():  # the sweep died while this worker warmed up
        os._exit(128 + signal.SIGTERM)
    if _worker_stop.signum is not None:  # told to stop while it warmed up: it takes no point
        _end_by(_worker_stop.signum)


def _on_stop_signal(signum: int, _frame: Any) -> None:
    """A pool worker's stop signal: kept for the point it runs (which then checkpoints at its next
    step), or, outside a point (warming up, waiting for work), the worker ends at once."""
    _worker_stop.request(signum)
    if not _in_point:
        _end_by(signum)


def _end_by(signum: int) -> None:
    """End this process as the signal ``signum`` would by default."""
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)
    os._exit(128 + signum)  # (not reached: the signal ends the process)


def _watch_parent(parent: int) -> None:
    """Wait for the parent to die, then stop this worker (a running point checkpoints first)."""
    while os.getppid() == parent:
        time.sleep(POLL_S)
    _orphaned.set()
    os.kill(os.getpid(), signal.SIGTERM)
