"""The FiPy backend: the compactivity equation written with FiPy terms.

This is the reference implementation of the layer's time step, solved by
FiPy instead of the native Newton iteration.  The equation on ``0 <= y <= L`` with no-flux walls is::

    c0 dchi/dt = S(s, chi) + d/dy( D dchi/dy ),      D = ell^2 |q(s, chi)|

with the stress uniform across the layer:

    elastic:  ds/dt = mu (q_b - <q(s, chi)>)
    rigid:    <q(s, chi)> = q_b

Under an overburden (``docs/model.md``, "Overburden") ``q``, ``S`` and their
slopes are the model's in wall units, ``sqrt(P) q_loc(s/P, chi)`` and
``sqrt(P) S_loc(s/P, chi)``: the terms below take them from
:meth:`~shearband.model.layer.LayerModel.source_terms`, so FiPy solves the
same equations with nothing of its own to change.

In FiPy terms, one backward-Euler step of the chi equation reads::

    TransientTerm(coeff=c0 - h S_pos) == DiffusionTerm(coeff=D_face)
                                         + ImplicitSourceTerm(coeff=S_imp) + S_exp

* ``D_face`` (a FaceVariable) is ``ell^2`` times the arithmetic mean of the
  two neighbouring cells' ``|q|`` on interior faces and 0 on the walls (FiPy's
  default no-flux condition ignores it there anyway); a constant
  ``model.diffusivity`` replaces it when set.
* The source is linearized about the current sweep iterate ``chi_k``,
  ``S(chi) ~ S(chi_k) + S'(chi_k) (chi - chi_k)``, all of the slope
  implicit where that keeps the diagonal positive: the non-positive part as
  ``ImplicitSourceTerm(S_imp = min(S', 0))``, the positive part ``S_pos =
  min(max(S', 0), 0.9 c0/h)`` through the transient coefficient,
  ``TransientTerm(coeff = c0 - h S_pos)`` (FiPy's ``ImplicitSourceTerm``
  would treat a positive coefficient explicitly), and the rest in ``S_exp =
  S(chi_k) - S' chi_k + S_pos chi_old`` (plus the manufactured forcing).
  At a converged sweep the equation is the backward-Euler step of ``S(chi)``.

A step sweeps: set the coefficients from ``(chi_k, s_k)``, let FiPy build
and solve the linear system (``eq.sweep``), then put the stress back at the
new ``chi`` (the scalar backward-Euler stress equation, or the stress that
carries ``q_b``): ``u_(k+1) = G(u_k)``.  The sweeps stop when

* *tight*: FiPy's residual is below ``sweep_tol`` and the sweep changed
  every unknown by at most ``newton_tol`` relative; or
* *tolerance-relative* (as CVODE's nonlinear iteration; ``sweep_fraction >
  0``: the registry passes ``numerics.sweep_fraction``, 0.2 by default, to
  adaptive runs; fixed steps, with no error tolerance to tie it to, stop
  tight only): the change ``delta`` in the weighted RMS norm of the error test
  (weights ``atol + rtol |u|``, the stress included) times the contraction
  rate ``c`` is at most ``sweep_fraction``, i.e. the iteration error
  ``~ c delta`` is a fifth of the local-error tolerance.  ``c =
  delta_2 / delta_1`` at the second sweep, then ``max(0.3 c, delta_k /
  delta_(k-1))``; at the first sweep, the rate measured within the last
  ``RATE_AGE`` accepted steps (carried in the step history, so a resume
  continues exactly), scaled by ``h / h_then`` (the lagged coupling
  contracts ~ h), else 1 (so a second sweep measures it again).

A second sweep that changes ``u`` more than the first, or a later one that
more than doubles the change (unless the change is below ``NEGLIGIBLE`` x
the tolerance: rounding), fails the step (``StepFailed``, as
``max_sweeps`` does: the controller retries smaller).  The iterate is the
plain sweep ``G(u_k)``: with the tolerance-relative stop a step takes one
or two sweeps, and an acceleration of the iteration (Anderson's, tried)
saves nothing there.

Converged, the step solves the backward-Euler equations ``M (u1 - u0) =
dt F(u1, t + dt)`` of the native
:class:`~shearband.solvers.implicit.BackwardEuler` (to a few ``newton_tol``
tight, to a fraction of the error tolerance otherwise) with its error
estimate ``dt/2 (f1 - f0)`` and history, so the two backends are
interchangeable under :class:`~shearband.solvers.controller.Controller`.
The FiPy steppers are the native schemes with the implicit solve
(:meth:`~shearband.solvers.implicit.BackwardEuler.solve`) done by sweeps:
the variable-step BDF2 step is one backward-Euler solve of size ``h`` from
BDF2's "old" value ``r``, so :class:`FipyBDF2` runs the same sweeps with
``chi.old = r_chi``, FiPy's ``dt = h`` and the stress row solved from
``r_s``, with the error estimate and history of the native
:class:`~shearband.solvers.implicit.BDF2` (backward Euler for the first step).

FiPy is imported only here, so a run with the native backend never loads it.
The linear solver is the SciPy suite's sparse LU (no PETSc, Trilinos or
pysparse needed).
"""

