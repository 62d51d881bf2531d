"""What a run carries from one step to the next: :class:`SolverState` and its :class:`History`.

The history has two parts, each written by one owner: the
:class:`StepperHistory` a one-step scheme returns from ``attempt`` and reads
at its next one, and the :class:`ControlHistory` of the step controller.
Every entry is a float or a float array (None: not kept), saved in
``checkpoint.npz`` under its name, so a resumed run continues bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

__all__ = ["ControlHistory", "History", "SolverState", "StepperHistory"]


@dataclass(frozen=True)
class StepperHistory:
    """What a one-step scheme keeps from its last accepted step (None: not kept).

    Explicit schemes keep ``F``; the implicit ones ``F``, ``u_prev`` and
    ``dt_prev``; FiPy's also ``sweep_rate``; the Rosenbrock schemes nothing.
    """

    #: ``F(u, t)`` at the state (an explicit scheme's first stage, an implicit one's error estimate)
    F: np.ndarray | None = None
    #: the state before the last step (BDF2, the Newton guess, the Hermite predictor)
    u_prev: np.ndarray | None = None
    #: the size of the last step
    dt_prev: float | None = None
    #: FiPy's sweeps: ``[contraction rate, h, steps since measured]``
    sweep_rate: np.ndarray | None = None


@dataclass(frozen=True)
class ControlHistory:
    """What the step controller keeps (None: not kept)."""

    #: the last accepted step and its error (at least 1e-2): Gustafsson's predictive limit
    accepted_dt: float | None = None
    accepted_error: float | None = None
    #: the regrowth cap after a rejection, and the rejected step that lifts it
    regrowth_cap: float | None = None
    regrowth_release: float | None = None


_PARTS = {"stepper": StepperHistory, "control": ControlHistory}


@dataclass(frozen=True)
class History:
    """The stepper's and the controller's memory of the run, each its own."""

    stepper: StepperHistory = field(default_factory=StepperHistory)
    control: ControlHistory = field(default_factory=ControlHistory)

    @staticmethod
    def keys() -> tuple[str, ...]:
        """The names of every entry, in the order they are saved."""
        return tuple(f.name for part in _PARTS.values() for f in fields(part))

    def entries(self) -> dict[str, Any]:
        """The entries kept (not None), by name."""
        out: dict[str, Any] = {}
        for part in (self.stepper, self.control):
            for f in fields(part):
                value = getattr(part, f.name)
                if value is not None:
                    out[f.name] = value
        return out

    @classmethod
    def from_entries(cls, entries: dict[str, Any]) -> History:
        """The history of :meth:`entries`; ``ValueError`` naming an entry that is none of :meth:`keys`."""
        unknown = sorted(set(entries) - set(cls.keys()))
        if unknown:
            raise ValueError(f"unknown stepper history entry {unknown[0]!r}")
        parts = {
            name: kind(**{f.name: entries[f.name] for f in fields(kind) if f.name in entries})
            for name, kind in _PARTS.items()
        }
        return cls(**parts)

    def copy(self) -> History:
        """An independent copy (its arrays copied)."""
        return History.from_entries(
            {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self.entries().items()}
        )


@dataclass
class SolverState:
    """Everything needed to continue a run exactly."""

    t: float
    u: np.ndarray
    dt: float
    history: History = field(default_factory=History)
    steps: int = 0
    rejected: int = 0
    newton_iterations: int = 0

    def stats(self) -> dict[str, int]:
        return {"steps": self.steps, "rejected_steps": self.rejected, "newton_iterations": self.newton_iterations}

    def copy(self) -> SolverState:
        """An independent copy of the state (the integrators replace, never edit, its arrays)."""
        return replace(self, u=self.u.copy(), history=self.history.copy())
