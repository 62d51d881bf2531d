"""The command line's dealings with its process: stop signals outside a run, stdout in a pipe.

* :func:`signals_end`: outside a run or a sweep (which handle them
  themselves), the stop signals end a command as an exception
  (:class:`Signalled`), so that its temporary files are removed and its exit
  is 128 + N.
* :func:`final_line`: the one line a finished command prints on stdout; a
  reader that has gone (``| head``) or a full disk costs the line, never the
  result (:func:`drop_stdout`); :func:`stdout_named` names stdout in the
  error of a command whose output is its result.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sys
import threading
from collections.abc import Iterator
from typing import Any


def final_line(text: str) -> None:
    """The one line a finished command prints on stdout (in a pipe too: ``| tail``, a batch log).

    A reader that has gone (``| head -0``) costs the line, never the result: the exit
    code stays the command's, with nothing on stderr.
    """
    try:
        print(text, flush=True)
    except BrokenPipeError:
        drop_stdout()
    except OSError as exc:  # (a full disk under a batch log): said on stderr, the result stands
        print(
            f"shearband: warning: the final line could not be written to stdout ({exc.strerror or exc})",
            file=sys.stderr,
        )
        drop_stdout()


#: Commands whose output on stdout is their result (their errors writing it name stdout).
PRINTING = ("homogeneous", "check", "keys", "schema", "cases")
#: What starts every line of a command that fails.
ERROR_PREFIX = "shearband: error: "


def reopen_closed_streams() -> tuple[str, ...]:
    """Make a stdout or stderr the process was started without (``>&-``, ``2>&-``) the null device,
    so that nothing writes to a stream that is not there; returns the names of those streams."""
    closed = []
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None:
            try:
                os.fstat(stream.fileno())
                continue
            except (io.UnsupportedOperation, AttributeError):
                continue  # a stream without a descriptor (in memory): there
            except (OSError, ValueError):
                pass  # its descriptor was closed
        setattr(sys, name, open(os.devnull, "w", encoding="utf-8"))  # (for the process's life)
        closed.append(name)
    return tuple(closed)


@contextlib.contextmanager
def stdout_named(command: str) -> Iterator[None]:
    """An ``OSError`` without a file name in a command of :data:`PRINTING` is one writing stdout
    (a full disk): it names ``stdout`` (a reader gone stays ``BrokenPipeError``)."""
    if command not in PRINTING:
        yield
        return
    try:
        yield
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except OSError as exc:
        if exc.filename is not None:
            raise
        drop_stdout()
        raise OSError(exc.errno, exc.strerror or str(exc), "stdout") from None


@contextlib.contextmanager
def interrupts_deferred() -> Iterator[None]:
    """A Ctrl-C (SIGINT), SIGTERM or SIGHUP while the command line imports its modules is held
    until they are imported, then raised as ``KeyboardInterrupt`` or :class:`Signalled` (a signal
    that lands inside a C extension's import, numpy's, turns into an ``ImportError`` there)."""
    if threading.current_thread() is not threading.main_thread() or (
        signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield
        return
    held: list[int] = []
    others = [s for s in (signal.SIGTERM, signal.SIGHUP) if signal.getsignal(s) is signal.SIG_DFL]
    previous = {s: signal.signal(s, lambda signum, _frame: held.append(signum)) for s in (signal.SIGINT, *others)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if held:
        if held[0] == signal.SIGINT:
            raise KeyboardInterrupt
        raise Signalled(held[0])


def drop_stdout() -> None:
    """Point stdout at the null device once its reader has gone (so that the interpreter's last
    flush fails silently too)."""
    with contextlib.suppress(OSError, ValueError):
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


class Signalled(BaseException):
    """A stop signal (SIGTERM, SIGHUP, SIGUSR1, ...) during a command without a run loop
    (``homogeneous``, ``check``, ``keys``, ``schema``, ``view``)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@contextlib.contextmanager
def signals_end(command: str) -> Iterator[None]:
    """Outside a run or a sweep (which handle them themselves), the stop signals
    (:func:`~shearband.run.trackers.stop_signals` but SIGINT, which is ``KeyboardInterrupt``) end
    the command as an exception: its temporary files are removed and the exit is 128 + N."""
    if command not in (*PRINTING, "view"):
        yield
        return
    from ..run.trackers import stop_signals

    def handler(signum: int, _frame: object) -> None:
        _RECEIVED.append(signum)
        jit = sys.modules.get("shearband.physics.jit")  # (not imported: nothing compiles)
        if jit is None or not jit.compiling():  # (while numba compiles: raised when it is done)
            raise Signalled(signum)

    hook = sys.unraisablehook

    def unraisable(info: Any) -> None:  # (a Signalled swallowed by a callback or a __del__: no report)
        if not isinstance(info.exc_value, Signalled):
            hook(info)

    _RECEIVED.clear()
    previous = {s: signal.signal(s, handler) for s in stop_signals() if s != signal.SIGINT}
    sys.unraisablehook = unraisable
    try:
        yield
        raise_received()  # (a signal whose exception was swallowed ends the command here)
    finally:
        sys.unraisablehook = hook
        for s, h in previous.items():
            signal.signal(s, h)
        _RECEIVED.clear()


#: The stop signals :func:`signals_end`'s handler has received during the command.
_RECEIVED: list[int] = []


def raise_received() -> None:
    """Raise :class:`Signalled` for a stop signal already received: its exception, raised inside a
    C callback or a ``__del__`` (numba's compiler runs both), is swallowed there; a loop that
    writes a command's output calls this between its pieces."""
    if _RECEIVED:
        raise Signalled(_RECEIVED[0])
