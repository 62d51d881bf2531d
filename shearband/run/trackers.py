"""Trackers: what the run loop does besides stepping, each on its own schedule.

The loop (:meth:`shearband.run.simulation.Simulation.run`) advances the
state frame by frame and calls every tracker with the read-only
:class:`~shearband.run.context.RunContext` and a
:class:`~shearband.run.context.Sample` of the state (:mod:`shearband.run.context`):

* ``start(context, sample, first)`` once, before the first step (``first`` is
  the index of the first frame still to be made: 0, or the frame a resume
  continues from);
* ``step(sample)`` after every accepted step (progress, interrupts,
  wall-clock checkpoints, events between frames);
* ``frame(frame, sample)`` after frame ``frame.index`` is computed (files,
  frame-scheduled checkpoints);
* ``finish(sample, status)`` once at the end, however the run ended.

``start``, ``step`` and ``frame`` may return a signal
(:class:`~shearband.run.context.EndSegment`); any hook but ``finish`` may raise
:class:`~shearband.errors.SolverStopped` or :class:`Interrupted` to end the run.
A tracker whose state must survive a resume exposes it as ``state_arrays()``
(numeric arrays and floats, which a checkpoint takes when it is written) and
takes it back in ``restore(arrays)``; ``state_spec(context)`` says what each
entry may hold (:class:`Entry`), and a resume checks a checkpoint's entries
against it (:func:`check_state`) before it writes anything.  ``summary()``
returns the tracker's section of ``summary.json`` (or None).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import SolverStopped
from .context import RunContext, Sample, Signal, StepState

if TYPE_CHECKING:
    from .frames import Frame


#: Signals that always end a run cleanly (checkpoint, summary, lock released, exit 128 + signal).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR1)


def _terminating_signals() -> tuple[int, ...]:
    """The other catchable signals whose default action ends the process (POSIX names this
    platform has, and the real-time signals).  Not SIGPIPE (Python ignores it: a write to a
    closed pipe fails with ``BrokenPipeError`` instead), not SIGXFSZ (ignored too: a write past
    the file size limit fails with ``EFBIG``, an I/O error), not SIGQUIT and the fault signals
    (SIGSEGV, SIGBUS, SIGFPE, SIGILL, SIGABRT, SIGSYS, SIGTRAP), whose core dump is their point."""
    names = (
        "SIGUSR2",
        "SIGALRM",
        "SIGVTALRM",
        "SIGPROF",
        "SIGXCPU",
        "SIGIO",
        "SIGPOLL",
        "SIGPWR",
        "SIGSTKFLT",
        "SIGLOST",
    )
    found = {int(getattr(signal, name)) for name in names if hasattr(signal, name)}
    if hasattr(signal, "SIGRTMIN"):
        found.update(range(int(signal.SIGRTMIN), int(signal.SIGRTMAX) + 1))
    return tuple(sorted(found - {int(s) for s in STOP_SIGNALS}))


#: Signals that end a run like :data:`STOP_SIGNALS` unless the process has its own
#: disposition for them (a handler or ``SIG_IGN``: a timer, a profiler, ``nohup``-like set-ups).
DEFAULT_STOP_SIGNALS = _terminating_signals()


def signal_name(signum: int) -> str:
    """``SIGTERM``, ``SIGRTMIN+3``, ...: the name a message and ``summary.json`` give a signal."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        rtmin = getattr(signal, "SIGRTMIN", None)
        if rtmin is not None and int(rtmin) <= signum <= int(signal.SIGRTMAX):
            return f"SIGRTMIN+{signum - int(rtmin)}"
        return f"signal {signum}"


def stop_signals() -> tuple[int, ...]:
    """The signals to turn into a clean stop now: :data:`STOP_SIGNALS` and those of
    :data:`DEFAULT_STOP_SIGNALS` whose disposition is still the default (ending the process)."""
    taken = [s for s in DEFAULT_STOP_SIGNALS if _is_default(s)]
    return (*STOP_SIGNALS, *taken)


def _is_default(signum: int) -> bool:
    try:
        return signal.getsignal(signum) == signal.SIG_DFL
    except (ValueError, OSError):
        return False


