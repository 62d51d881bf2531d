"""Explicit schemes: forward Euler and Bogacki-Shampine RK23.

=================  =====  ===============================================
name               order  scheme and error estimate
=================  =====  ===============================================
forward_euler      1      u1 = u0 + dt f0;  e = dt/2 (f1 - f0)
rk23               3      Bogacki-Shampine 3(2), first same as last
=================  =====  ===============================================

The stress row of rigid loading is algebraic: after every stage the stress
that solves it is put back (:meth:`_Explicit.consistent`).
"""

from __future__ import annotations

import numpy as np

from .base import Stepper, StepResult
from .state import StepperHistory


class _Explicit(Stepper):
    """Explicit schemes: the rigid stress row is re-solved after every stage."""

    implicit = False

    def consistent(self, u: np.ndarray, t: float) -> np.ndarray:
        """``u`` with the stress that solves the algebraic row at time ``t`` (rigid loading).

        The row is ``q_b + f_s(t) - <q(s, chi)> = 0``: with a forcing
        (manufactured solutions) the stress carries ``q_b + f_s``.
        """
        m = self.model
        if m.differential[-1]:
            return u
        u = u.copy()
        u[-1] = m.stress_of_step(u[:-1], u[-1], u[-1], 1.0, t)
        return u

    def start(self, t: float, u: np.ndarray) -> StepperHistory:
        return StepperHistory(F=self.model.rate(self.consistent(u, t), t))

    def first_stage(self, history: StepperHistory) -> np.ndarray:
        """``f`` at the step's start: the rate the last step ended with (first same as last)."""
        assert history.F is not None, "an explicit scheme starts from the rate of the last step"
        return self.f_of(history.F)

    def stage(self, t: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.model.check(u)
        u = self.consistent(u, t)
        return u, self.f_of(self.model.rate(u, t))


class ForwardEuler(_Explicit):
    """``u1 = u0 + dt f(u0)``; error ``dt/2 (f1 - f0)``.

    Stable for diffusion only while ``dt < c0 dy^2 / (2 ell^2 max|q|)``.
    """

    name = "forward_euler"
    order = 1

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        f0 = self.first_stage(history)
        u1, f1 = self.stage(t + dt, u0 + dt * f0)
        e = 0.5 * dt * (f1 - f0)
        big_f1 = f1 * self.model.mass
        return StepResult(u1, self.error_norm(e, u0, u1), StepperHistory(F=big_f1))


class RK23(_Explicit):
    """Bogacki-Shampine 3(2) with first-same-as-last."""

    name = "rk23"
    order = 3

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        k1 = self.first_stage(history)
        _, k2 = self.stage(t + 0.5 * dt, u0 + 0.5 * dt * k1)
        _, k3 = self.stage(t + 0.75 * dt, u0 + 0.75 * dt * k2)
        u1, k4 = self.stage(t + dt, u0 + dt * (2.0 / 9.0 * k1 + 1.0 / 3.0 * k2 + 4.0 / 9.0 * k3))
        e = dt * (-5.0 / 72.0 * k1 + 1.0 / 12.0 * k2 + 1.0 / 9.0 * k3 - 1.0 / 8.0 * k4)
        return StepResult(u1, self.error_norm(e, u0, u1), StepperHistory(F=k4 * self.model.mass))
