"""scipy's variable-order BDF on the method-of-lines system, as an integrator.

``du/dt = M^-1 F(u, t)`` with the analytic Jacobian in sparse form
(tridiagonal plus a dense row and column; SuperLU keeps that structure).
Only elastic loading: scipy's BDF has no mass matrix for the algebraic
stress row of rigid loading.

scipy keeps its own step history (Nordsieck array, order), so this
integrator restarts at every output frame: an uninterrupted run and a run
resumed from a frame checkpoint take the same steps.  A step whose rate,
Jacobian or factorization fails (chi <= 0, a floating-point error, a
singular matrix) restarts scipy from the last accepted step at a quarter
of its size, at most ``max_retries`` times in a row, then stops with the
named reason.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import BDF

from ..errors import SolverStopped, StepFailed
from ..model.layer import LayerModel
from .base import Tolerances
from .controller import NUMERICAL_ERRORS, SolverState, StepControl, numerical_failure


class ScipyBDF:
    """Adapter with the :class:`~shearband.solvers.controller.Controller` interface."""

    name = "scipy_bdf"
    implicit = True
    exact_midsegment_restart = False

    def __init__(self, model: LayerModel, tol: Tolerances, control: StepControl):
        if not model.differential[-1]:
            raise ValueError("scipy_bdf supports elastic loading only")
        self.model = model
        self.tol = tol
        self.control = control
        self.inv_mass = 1.0 / model.mass

    def _fun(self, t: float, u: np.ndarray) -> np.ndarray:
        return self.model.rate(u, t) * self.inv_mass

    def _jac(self, t: float, u: np.ndarray):
        _, jac = self.model.rate_and_jacobian(u, t)
        sparse = jac.to_sparse()
        sparse.data *= self.inv_mass[sparse.indices]
        return sparse

    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState:
        return SolverState(t=t, u=u.copy(), dt=dt, history={})

    def advance_to(
        self, state: SolverState, t_end: float, on_step: Callable[[SolverState], None] | None = None
    ) -> SolverState:
        c = self.control
        first = min(state.dt, t_end - state.t)
        retries = 0
        while state.t < t_end:
            solver: BDF | None = None
            try:
                solver = BDF(  # evaluates the rate at the start
                    self._fun,
                    state.t,
                    state.u,
                    t_end,
                    rtol=self.tol.rtol,
                    atol=self.tol.atol,
                    jac=self._jac,
                    first_step=first,
                    max_step=c.dt_max if np.isfinite(c.dt_max) else np.inf,
                )
                while solver.status == "running":
                    message = solver.step()
                    if solver.status == "failed":
                        raise StepFailed(f"scipy BDF: {message}")
                    self.model.check(solver.y)
                    state.t = t_end if solver.status == "finished" else float(solver.t)
                    state.u = solver.y.copy()
                    state.steps += 1
                    state.dt = float(solver.step_size) if solver.step_size else state.dt
                    if on_step is not None:
                        on_step(state)
                    retries = 0
            except NUMERICAL_ERRORS as exc:  # a failed rate, Jacobian or LU: restart smaller
                failure = numerical_failure(exc)
                state.rejected += 1
                retries += 1
                first = 0.25 * max(state.dt, c.dt_min)
                if retries > c.max_retries or first < c.dt_min:
                    raise SolverStopped("step failed", f"{failure.reason} at t = {state.t:.6g}") from None
            if solver is not None:
                state.newton_iterations += int(solver.nlu)
        return state
