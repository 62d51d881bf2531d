"""SUNDIALS CVODE (through scikit-sundae) on the method-of-lines system, as an integrator.

``du/dt = M^-1 F(u, t)`` by CVODE's variable-order BDF (orders 1-5) with
Newton iterations on ``I - gamma M^-1 dF/du``.  Two linear solvers
(``linear``; :data:`LINEAR` by default):

* ``"bordered"`` (the default): GMRES whose preconditioner is the O(N)
  bordered LU (:meth:`~shearband.model.bordered.BorderedMatrix.factor`) of
  ``M - gamma dF/du`` at the Jacobian of the last set-up, and whose
  Jacobian-vector products use that same Jacobian, so that GMRES converges
  in one iteration: a modified Newton with a stale Jacobian, as CVODE's
  direct solvers do, at O(N) per solve;
* ``"sparse"``: the exact Jacobian as a sparse matrix of fixed pattern
  (tridiagonal plus the dense stress row and column, the
  :class:`~shearband.model.bordered.BorderedMatrix` of
  :meth:`~shearband.model.layer.LayerModel.rate_and_jacobian`) factored by
  SuperLU_MT on one thread, what a user of CVODE would write.  SuperLU_MT
  can abort the process on large grids ("Storage for U columns exceeded",
  seen at N = 3200), which no caller can catch: it is not the default.

CVODE keeps the Jacobian across steps and refreshes it when its Newton
iterations slow down.  The error test is CVODE's, with the case's ``rtol``
and ``atol``.  CVODE's global error on the benchmark scene is some 100 rtol
(rodas4p's about 1 rtol), so it needs a tighter rtol than rodas4p for the
same accuracy.

Only elastic loading, and a restart at every output frame and wherever
CVODE gives up, as :mod:`shearband.solvers.restarting` says.  A rate or
Jacobian that fails (a floating-point error, chi <= 0 in a Newton iterate)
is returned to CVODE as NaN, which fails its Newton iteration: CVODE
retries the step smaller.  Those retries are CVODE's own and not counted;
``rejected`` counts the restarts.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from scipy.sparse import csc_matrix
from sksundae.cvode import CVODE, CVODEJacTimes, CVODEPrecond  # type: ignore[import-untyped]

from ..errors import StepFailed
from ..model.bordered import BorderedLU, BorderedMatrix
from ..model.layer import LayerModel
from .controller import NUMERICAL_ERRORS, numerical_failure
from .restarting import Restarting
from .settings import StepControl, Tolerances
from .state import SolverState

#: CVODE's linear solvers here: GMRES preconditioned by the bordered LU, or SuperLU_MT.
LINEAR_SOLVERS = ("bordered", "sparse")
#: The linear solver of a :class:`Cvode` built without one (``benchmarks/bench_integration.py``
#: also times ``"sparse"``, what a user of CVODE would write).
LINEAR = "bordered"
#: CVODE's return status when the step reached the stop time
_TSTOP_RETURN = 1


def bordered_pattern(n: int) -> tuple[csc_matrix, np.ndarray]:
    """The CSC pattern of an ``(n+1) x (n+1)`` bordered matrix and the order of its values.

    :func:`bordered_values` lists the entries as ``lower[1:], diag,
    upper[:-1], column, row, corner``; ``values[order]`` are the same
    entries in the pattern's CSC order (by column, then row).
    """
    i = np.arange(n)
    rows = np.concatenate([i[1:], i, i[:-1], i, np.full(n, n), [n]])
    cols = np.concatenate([i[:-1], i, i[1:], np.full(n, n), i, [n]])
    labels = np.arange(1, rows.size + 1, dtype=float)
    pattern = csc_matrix((labels, (rows, cols)), shape=(n + 1, n + 1))
    pattern.sort_indices()
    order = pattern.data.astype(np.int64) - 1
    pattern.data[:] = 1.0
    return pattern, order


def bordered_values(jac: BorderedMatrix) -> np.ndarray:
    """The entries of ``jac`` in the order :func:`bordered_pattern` expects."""
    return np.concatenate([jac.lower[1:], jac.diag, jac.upper[:-1], jac.column, jac.row, [jac.corner]])


class Cvode(Restarting):
    """CVODE with the :class:`~shearband.solvers.controller.Controller` interface."""

    name = "cvode"

    def __init__(self, model: LayerModel, tol: Tolerances, control: StepControl, linear: str | None = None):
        linear = LINEAR if linear is None else linear
        if linear not in LINEAR_SOLVERS:
            raise ValueError(f"linear must be one of {', '.join(LINEAR_SOLVERS)}, got {linear!r}")
        super().__init__(model, tol, control)
        self.linear = linear
        self._jacobian: BorderedMatrix | None = None
        self._factors: BorderedLU | None = None
        n = model.grid.cells
        self.pattern, self._order = bordered_pattern(n)
        #: ``1/M`` of each value's row, in CSC order
        self._row_scale = self.inv_mass[self.pattern.indices]
        #: the first failure of a rate or Jacobian since the last accepted step (its reason)
        self.failure: str | None = None

    # -- what CVODE calls --------------------------------------------------------------
    def _rhs(self, t: float, u: np.ndarray, out: np.ndarray) -> None:
        try:
            if np.any(u[:-1] <= 0.0):
                raise StepFailed("compactivity left chi > 0")
            out[:] = self.model.rate(u, t) * self.inv_mass
        except NUMERICAL_ERRORS as exc:
            self._failed(exc)
            out[:] = np.nan

    def _jac(self, t: float, u: np.ndarray, _f: np.ndarray, out: np.ndarray) -> None:
        try:
            _, jac = self.model.rate_and_jacobian(u, t)
            out[:] = bordered_values(jac)[self._order] * self._row_scale
        except NUMERICAL_ERRORS as exc:
            self._failed(exc)
            out[:] = np.nan

    def _failed(self, exc: BaseException) -> None:
        if self.failure is None:
            self.failure = numerical_failure(exc).reason

    def _psetup(self, t: float, u: np.ndarray, _f: np.ndarray, jok: int, jnew: list[int], gamma: float) -> None:
        """The preconditioner ``P = I - gamma M^-1 dF/du``: the Jacobian kept while CVODE says
        it may be (``jok``), the bordered LU of ``M - gamma dF/du`` refactored for each gamma."""
        try:
            if not jok or self._jacobian is None:
                self._jacobian = self.model.rate_and_jacobian(u, t)[1]
                jnew[0] = 1
            else:
                jnew[0] = 0
            self._factors = self._jacobian.shifted(self.model.mass, gamma).factor()
        except NUMERICAL_ERRORS as exc:
            self._failed(exc)
            self._factors = None

    def _psolve(
        self, t: float, u: np.ndarray, _f: np.ndarray, r: np.ndarray, z: np.ndarray, gamma: float, delta: float, lr: int
    ) -> None:
        """``P z = r``: ``(M - gamma dF/du) z = M r`` by the bordered LU (O(N))."""
        if self._factors is None:
            z[:] = np.nan
            return
        z[:] = self._factors.solve(self.model.mass * r)

    def _jtimes(self, t: float, u: np.ndarray, _f: np.ndarray, v: np.ndarray, jv: np.ndarray) -> None:
        """``M^-1 dF/du v`` with the Jacobian of the last preconditioner set-up (a stale Jacobian,
        as CVODE's direct solvers keep one): GMRES then converges in one iteration."""
        if self._jacobian is None:
            jv[:] = np.nan
            return
        jv[:] = self._jacobian.dot(v) * self.inv_mass

    def solver(self, first_step: float) -> CVODE:
        """A CVODE solver of the model whose first step is ``first_step``."""
        c = self.control
        common = {
            "method": "BDF",
            "rtol": self.tol.rtol,
            "atol": self.tol.atol,
            "first_step": first_step,
            "max_step": c.dt_max if np.isfinite(c.dt_max) else 0.0,
        }
        if self.linear == "bordered":
            self._jacobian, self._factors = None, None
            return CVODE(
                self._rhs,
                linsolver="gmres",
                krylov_dim=5,
                precond=CVODEPrecond(self._psetup, self._psolve, side="left"),
                jactimes=CVODEJacTimes(None, self._jtimes),
                **common,
            )
        with warnings.catch_warnings():  # the pattern is for SuperLU; scikit-sundae warns jacfn replaces its own
            warnings.filterwarnings("ignore", message="Custom sparse Jacobian", category=UserWarning)
            return CVODE(self._rhs, linsolver="sparse", sparsity=self.pattern, jacfn=self._jac, nthreads=1, **common)

    # -- the integrator ----------------------------------------------------------------
    def integrate(
        self, state: SolverState, t_end: float, first: float, on_step: Callable[[SolverState], None] | None
    ) -> None:
        solver = self.solver(first)
        self.failure = None
        start = solver.init_step(state.t, state.u)
        evaluations = int(start.nfev)
        while state.t < t_end:
            result = solver.step(t_end, method="onestep", tstop=t_end)
            if not result.success:
                cause = f" after {self.failure}" if self.failure else ""
                raise StepFailed(f"CVODE: {result.message.rstrip('.')}{cause}")
            u = np.asarray(result.y, dtype=float).reshape(-1)
            self.model.check(u)
            t_new = t_end if result.status == _TSTOP_RETURN else float(np.ravel(result.t)[0])
            state.dt = t_new - state.t if t_new > state.t else state.dt
            state.t, state.u = t_new, u.copy()
            state.steps += 1
            state.newton_iterations += int(result.nfev) - evaluations
            evaluations = int(result.nfev)
            self.failure = None
            if on_step is not None:
                on_step(state)