class Interrupted(Exception):
    """One of :func:`stop_signals` arrived: the run stops after the current step."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(signal_name(self.signum))


@dataclass(frozen=True)
class Entry:
    """What one entry of a tracker's checkpointed state may hold.

    ``shape``: its shape (``None`` for an axis of any length); its values are
    finite, but NaN where ``missing`` (a value not seen yet) and ``+inf``
    where ``infinite`` (an extreme not met yet); ``whole``: whole numbers;
    ``least``/``most``: bounds of its finite values; ``optional``: it may be
    left out (its tracker then checks what it stands for otherwise).
    """

    shape: tuple[int | None, ...] = ()
    missing: bool = False
    infinite: bool = False
    whole: bool = False
    least: float | None = None
    most: float | None = None
    optional: bool = False

    def problem(self, value: Any) -> str | None:
        """What is wrong with ``value`` (None: nothing)."""
        array = np.asarray(value)
        if array.dtype.kind not in "biuf":
            return f"is not numeric ({array.dtype})"
        if array.ndim != len(self.shape) or any(n is not None and n != m for n, m in zip(self.shape, array.shape)):
            dims = ", ".join("n" if n is None else str(n) for n in self.shape)
            expected = "a number" if not self.shape else f"shape ({dims}{',' if len(self.shape) == 1 else ''})"
            return f"has shape {array.shape}, not {expected}"
        x = array.astype(np.float64)
        finite = np.isfinite(x)
        if not np.all(finite | (np.isnan(x) & self.missing) | ((x == np.inf) & self.infinite)):
            bad = float(x[~finite][0])
            return f"holds {bad!r}, not a finite number"
        values = x[finite]
        if self.whole and not np.all(values == np.round(values)):
            return "holds a value that is not a whole number"
        if self.least is not None and np.any(values < self.least):
            return f"holds {float(values[values < self.least][0])!r}, below {self.least:g}"
        if self.most is not None and np.any(values > self.most):
            return f"holds {float(values[values > self.most][0])!r}, above {self.most:g}"
        return None


class BadEntry(ValueError):
    """A checkpointed entry of a tracker's state that the tracker could not have written."""

    def __init__(self, key: str, problem: str):
        self.key, self.problem = key, problem
        super().__init__(f"tracker entry {key!r} {problem}")


def check_state(name: str, arrays: Mapping[str, Any], spec: Mapping[str, Entry]) -> None:
    """Check tracker ``name``'s checkpointed ``arrays`` against its ``spec``: none at all (a
    checkpoint of the initial state) or every entry of it, each as :class:`Entry` says;
    :class:`BadEntry` naming the first that is not (entries not in ``spec`` are ignored)."""
    if not arrays or not spec:
        return
    for key, entry in spec.items():
        if key not in arrays:
            if entry.optional:
                continue
            raise BadEntry(f"{name}.{key}", "is missing")
        problem = entry.problem(arrays[key])
        if problem:
            raise BadEntry(f"{name}.{key}", problem)


class Tracker:
    """Base class: every hook does nothing."""

    #: key of the tracker's section in ``summary.json`` and its checkpoint arrays
    name: str = ""

    def start(self, context: RunContext, sample: Sample, first: int) -> Signal:
        """Called once before the first step."""

    def step(self, sample: Sample) -> Signal:
        """Called after every accepted step."""

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        """Called after frame ``frame.index`` has been computed."""

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        """Called once when the run ends, however it ended."""

    def state_arrays(self) -> dict[str, np.ndarray | float]:
        """What a resume needs to continue this tracker exactly."""
        return {}

    def restore(self, arrays: dict[str, Any]) -> None:
        """Take back what :meth:`state_arrays` returned (checked first: :meth:`state_spec`)."""

    def state_spec(self, context: RunContext) -> dict[str, Entry]:
        """What each entry of :meth:`state_arrays` may hold in a run of ``context``."""
        return {}

    def summary(self) -> dict[str, Any] | None:
        """This tracker's section of ``summary.json`` (None: no section)."""
        return None


class FrameCollector(Tracker):
    """Keeps every frame in memory (``frames``): a run without files."""

    def __init__(self) -> None:
        self.frames: list[Frame] = []

    def frame(self, frame: Frame, sample: Sample) -> None:
        self.frames.append(frame)


