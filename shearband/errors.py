"""Errors that shearband reports to its users, each with an exit code.

* :class:`InputError` (exit 2): a case file, a ``--set`` override or a
  command-line value is wrong.  The message names the source (file) and the
  key, so that one line on stderr says what to fix.
* :class:`SolverStopped` (exit 3): a run could not go on (a step failed even
  after retries, the step size fell below its floor, rigid loading found no
  stress, the wall-time limit was reached).  What was computed up to then is
  kept; ``summary.json`` says ``"status": "stopped"`` and the reason.
* :class:`OutputFailed` (exit 4): a file could not be written or read while
  running (disk full, directory removed or made read-only).  The message
  names the file; ``summary.json`` says ``"status": "stopped"``, ``"reason":
  "I/O error"`` when the disk still allows writing it, and the directory
  stays resumable from its last checkpoint once the cause is fixed.
* Exit 2 also covers an output directory that another shearband process is
  writing (it holds the directory's lock).
"""

from __future__ import annotations


def one_line(text: object) -> str:
    """``text`` with line breaks replaced, so an error stays on one line."""
    s = str(text)
    return " ".join(s.splitlines()) if ("\n" in s or "\r" in s) else s


def import_failure(module: str, extra: str, error: ImportError) -> str:
    """The one line said when ``module``, of the package's ``[extra]``, cannot be imported: not
    installed, or installed and failing with its own error (a library it loads missing, say)."""
    install = f"pip install 'shearband[{extra}]'"
    if isinstance(error, ModuleNotFoundError) and error.name == module:
        return f"{module} is not installed ({install})"
    return f"{module} cannot be imported ({type(error).__name__}: {one_line(error)}; it comes with {install})"


class ShearbandError(Exception):
    """Base class: an error with a one-line message and an exit code."""

    exit_code = 1


class InputError(ShearbandError):
    """Bad input, located by ``source`` (a file or ``--set``) and ``key``."""

    exit_code = 2

    def __init__(self, message: str, *, key: str | None = None, source: str | None = None):
        self.message = message
        self.key = key
        self.source = source
        super().__init__(str(self))

    def located(self, source: str) -> InputError:
        """Return the same error attributed to ``source`` if it has none yet."""
        if self.source is None:
            self.source = source
        self.args = (str(self),)
        return self

    def __str__(self) -> str:
        where = ": ".join(part for part in (self.source, self.key) if part)
        return f"{where}: {self.message}" if where else self.message


class CrossKeyError(InputError):
    """A rule between several keys is broken; ``involved`` are all the dotted keys it reads.

    An error is attributed to ``--set`` when any involved key was overridden.
    """

    def __init__(
        self, message: str, *, key: str | None = None, involved: tuple[str, ...] = (), source: str | None = None
    ):
        self.involved = tuple(involved)
        super().__init__(message, key=key, source=source)


class ParameterError(InputError):
    """A material or tapping parameter is out of its allowed range."""


class SolverStopped(ShearbandError):
    """A run stopped before its end; ``reason`` is a short name for why."""

    exit_code = 3

    def __init__(self, reason: str, detail: str = ""):
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


class OutputFailed(SolverStopped):
    """An OS error while writing (or reading) a run's files; ``path`` is the user's file."""

    exit_code = 4

    def __init__(self, detail: str, path: str | None = None):
        self.path = path
        super().__init__("I/O error", detail)


class StepFailed(Exception):
    """One step attempt failed (non-finite values, no Newton convergence).

    Caught by the step controller, which retries with a smaller step; it only
    reaches the user as a :class:`SolverStopped`.
    """

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)
