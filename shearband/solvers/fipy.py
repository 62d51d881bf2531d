"""The FiPy backend: the compactivity equation written with FiPy terms.

This is the reference implementation of the layer's time step, solved by
FiPy instead of the native Newton iteration.  The equation on ``0 <= y <= L`` with no-flux walls is::

    c0 dchi/dt = S(s, chi) + d/dy( D dchi/dy ),      D = ell^2 |q(s, chi)|

with the stress uniform across the layer:

    elastic:  ds/dt = mu (q_b - <q(s, chi)>)
    rigid:    <q(s, chi)> = q_b

In FiPy terms, one backward-Euler step of the chi equation reads::

    TransientTerm(coeff=c0) == DiffusionTerm(coeff=D_face)
                               + ImplicitSourceTerm(coeff=S_imp) + S_exp

* ``D_face`` (a FaceVariable) is ``ell^2`` times the arithmetic mean of the
  two neighbouring cells' ``|q|`` on interior faces and 0 on the walls (FiPy's
  default no-flux condition ignores it there anyway); a constant
  ``model.diffusivity`` replaces it when set.
* The source is linearized about the current sweep iterate ``chi_k``,
  ``S(chi) ~ S(chi_k) + S'(chi_k) (chi - chi_k)``: the non-positive part of
  the slope is implicit, ``S_imp = min(S', 0)``, the rest explicit,
  ``S_exp = S(chi_k) - S_imp chi_k`` (plus the manufactured forcing when the
  model has one).  At a converged sweep ``S_imp chi + S_exp = S(chi)``.

A step sweeps: set the coefficients from ``(chi_k, s_k)``, let FiPy build
and solve the linear system (``eq.sweep``), then put the stress back at the
new ``chi`` (the scalar backward-Euler stress equation, or the stress that
carries ``q_b``).  Once the sweeps have converged, the step solves the same
backward-Euler equations ``M (u1 - u0) = dt F(u1, t + dt)`` as the native
:class:`~shearband.solvers.implicit.BackwardEuler`, and the error estimate
``dt/2 (f1 - f0)`` and the history are the same, so the two backends are
interchangeable under :class:`~shearband.solvers.controller.Controller`.

The variable-step BDF2 step (``w = dt / dt_prev``)::

    M (u1 - r) = h F(u1, t + dt),   r = (1+w)^2/(1+2w) u0 - w^2/(1+2w) u_prev,
                                    h = dt (1+w)/(1+2w)

is one backward-Euler step of size ``h`` from the "old" value ``r``, so
:class:`FipyBDF2` runs the same sweeps with ``chi.old = r_chi``, FiPy's
``dt = h`` and the stress row solved from ``r_s``; it solves the equations
of the native :class:`~shearband.solvers.implicit.BDF2` (backward Euler
for the first step), with its error estimate and history.

FiPy is imported only here, so a run with the native backend never loads it.
The linear solver is the SciPy suite's sparse LU (no PETSc, Trilinos or
pysparse needed).
"""
from __future__ import annotations

import numpy as np
from fipy import (
    CellVariable,
    DiffusionTerm,
    FaceVariable,
    Grid1D,
    ImplicitSourceTerm,
    TransientTerm,
)
from fipy.solvers.scipy import LinearLUSolver

from ..errors import StepFailed
from ..model.layer import LayerModel
from .base import Stepper, StepResult, Tolerances

#: Relative tolerance (on ||b||) of FiPy's LU solve with iterative refinement:
#: far below any sweep tolerance, so the linear solve never limits agreement.
LINEAR_TOLERANCE = 1e-13


