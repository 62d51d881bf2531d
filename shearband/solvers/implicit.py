"""Implicit one-step schemes: backward Euler, BDF2, Crank-Nicolson.

Each step solves ``M u1 - r - h F(u1, t1) = 0`` by Newton's method on the
bordered Jacobian (:meth:`~shearband.solvers.base.Stepper.newton`).

=================  =====  ===============================================
name               order  scheme and error estimate
=================  =====  ===============================================
backward_euler     1      M(u1 - u0) = dt F(u1);  e = dt/2 (f1 - f0)
bdf2               2      variable-step BDF2 (BE for the first step);
                          e = 2/5 (u1 - u_pred), Hermite predictor
crank_nicolson     2      M(u1 - u0) = dt/2 (F(u1) + F(u0)); e = 1/5 (u1 - u_pred)
=================  =====  ===============================================
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .base import Stepper, StepResult
from .state import StepperHistory


def bdf2_coefficients(dt: float, dt_prev: float) -> tuple[float, float, float]:
    """``(c0, c1, h)`` of the variable-step BDF2 step ``u1 - c0 u0 + c1 u_prev = h f(u1)``.

    With ``omega = dt / dt_prev``: ``c0 = (1+omega)^2/(1+2 omega)``,
    ``c1 = omega^2/(1+2 omega)``, ``h = dt (1+omega)/(1+2 omega)``.
    """
    w = dt / dt_prev
    return (1.0 + w) ** 2 / (1.0 + 2.0 * w), w * w / (1.0 + 2.0 * w), dt * (1.0 + w) / (1.0 + 2.0 * w)


class BackwardEuler(Stepper):
    """``M (u1 - u0) = dt F(u1, t + dt)``; error ``dt/2 (f1 - f0)``.

    The implicit equation is solved by :meth:`solve` (Newton here; FiPy's
    sweeps in :class:`~shearband.solvers.fipy.FipyStepper`), so a backend
    that solves it otherwise inherits the scheme, its error estimate and its
    history unchanged (plus what its solve keeps, :meth:`solve`).
    """

    name = "backward_euler"
    order = 1

    def solve(
        self, u_old: np.ndarray, h: float, t1: float, guess: np.ndarray, history: StepperHistory
    ) -> tuple[np.ndarray, np.ndarray, int, StepperHistory]:
        """Solve ``M (u - u_old) = h F(u, t1)`` from ``guess``.

        Returns ``u``, ``F(u, t1)``, the iterations and what the solve keeps in the
        history (Newton: nothing; the scheme adds ``F``, ``u_prev`` and ``dt_prev``).
        """
        u1, f1, its = self.newton(guess, self.model.mass * u_old, h, t1)
        return u1, f1, its, StepperHistory()

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        assert history.F is not None, "an implicit step's error estimate needs the rate at its start"
        u1, f1, its, solved = self.solve(u0, dt, t + dt, self.guess(u0, dt, history), history)
        e = 0.5 * dt * (self.f_of(f1) - self.f_of(history.F))
        return StepResult(u1, self.error_norm(e, u0, u1), replace(solved, F=f1, u_prev=u0, dt_prev=dt), its)


class BDF2(BackwardEuler):
    """Variable-step BDF2, ``omega = dt / dt_prev``::

        u1 - (1+omega)^2/(1+2 omega) u0 + omega^2/(1+2 omega) u_prev
            = dt (1+omega)/(1+2 omega) M^-1 F(u1)

    i.e. one backward-Euler solve of size ``h`` from ``r = c0 u0 - c1 u_prev``
    (:func:`bdf2_coefficients`).  The first step (no ``u_prev``) is backward
    Euler.  Variable-step BDF2 is zero-stable only for step ratios below
    ``1 + sqrt(2)``.
    """

    name = "bdf2"
    order = 2
    max_step_ratio = 2.4

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        if history.u_prev is None or history.dt_prev is None:
            return super().attempt(t, u0, dt, history)
        c0, c1, h = bdf2_coefficients(dt, history.dt_prev)
        u1, f1, its, solved = self.solve(c0 * u0 - c1 * history.u_prev, h, t + dt, self.guess(u0, dt, history), history)
        e = 0.4 * (u1 - self.hermite_predictor(u0, dt, history))
        return StepResult(u1, self.error_norm(e, u0, u1), replace(solved, F=f1, u_prev=u0, dt_prev=dt), its)


class CrankNicolson(Stepper):
    """The trapezoidal rule ``M (u1 - u0) = dt/2 (F(u1) + F(u0))``.

    A-stable but not L-stable: stiff components are not damped, so a sharp
    band edge can ring: the L-stable ``bdf2`` and ``rodas4p`` damp them.
    """

    name = "crank_nicolson"
    order = 2

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        assert history.F is not None, "the trapezoidal rule needs the rate at the step's start"
        m = self.model
        f0 = history.F
        r = m.mass * u0 + 0.5 * dt * f0
        u1, f1, its = self.newton(self.guess(u0, dt, history), r, 0.5 * dt, t + dt)
        if history.u_prev is not None:
            e = 0.2 * (u1 - self.hermite_predictor(u0, dt, history))
        else:
            e = 0.5 * dt * (self.f_of(f1) - self.f_of(f0))
        return StepResult(u1, self.error_norm(e, u0, u1), StepperHistory(F=f1, u_prev=u0, dt_prev=dt), its)
