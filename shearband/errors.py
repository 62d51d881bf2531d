"""Errors that shearband reports to its users, each with an exit code.

* :class:`InputError` (exit 2): a case file, a ``--set`` override or a
  command-line value is wrong.  The message names the source (file) and the
  key, so that one line on stderr says what to fix.
* :class:`SolverStopped` (exit 3): a run could not go on (a step failed even
  after retries, the step size fell below its floor, rigid loading found no
  stress).  What was computed up to then is kept.
"""
from __future__ import annotations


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

    def located(self, source: str) -> "InputError":
        """Return the same error attributed to ``source`` if it has none yet."""
        if self.source is None:
            self.source = source
        self.args = (str(self),)
        return self

    def __str__(self) -> str:
        where = ": ".join(part for part in (self.source, self.key) if part)
        return f"{where}: {self.message}" if where else self.message


class ParameterError(InputError):
    """A material or tapping parameter is out of its allowed range."""


class SolverStopped(ShearbandError):
    """A run stopped before its end; ``reason`` is a short name for why."""

    exit_code = 3

    def __init__(self, reason: str, detail: str = ""):
        self.reason = reason
        self.detail = detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


class StepFailed(Exception):
    """One step attempt failed (non-finite values, no Newton convergence).

    Caught by the step controller, which retries with a smaller step; it only
    reaches the user as a :class:`SolverStopped`.
    """

    def __init__(self, reason: str):
        self.reason = reason
        super().__init__(reason)
