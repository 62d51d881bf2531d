"""Integrators with a loop of their own (scipy's BDF, SUNDIALS CVODE), restarted where they fail.

Their step history (Nordsieck array, order) cannot be saved, so they start
afresh at every output frame (a run resumed from a frame checkpoint takes the
same steps) and, after a failure, from the last accepted step at a quarter of
its size, at most ``max_retries`` times in a row before a named stop.  Both
solve ``du/dt = M^-1 F``: elastic loading only (no mass matrix for the
algebraic stress row of rigid loading).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import numpy as np

from ..errors import SolverStopped
from ..model.layer import LayerModel
from .controller import NUMERICAL_ERRORS, numerical_failure
from .settings import StepControl, Tolerances
from .state import SolverState


class Restarting:
    """The restart-and-retry loop; a subclass runs one fresh integration (:meth:`integrate`)."""

    name: ClassVar[str] = ""
    implicit: ClassVar[bool] = True
    exact_midsegment_restart: ClassVar[bool] = False

    def __init__(self, model: LayerModel, tol: Tolerances, control: StepControl):
        if not model.differential[-1]:
            raise ValueError(f"{self.name} supports elastic loading only")
        self.model = model
        self.tol = tol
        self.control = control
        self.inv_mass = 1.0 / model.mass

    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState:
        return SolverState(t=t, u=u.copy(), dt=dt)

    def integrate(
        self, state: SolverState, t_end: float, first: float, on_step: Callable[[SolverState], None] | None
    ) -> None:
        """Integrate afresh from ``state`` with a first step ``first``, updating ``state`` after every
        accepted step, until ``t_end``; a failure raises one of ``NUMERICAL_ERRORS``."""
        raise NotImplementedError

    def advance_to(
        self, state: SolverState, t_end: float, on_step: Callable[[SolverState], None] | None = None
    ) -> SolverState:
        """Advance ``state`` in place to exactly ``t_end``, restarting after each failure."""
        c = self.control
        first = min(state.dt, t_end - state.t)
        retries = 0
        while state.t < t_end:
            steps = state.steps
            try:
                self.integrate(state, t_end, first, on_step)
            except NUMERICAL_ERRORS as exc:
                failure = numerical_failure(exc)
                state.rejected += 1
                retries = 1 if state.steps > steps else retries + 1
                first = 0.25 * max(state.dt, c.dt_min)
                if retries > c.max_retries or first < c.dt_min:
                    raise SolverStopped("step failed", f"{failure.reason} at t = {state.t:.6g}") from None
                first = min(first, t_end - state.t)
        return state