class FipyStepper(Stepper):
    """Backward Euler with FiPy: ``eq.sweep`` on chi, the stress solved between sweeps.

    Parameters
    ----------
    model : LayerModel
        The layer (parameters, grid, loading, switches, forcing).
    tol : Tolerances
        ``newton_tol`` bounds the change of ``u`` between converged sweeps,
        as it bounds the native Newton increment; ``rtol``, ``atol`` weight
        the error estimate.
    max_sweeps : int
        Sweeps allowed per step before it fails (the controller retries smaller).
    sweep_tol : float
        Bound on the sweep residual: FiPy's ``L chi_k - b`` before the solve,
        scaled by ``h / (c0 V)`` to a defect in chi, relative to
        ``|chi_k| + atol`` (max norm).
    """

    name = "backward_euler"  # FiPy's TransientTerm is implicit Euler
    order = 1
    implicit = True

    def __init__(self, model: LayerModel, tol: Tolerances, max_sweeps: int = 50, sweep_tol: float = 1e-8):
        super().__init__(model, tol)
        self.max_sweeps = int(max_sweeps)
        self.sweep_tol = float(sweep_tol)
        self.sweeps = 0  # total sweeps over the run (for timing)

        self.mesh = Grid1D(nx=model.grid.cells, dx=model.grid.dy)
        self.chi = CellVariable(mesh=self.mesh, name="chi", value=1.0, hasOld=True)
        self.d_face = FaceVariable(mesh=self.mesh, name="D_face", value=0.0)
        self.s_imp = CellVariable(mesh=self.mesh, name="S_imp", value=0.0)
        self.s_exp = CellVariable(mesh=self.mesh, name="S_exp", value=0.0)

        self.equation = (
            TransientTerm(coeff=model.c0, var=self.chi)
            == DiffusionTerm(coeff=self.d_face, var=self.chi)
            + ImplicitSourceTerm(coeff=self.s_imp, var=self.chi)
            + self.s_exp
        )
        self.solver = LinearLUSolver(tolerance=LINEAR_TOLERANCE, criterion="RHS", iterations=10)

        self._cell_volumes = np.asarray(self.mesh.cellVolumes)
        self._h = 1.0  # FiPy's dt of the current sweeps

    # -- coefficients of the FiPy equation ----------------------------------
    def _update_coefficients(self, chi_k: np.ndarray, s_k: float, f_chi: np.ndarray | None) -> None:
        """Set ``D_face``, ``S_imp`` and ``S_exp`` from the sweep iterate ``(chi_k, s_k)``."""
        m = self.model
        src = m.source_terms(s_k, chi_k)
        s_imp = np.minimum(src.d_chi, 0.0)
        s_exp = src.value - s_imp * chi_k
        if f_chi is not None:
            s_exp = s_exp + f_chi

        d_face = np.zeros(chi_k.size + 1)  # faces 0..N; 0 and N are the walls
        d_face[1:-1] = m.face_diffusivity(np.abs(src.local.q))

        self.s_imp.setValue(s_imp)
        self.s_exp.setValue(s_exp)
        self.d_face.setValue(d_face)

    def _sweep_residual(self, var, matrix, rhs) -> float:
        """FiPy's residual ``L x - b`` (before the solve) as a relative defect in chi.

        Row i of the system is ``V_i [c0 (x_i - x_old,i)/h - S_i - div_i]``
        (up to sign; ``h`` is FiPy's ``dt``: the step, or BDF2's ``h``), so
        ``h / (c0 V_i)`` times it is the implicit step's defect of ``chi_i``;
        it is measured relative to ``|x_i| + atol``.
        """
        x = np.asarray(var).ravel()
        r = np.asarray(matrix * x - rhs).ravel()
        defect = np.abs(r) * self._h / (self.model.c0 * self._cell_volumes)
        return float(np.max(defect / (np.abs(x) + self.tol.atol)))

    # -- the sweeps ------------------------------------------------------------
    def _solve(self, chi_old: np.ndarray, s_old: float, h: float, t1: float,
               guess: np.ndarray) -> tuple[np.ndarray, int]:
        """Solve ``M (u - u_old) = h F(u, t1)`` by sweeps from ``guess``; return u and the sweep count.

        ``u_old = (chi_old, s_old)`` is ``u0`` for backward Euler and BDF2's
        combination ``r`` of ``u0`` and ``u_prev``.  Sweep k sets the
        coefficients at ``(chi_k, s_k)`` (so ``S_imp chi_k + S_exp = S(chi_k)``:
        the residual FiPy reports before its solve is the nonlinear residual
        of ``chi_k``), solves for ``chi_{k+1}``, then puts the stress
        ``s_{k+1}`` at ``chi_{k+1}``.  Converged when that residual is below
        ``sweep_tol`` and the sweep changed every unknown by at most
        ``newton_tol (|u| + atol)``.
        """
        m = self.model
        f_chi = None
        if m.forcing is not None:
            f_chi = np.asarray(m.forcing(t1)[0], dtype=float)

        self.chi.setValue(chi_old)
        self.chi.updateOld()  # TransientTerm uses chi.old
        self.chi.setValue(guess[:-1])
        chi_k, s_k = guess[:-1].copy(), float(guess[-1])
        self._h = h

        for sweep in range(1, self.max_sweeps + 1):
            self._update_coefficients(chi_k, s_k, f_chi)
            residual = self.equation.sweep(var=self.chi, dt=h, solver=self.solver,
                                           residualFn=self._sweep_residual)
            self.sweeps += 1
            chi_new = np.array(self.chi.value, dtype=float)
            m.check(np.append(chi_new, s_k))
            s_new = m.stress_of_step(chi_new, s_old, s_k, h, t1)
            u_new = np.append(chi_new, s_new)
            m.check(u_new)
            change = np.abs(u_new - np.append(chi_k, s_k)) / (np.abs(u_new) + self.tol.atol)
            chi_k, s_k = chi_new, s_new
            if residual <= self.sweep_tol and float(np.max(change)) <= self.tol.newton_tol:
                return np.append(chi_k, s_k), sweep
        raise StepFailed(
            f"FiPy sweeps did not converge in {self.max_sweeps} sweeps "
            f"(residual {residual:.3g}, change {float(np.max(change)):.3g})"
        )

    # -- one step ------------------------------------------------------------
    def attempt(self, t, u0, dt, history):
        """One backward-Euler step by sweeps (:meth:`_solve` from ``u0``), from the native first guess."""
        m = self.model
        t1 = t + dt
        chi_old, s_old = m.split(u0)
        u1, sweeps = self._solve(chi_old, s_old, dt, t1, self.guess(u0, dt, history))
        f1 = m.rate(u1, t1)
        e = 0.5 * dt * (self.f_of(f1) - self.f_of(history["F"]))
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": f1, "u_prev": u0, "dt_prev": dt}, sweeps)


