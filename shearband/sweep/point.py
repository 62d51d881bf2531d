"""One point of a sweep, run where the executor puts it, and the set-up of a pool worker.

:func:`run_point` never raises: it returns ``{"code", "status", "reason"}``
(``status`` None: the point's ``summary.json`` says).  A pool worker
(:func:`worker_init`) ignores SIGINT (the sweep stops it with SIGTERM) and
ends with its parent: on Linux the kernel sends it SIGTERM when the sweep
dies (``prctl(PR_SET_PDEATHSIG)``), and everywhere a thread watches the
parent's pid; a running point then checkpoints (resumable, ``interrupted``)
and the worker exits instead of waiting forever for work.  A point on a Dask
worker runs outside the main thread, where no signal reaches it: it polls a
Dask event named in its job instead (:class:`StopOnEvent`).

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
from ..run.trackers import Interrupted, Progress

if TYPE_CHECKING:
    from ..case.validation import Case

#: Seconds between two looks at the parent's pid (and at a Dask stop event).
POLL_S = 0.5
#: ``PR_SET_PDEATHSIG`` of ``prctl(2)``.
_PR_SET_PDEATHSIG = 1
#: Set in a worker whose parent (the sweep) has died.
_orphaned = threading.Event()
#: The small case a worker runs to warm up: Table I sand, a seeded layer of 8 cells, two frames.
WARM_CASE: dict[str, dict[str, Any]] = {
    "layer": {"width": 10.0, "cells": 8},
    "loading": {"q": 1e-3, "strain": 2e-4},
    "initial": {"chi": 0.1, "perturbation": 0.1, "center": 5.0, "width": 2.0},
    "output": {"every": 1e-4},
}


def run_point(job: dict[str, Any]) -> dict[str, Any]:
    """Run one point (in a worker); never raises: returns ``{"code", "status", "reason"}``."""
    from ..run.directory import run_case

    stop_event = job.get("stop_event")
    progress = StopOnEvent(stop_event) if stop_event else None
    try:
        outcome = run_case(
            job["case"],
            Path(job["directory"]),
            force=job["action"] == "start",
            resume=job["action"] == "resume",
            progress=progress,
        )
    except Exception as exc:  # noqa: BLE001 - any failure is this point's, not the sweep's
        result = {
            "code": getattr(exc, "exit_code", 1),
            "status": "failed",
            "reason": one_line(f"{type(exc).__name__}: {exc}"),
        }
    else:
        code = int(outcome.exit_code)
        reason = one_line(": ".join(str(x) for x in (outcome.reason, outcome.detail) if x))
        if code != 0 and not reason:
            reason = one_line(outcome.message) if outcome.message else f"exit code {code}"
        result = {"code": code, "status": None, "reason": reason if code != 0 else ""}
    if _orphaned.is_set():  # nobody reads the result: end here, the point is resumable
        os._exit(128 + signal.SIGTERM)
    return result


class StopOnEvent(Progress):
    """Stops a run (as SIGTERM would) once the Dask event ``name`` is set; shows nothing."""

    def __init__(self, name: str):
        super().__init__()
        self.name = name
        self.event: Any = None
        self.next_look = 0.0

    def step(self, state: Any) -> None:
        now = time.monotonic()
        if now < self.next_look:
            return
        self.next_look = now + POLL_S
        if self.event is None:
            from distributed import Event

            self.event = Event(self.name)
        if self.event.is_set():
            raise Interrupted(signal.SIGTERM)


def warm_up(cases: Sequence[Case] = ()) -> int:
    """Pay in this process what a point pays on the first run of its process only.

    A run of :data:`WARM_CASE` (into a temporary directory, removed after)
    imports the run, its stepper and writers and loads the compiled kernel;
    then, for each distinct material of ``cases`` (their
    :class:`~shearband.physics.params.Parameters`), its chihat table and the
    homogeneous theory at its first point's ``q_b``.  Never raises: what
    fails here is left for the point to pay (and report).  Returns the
    number of materials warmed.
    """
    from ..case.validation import case_from_dict
    from ..physics.chihat_table import chihat_table
    from ..physics.observables import theory_at
    from ..run.directory import run_case

    try:
        with tempfile.TemporaryDirectory(prefix="shearband-warm-") as tmp:
            run_case(case_from_dict(WARM_CASE, "warm-up"), Path(tmp) / "run")
    except Exception:  # noqa: BLE001 - a warm-up that fails costs the first point its set-up, no more
        pass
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
    warm_up(warm)
    if _orphaned.is_set():  # the sweep died while this worker warmed up
        os._exit(128 + signal.SIGTERM)


def _watch_parent(parent: int) -> None:
    """Wait for the parent to die, then stop this worker (a running point checkpoints first)."""
    while os.getppid() == parent:
        time.sleep(POLL_S)
    _orphaned.set()
    os.kill(os.getpid(), signal.SIGTERM)