from __future__ import annotations

from typing import Any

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
from .base import Tolerances
from .implicit import BDF2, BackwardEuler
from .settings import Sweeps
from .state import StepperHistory

#: Relative tolerance (on ||b||) of FiPy's LU solve with iterative refinement:
#: far below any sweep tolerance, so the linear solve never limits agreement.
LINEAR_TOLERANCE = 1e-13
#: Largest implicit positive source slope, as a fraction of the diagonal ``c0/h``.
POSITIVE_SLOPE = 0.9
#: CVODE's CRDOWN: the contraction-rate estimate falls by at most this factor per sweep.
RATE_DOWN = 0.3
#: Steps after which a carried contraction rate is measured again (a second sweep).
RATE_AGE = 5
#: Changes below this (weighted RMS, x the error tolerance) never count as not contracting (rounding).
NEGLIGIBLE = 1e-3


#: The sweeps of a stepper built directly: the defaults with the tight stop only.
TIGHT = Sweeps().tight()


class FipyStepper(BackwardEuler):
    """Backward Euler with FiPy: ``eq.sweep`` on chi, the stress solved between sweeps.

    Parameters
    ----------
    model : LayerModel
        The layer (parameters, grid, loading, switches, forcing).
    tol : Tolerances
        ``newton_tol`` bounds the change of ``u`` in the tight stop, as it
        bounds the native Newton increment; ``rtol``, ``atol`` weight the
        error estimate and the tolerance-relative stop.
    sweeps : Sweeps
        ``max_sweeps``: sweeps allowed per step before it fails (the
        controller retries smaller); ``sweep_tol``: bound on the sweep
        residual of the tight stop (FiPy's ``L chi_k - b`` before the solve,
        scaled by ``h / (c0 V)`` to a defect in chi, relative to ``|chi_k| +
        atol``, max norm); ``sweep_fraction``: the tolerance-relative stop
        (estimated iteration error at most this fraction of the error
        tolerance, weighted RMS; 0: the tight stop only).  Built directly,
        :data:`TIGHT`; the registry passes the case's sweeps for adaptive
        runs, tight ones for fixed steps (no error tolerance to tie them to).
    """

    name = "backward_euler"  # FiPy's TransientTerm is implicit Euler
    order = 1
    implicit = True

    def __init__(self, model: LayerModel, tol: Tolerances, *, sweeps: Sweeps = TIGHT):
        super().__init__(model, tol)
        self.max_sweeps = int(sweeps.max_sweeps)
        self.sweep_tol = float(sweeps.sweep_tol)
        self.sweep_fraction = float(sweeps.sweep_fraction)
        self.sweeps = 0  # total sweeps over the run (for timing)
        self.attempts = 0  # total calls of _solve

        self.mesh = Grid1D(nx=model.grid.cells, dx=model.grid.dy)
        self.chi = CellVariable(mesh=self.mesh, name="chi", value=1.0, hasOld=True)
        self.d_face = FaceVariable(mesh=self.mesh, name="D_face", value=0.0)
        self.c_t = CellVariable(mesh=self.mesh, name="c_t", value=model.c0)
        self.s_imp = CellVariable(mesh=self.mesh, name="S_imp", value=0.0)
        self.s_exp = CellVariable(mesh=self.mesh, name="S_exp", value=0.0)

        self.equation = (
            TransientTerm(coeff=self.c_t, var=self.chi)
            == DiffusionTerm(coeff=self.d_face, var=self.chi)
            + ImplicitSourceTerm(coeff=self.s_imp, var=self.chi)
            + self.s_exp
        )
        self.solver = LinearLUSolver(tolerance=LINEAR_TOLERANCE, criterion="RHS", iterations=10)

        self._cell_volumes = np.asarray(self.mesh.cellVolumes)
        self._h = 1.0  # FiPy's dt of the current sweeps
        self._chi_old = np.ones(model.grid.cells)

    # -- coefficients of the FiPy equation ----------------------------------
    def _update_coefficients(self, chi_k: np.ndarray, s_k: float, f_chi: np.ndarray | None) -> None:
        """Set ``D_face``, ``c_t``, ``S_imp`` and ``S_exp`` from the sweep iterate ``(chi_k, s_k)``."""
        m = self.model
        src = m.source_terms(s_k, chi_k)
        s_imp = np.minimum(src.d_chi, 0.0)
        s_pos = np.clip(src.d_chi, 0.0, POSITIVE_SLOPE * m.c0 / self._h)
        s_exp = src.value - (s_imp + s_pos) * chi_k + s_pos * self._chi_old
        if f_chi is not None:
            s_exp = s_exp + f_chi

        d_face = np.zeros(chi_k.size + 1)  # faces 0..N; 0 and N are the walls
        d_face[1:-1] = m.face_diffusivity(np.abs(src.local.q))

        self.c_t.setValue(m.c0 - self._h * s_pos)
        self.s_imp.setValue(s_imp)
        self.s_exp.setValue(s_exp)
        self.d_face.setValue(d_face)

    def _sweep_residual(self, var: Any, matrix: Any, rhs: Any) -> float:  # (FiPy's objects: untyped)
        """FiPy's residual ``L x - b`` (before the solve) as a relative defect in chi.

        Row i of the system is ``V_i [c0 (x_i - x_old,i)/h - S_i - div_i]``
        (up to sign, with the coefficients at ``x``; ``h`` is FiPy's ``dt``:
        the step, or BDF2's ``h``), so ``h / (c0 V_i)`` times it is the
        implicit step's defect of ``chi_i``; it is measured relative to
        ``|x_i| + atol``.
        """
        x = np.asarray(var).ravel()
        r = np.asarray(matrix * x - rhs).ravel()
        defect = np.abs(r) * self._h / (self.model.c0 * self._cell_volumes)
        return float(np.max(defect / (np.abs(x) + self.tol.atol)))

    # -- the sweeps ------------------------------------------------------------
    @staticmethod
    def _first_rate(carried: np.ndarray | None, h: float) -> float:
        """The contraction rate assumed at the first sweep: the carried one scaled by ``h``, else 1."""
        if carried is None or carried[2] >= RATE_AGE:
            return 1.0
        rate, h_then, _ = carried
        return min(1.0, float(rate) * h / float(h_then))

    def _solve(
        self, chi_old: np.ndarray, s_old: float, h: float, t1: float, guess: np.ndarray, carried: np.ndarray | None
    ) -> tuple[np.ndarray, int, np.ndarray | None]:
        """Solve ``M (u - u_old) = h F(u, t1)`` by sweeps from ``guess``.

        Returns u, the sweep count and the contraction rate to carry to the
        next step, ``[rate, h, steps since measured]`` (it travels in the
        step's history, so a resumed run stops its sweeps as the original did).

        ``u_old = (chi_old, s_old)`` is ``u0`` for backward Euler and BDF2's
        combination ``r`` of ``u0`` and ``u_prev``.  Sweep k sets the
        coefficients at ``(chi_k, s_k)`` (so the residual FiPy reports
        before its solve is the nonlinear residual of ``chi_k``), solves for
        ``chi_{k+1}``, then puts the stress ``s_{k+1}`` at ``chi_{k+1}``:
        ``G(u_k)``, the next iterate.  Stops as the module docstring says; returns ``G(u_k)``.  ``carried``
        is the rate from the history (None: none measured yet).
        """
        m = self.model
        f_chi = None
        if m.forcing is not None:
            f_chi = np.asarray(m.forcing(t1)[0], dtype=float)

        self.chi.setValue(chi_old)
        self.chi.updateOld()  # TransientTerm uses chi.old
        self._chi_old = np.array(chi_old, dtype=float)
        self._h = h
        self.attempts += 1
        carry = None if carried is None else np.array([carried[0], carried[1], carried[2] + 1.0])
        u_k = guess.copy()
        rate, delta_prev = self._first_rate(carried, h), np.inf
        for sweep in range(1, self.max_sweeps + 1):
            chi_k, s_k = u_k[:-1], float(u_k[-1])
            self.chi.setValue(chi_k)
            self._update_coefficients(chi_k, s_k, f_chi)
            residual = self.equation.sweep(var=self.chi, dt=h, solver=self.solver, residualFn=self._sweep_residual)
            self.sweeps += 1
            chi_new = np.array(self.chi.value, dtype=float)
            m.check(np.append(chi_new, s_k))
            g = np.append(chi_new, m.stress_of_step(chi_new, s_old, s_k, h, t1))
            m.check(g)
            change = float(np.max(np.abs(g - u_k) / (np.abs(g) + self.tol.atol)))
            f = (g - u_k) / (self.tol.atol + self.tol.rtol * np.abs(g))
            delta = float(np.sqrt(np.mean(f * f)))
            if sweep > 1:
                ratio = delta / delta_prev if delta_prev > 0.0 else 0.0
                rate = ratio if sweep == 2 else max(RATE_DOWN * rate, ratio)
                carry = np.array([rate, h, 0.0])
                if delta > NEGLIGIBLE and ratio >= (1.0 if sweep == 2 else 2.0):
                    raise StepFailed(
                        f"FiPy sweeps did not converge: not contracting at sweep {sweep} "
                        f"(change {delta:.3g} after {delta_prev:.3g})"
                    )
            if residual <= self.sweep_tol and change <= self.tol.newton_tol:
                return g, sweep, carry
            if self.sweep_fraction > 0.0 and delta * min(1.0, rate) <= self.sweep_fraction:
                return g, sweep, carry
            delta_prev = delta
            u_k = g
        raise StepFailed(
            f"FiPy sweeps did not converge in {self.max_sweeps} sweeps (residual {residual:.3g}, change {change:.3g})"
        )

    # -- one step ------------------------------------------------------------
    def solve(
        self, u_old: np.ndarray, h: float, t1: float, guess: np.ndarray, history: StepperHistory
    ) -> tuple[np.ndarray, np.ndarray, int, StepperHistory]:
        """The implicit solve of the native scheme by sweeps (:meth:`_solve`); the sweep count as
        iterations, the carried contraction rate into the history."""
        chi_old, s_old = self.model.split(u_old)
        u1, sweeps, carry = self._solve(chi_old, s_old, h, t1, guess, history.sweep_rate)
        return u1, self.model.rate(u1, t1), sweeps, StepperHistory(sweep_rate=carry)


class FipyBDF2(FipyStepper, BDF2):
    """Variable-step BDF2 with FiPy: backward-Euler sweeps of size ``h`` from BDF2's ``r``.

    With ``w = dt / dt_prev`` the step solves ``M (u1 - r) = h F(u1, t + dt)``,
    ``r = (1+w)^2/(1+2w) u0 - w^2/(1+2w) u_prev``, ``h = dt (1+w)/(1+2w)``:
    the native :class:`~shearband.solvers.implicit.BDF2` with its solve by
    sweeps; the first step (no ``u_prev``) is backward Euler.  Error ``2/5
    (u1 - u_pred)`` with the Hermite predictor.  Parameters as :class:`FipyStepper`.
    """

    name = "bdf2"
    order = 2