class StepCallback(Tracker):
    """Calls ``callback(state)`` after every accepted step, with the step's read-only
    :class:`~shearband.run.context.StepState` (``t``, ``u``, ``dt``, counters, ``stats()``)."""

    def __init__(self, callback: Callable[[StepState], None]):
        self.callback = callback

    def step(self, sample: Sample) -> None:
        self.callback(sample.state)


class Progress(Tracker):
    """What a run tells its user while it goes: a tqdm bar over nominal strain (only when
    ``enabled``, e.g. on a terminal) and one-line notes passed to ``report``.

    The library prints nothing itself: a caller that wants the lines passes
    ``report`` (the command line: a line on stderr).  :meth:`warn` always
    reports, :meth:`note` only when ``verbose``.  The default reports nothing.
    """

    def __init__(self, enabled: bool = False, report: Callable[[str], None] | None = None, verbose: bool = False):
        self.enabled = enabled
        self.report = report
        self.verbose = verbose
        self.bar = None

    def warn(self, text: str) -> None:
        """A line the user must see (e.g. a run that may never end)."""
        if self.report is not None:
            self.report(text)

    def note(self, text: str) -> None:
        """A line for a verbose run (e.g. how q_b was derived)."""
        if self.verbose:
            self.warn(text)

    def start(self, context: RunContext, sample: Sample, first: int) -> None:
        if self.enabled:
            from tqdm import tqdm

            self.bar = tqdm(
                total=context.case.loading.strain,
                initial=sample.strain,
                unit="strain",
                bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} strain [{elapsed}<{remaining}]",
            )

    def step(self, sample: Sample) -> None:
        if self.bar is not None:
            self.bar.n = min(sample.strain, self.bar.total)
            self.bar.set_postfix(steps=sample.state.steps, refresh=False)
            self.bar.refresh() if self.bar.n >= self.bar.total else self.bar.update(0)

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        if self.bar is not None:
            self.bar.close()


class WallTimeLimit(Tracker):
    """Stops the run (:class:`~shearband.errors.SolverStopped` ``"wall-time limit"``) once
    ``limit`` seconds of wall time have passed since this process started the run or resume.

    The stop comes after an accepted step, so the checkpoint then written is a
    state the run continues from (``--resume``), exactly as after a signal.
    """

    def __init__(self, limit: float, clock: Callable[[], float] | None = None):
        import time

        self.limit = float(limit)
        self.clock = clock or time.perf_counter
        self.from_setup = clock is None  # count from the simulation's set-up (RunContext.started)
        self.started = self.clock()
        self.last = 0

    def start(self, context: RunContext, sample: Sample, first: int) -> None:
        self.started = context.started if self.from_setup else self.clock()
        self.last = context.last

    def _check(self, sample: Sample) -> None:
        spent = self.clock() - self.started
        if spent >= self.limit:
            raise SolverStopped("wall-time limit", f"{self.limit:g} s of wall time spent, at t = {sample.t:.6g}")

    def step(self, sample: Sample) -> None:
        self._check(sample)

    def frame(self, frame: Frame, sample: Sample) -> None:
        if frame.index < self.last:  # the last frame finishes the run
            self._check(sample)


class InterruptFlag(Tracker):
    """Turns :func:`stop_signals` (SIGINT, SIGTERM, SIGHUP, SIGUSR1, and SIGUSR2, SIGALRM,
    SIGXCPU, ... where they would end the process) into :class:`Interrupted` at the next step
    or frame.

    The handlers are installed by :meth:`installed` (main thread only) and
    set a flag; the run then stops between steps, never inside one.
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.last = 0

    @contextmanager
    def installed(self) -> Iterator[InterruptFlag]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return

        def handler(signum: int, _frame: Any) -> None:
            self.signum = signum

        previous = {s: signal.signal(s, handler) for s in stop_signals()}
        try:
            yield self
        finally:
            for s, h in previous.items():
                signal.signal(s, h)

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)

    def start(self, context: RunContext, sample: Sample, first: int) -> None:
        self.last = context.last

    def step(self, sample: Sample) -> None:
        self.check()

    def frame(self, frame: Frame, sample: Sample) -> None:
        if frame.index < self.last:  # a signal during the last frame lets the run finish
            self.check()
