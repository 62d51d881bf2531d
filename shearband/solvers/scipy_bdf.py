"""scipy's variable-order BDF on the method-of-lines system, as an integrator.

``du/dt = M^-1 F(u, t)`` with the analytic Jacobian in sparse form
(tridiagonal plus a dense row and column; SuperLU keeps that structure).
Only elastic loading: scipy's BDF has no mass matrix for the algebraic
stress row of rigid loading.

scipy keeps its own step history, so this integrator restarts at every
output frame and after a step whose rate, Jacobian or factorization fails
(chi <= 0, a floating-point error, a singular matrix), as
:mod:`shearband.solvers.restarting` says.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import BDF
from scipy.sparse import csc_matrix

from ..errors import StepFailed
from .restarting import Restarting
from .state import SolverState


class ScipyBDF(Restarting):
    """scipy's BDF with the :class:`~shearband.solvers.controller.Controller` interface."""

    name = "scipy_bdf"

    def _fun(self, t: float, u: np.ndarray) -> np.ndarray:
        return self.model.rate(u, t) * self.inv_mass

    def _jac(self, t: float, u: np.ndarray) -> csc_matrix:
        _, jac = self.model.rate_and_jacobian(u, t)
        sparse = jac.to_sparse()
        sparse.data *= self.inv_mass[sparse.indices]
        return sparse

    def integrate(
        self, state: SolverState, t_end: float, first: float, on_step: Callable[[SolverState], None] | None
    ) -> None:
        c = self.control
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
        try:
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
        finally:
            state.newton_iterations += int(solver.nlu)
