"""Where a sweep's points run: this process, a pool of processes, or a Dask cluster.

Each is a :class:`concurrent.futures.Executor` (the same loop runs them all)
with a way to stop it: :meth:`Backend.stop` cancels the queued points and
asks the running ones to checkpoint (SIGTERM to the pool's workers, a Dask
event that the points poll), waits up to :data:`GRACE_S` seconds, then kills
what is left of our own processes.  The workers of a ``local`` Dask cluster
ignore SIGINT like the pool's, so that a terminal's Ctrl-C reaches the sweep
alone and the points checkpoint instead of dying with their worker.

Every worker process is warmed once before its first point
(:func:`~shearband.sweep.point.warm_up`, given the sweep's cases): the
pool's initializer, a task pinned to each Dask worker while connecting.
The in-process executor (one worker) needs none: its one process keeps
what its first point built.
"""

from __future__ import annotations

import multiprocessing
import os
import secrets
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, Future, wait
from typing import TYPE_CHECKING, Any

from ..errors import InputError, import_failure, one_line
from .point import warm_up, worker_init

if TYPE_CHECKING:
    from ..case.validation import Case

#: Seconds the running points get to checkpoint after a stop before they are killed.
GRACE_S = 20.0
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 5.0
#: Seconds to wait for the Dask workers to warm up (a worker still warming then pays the rest itself).
WARM_TIMEOUT_S = 120.0


def _end_children(terminate: bool = False) -> None:
    """Wait up to :data:`GRACE_S` seconds for this process's pool workers to end (``terminate``:
    send each SIGTERM first), then kill what is left."""
    children = multiprocessing.active_children()
    if terminate:
        for child in children:
            child.terminate()
    deadline = time.monotonic() + GRACE_S
    for child in children:
        child.join(max(0.0, deadline - time.monotonic()))
        if child.is_alive():
            child.kill()
            child.join()


def cores_available() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


class Serial(Executor):
    """Runs each submitted call at once, in this process."""

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


def _ignore_sigint() -> None:
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the worker's main thread: nothing to be done from here
        pass


def _worker_plugin() -> Any:
    """A Dask worker plugin that makes each (new) worker process ignore SIGINT."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class IgnoreSigint(WorkerPlugin):
        name = "shearband-ignore-sigint"

        def setup(self, worker: Any) -> None:
            _ignore_sigint()

    return IgnoreSigint()


class Backend:
    """An executor factory, how many points it runs at once, and how to stop it.

    ``warm``: the sweep's cases, whose materials each worker process sets up
    before its first point (:func:`~shearband.sweep.point.warm_up`).
    ``stopping``: whether the sweep has been told to stop (connecting to Dask
    then waits no longer for its workers to warm up).
    """

    def __init__(
        self,
        workers: int,
        scheduler: str | None,
        warm: Sequence[Case] = (),
        stopping: Callable[[], bool] = lambda: False,
    ):
        self.workers, self.scheduler = workers, scheduler
        self.warm = tuple(warm)
        self.stopping = stopping
        self.client: Any = None
        self.cluster: Any = None
        self.executor: Executor | None = None
        #: The Dask event a point polls to checkpoint and stop (None: not on Dask).
        self.stop_event: str | None = None
        if scheduler is not None:
            self._connect(scheduler)

    def _connect(self, address: str) -> None:
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise InputError(import_failure("distributed", "dask", exc), key="--scheduler") from None
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        try:
            if address == "local":
                import dask

                # the workers' statistical profiler samples every 10 ms: not wanted here
                with dask.config.set({"distributed.worker.profile.enabled": False}):
                    self.cluster = LocalCluster(
                        n_workers=self.workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=":0",  # (None still binds 8787, and warns if it is taken)
                        silence_logs=logging.CRITICAL,
                    )
                self.client = Client(self.cluster, timeout=CONNECT_TIMEOUT_S)
                self.client.register_plugin(_worker_plugin())
            else:
                self.client = Client(address, timeout=CONNECT_TIMEOUT_S)
                self.workers = max(1, sum(self.client.nthreads().values()))
        except Exception as exc:  # noqa: BLE001 - any failure to connect is bad input
            self.close()
            raise InputError(
                f"cannot reach the Dask scheduler at {address!r} within "
                f"{CONNECT_TIMEOUT_S:g} s ({one_line(str(exc)) or type(exc).__name__})",
                key="--scheduler",
            ) from None
        self.stop_event = f"shearband-sweep-stop-{os.getpid()}-{secrets.token_hex(6)}"
        if not self.stopping():
            self._warm_dask()

    def _warm_dask(self) -> None:
        """One :func:`~shearband.sweep.point.warm_up` task pinned to each Dask worker, awaited
        (until :data:`WARM_TIMEOUT_S`, or the sweep is told to stop)."""
        try:
            addresses = list(self.client.scheduler_info().get("workers", {}))
            futures = [
                self.client.submit(warm_up, self.warm, workers=[address], allow_other_workers=False, pure=False)
                for address in addresses
            ]
            deadline = time.monotonic() + WARM_TIMEOUT_S
            while not all(f.done() for f in futures) and time.monotonic() < deadline and not self.stopping():
                time.sleep(0.05)
        except Exception:  # noqa: BLE001 - a worker left cold pays its set-up with its first point
            pass

    @property
    def in_process(self) -> bool:
        """Whether the points run in this process (one worker, no Dask)."""
        return self.client is None and self.workers == 1

    def new_executor(self) -> Executor:
        if self.executor is not None and self.client is None:  # a broken pool is replaced
            self.executor.shutdown(wait=False, cancel_futures=True)
        if self.client is not None:
            self.executor = self.client.get_executor(pure=False)
        elif self.workers == 1:
            self.executor = Serial()
        else:
            from concurrent.futures import ProcessPoolExecutor

            # spawned, not forked: a worker starts clean (no copied locks, threads or handlers)
            context = multiprocessing.get_context("spawn")
            self.executor = ProcessPoolExecutor(
                self.workers,
                mp_context=context,
                initializer=worker_init,
                initargs=(os.getpid(), self.warm, max(1, cores_available() // self.workers)),
            )
        return self.executor

    def retire(self) -> None:
        """End a broken pool: its workers, sent SIGTERM by the pool, checkpoint their points and
        exit (what is left after :data:`GRACE_S` seconds is killed), so that the points' files
        say how they ended before the next pool starts."""
        executor, self.executor = self.executor, None
        if executor is None or self.client is not None:
            return
        executor.shutdown(wait=False, cancel_futures=True)
        _end_children()

    def stop(self, running: list[Future]) -> None:
        """Cancel queued points, ask the ``running`` ones to checkpoint, end our processes."""
        if self.client is not None:
            from distributed import Event

            Event(self.stop_event, client=self.client).set()  # the points poll it between steps
            wait(running, timeout=GRACE_S)
            if self.executor is not None:
                self.executor.shutdown(wait=False)  # cancels what is left
                self.executor = None
        elif self.executor is not None:
            for future in running:
                future.cancel()  # succeeds only for a point that has not started
            self.executor.shutdown(wait=False, cancel_futures=True)
            _end_children(terminate=True)
        self.close()

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=True)
            self.executor = None
        for thing in (self.client, self.cluster):
            if thing is not None:
                try:
                    thing.close()
                except Exception:  # noqa: BLE001 - closing is best effort
                    pass
        self.client = self.cluster = None