class FipyBDF2(FipyStepper):
    """Variable-step BDF2 with FiPy: backward-Euler sweeps of size ``h`` from BDF2's ``r``.

    With ``w = dt / dt_prev`` the step solves ``M (u1 - r) = h F(u1, t + dt)``,
    ``r = (1+w)^2/(1+2w) u0 - w^2/(1+2w) u_prev``, ``h = dt (1+w)/(1+2w)``,
    as the native :class:`~shearband.solvers.implicit.BDF2`; the first step
    (no ``u_prev``) is backward Euler.  Error ``2/5 (u1 - u_pred)`` with the
    Hermite predictor.  Parameters as :class:`FipyStepper`.
    """

    name = "bdf2"
    order = 2
    max_step_ratio = 2.4

    def attempt(self, t, u0, dt, history):
        """One BDF2 step by sweeps; backward Euler when the history has no ``u_prev``."""
        if "u_prev" not in history:
            return super().attempt(t, u0, dt, history)
        m = self.model
        t1 = t + dt
        w = dt / history["dt_prev"]
        c0 = (1.0 + w) ** 2 / (1.0 + 2.0 * w)
        c1 = w * w / (1.0 + 2.0 * w)
        h = dt * (1.0 + w) / (1.0 + 2.0 * w)
        chi_r, s_r = m.split(c0 * u0 - c1 * history["u_prev"])
        u1, sweeps = self._solve(chi_r, s_r, h, t1, self.guess(u0, dt, history))
        f1 = m.rate(u1, t1)
        e = 0.4 * (u1 - self.hermite_predictor(u0, dt, history))
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": f1, "u_prev": u0, "dt_prev": dt}, sweeps)
