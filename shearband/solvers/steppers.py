"""Time steppers for ``M du/dt = F(u, t)``, registered by name.

A stepper is a small class that advances one step and estimates its local
error; step-size control lives in :mod:`shearband.controller`.  Everything
a stepper needs from earlier steps is in ``history`` (plain arrays and
floats), so a checkpoint that stores it continues a run exactly.

=================  =====  ========  ===============================================
name               order  implicit  scheme and error estimate
=================  =====  ========  ===============================================
backward_euler     1      yes       M(u1 - u0) = dt F(u1);  e = dt/2 (f1 - f0)
bdf2               2      yes       variable-step BDF2 (BE for the first step);
                                    e = 2/5 (u1 - u_pred), Hermite predictor
crank_nicolson     2      yes       M(u1 - u0) = dt/2 (F(u1) + F(u0)); e = 1/5 (u1 - u_pred)
forward_euler      1      no        u1 = u0 + dt f0;  e = dt/2 (f1 - f0)
rk23               3      no        Bogacki-Shampine 3(2), FSAL
scipy_bdf          1-5    yes       scipy's BDF, an integrator of its own (scipy_bdf.py)
=================  =====  ========  ===============================================

``f = F/M`` on the differential rows; the stress row of rigid loading is
algebraic (``M = 0``): implicit schemes solve it with the rest, explicit
schemes put the stress that carries ``q_b`` back after each stage.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..errors import StepFailed
from ..model.layer import LayerModel


@dataclass
class StepResult:
    """An attempted step: the new state, its error norm (accept if <= 1)."""

    u: np.ndarray
    error: float
    history: dict[str, Any]
    newton_iterations: int = 0


@dataclass
class Tolerances:
    rtol: float = 1e-4
    atol: float = 1e-8
    newton_tol: float = 1e-10
    max_newton: int = 12


STEPPERS: dict[str, type["Stepper"]] = {}


def register(cls: type["Stepper"]) -> type["Stepper"]:
    STEPPERS[cls.name] = cls
    return cls


def make_stepper(name: str, model: LayerModel, tol: Tolerances) -> "Stepper":
    """The one-step scheme registered as ``name``."""
    if name not in STEPPERS:
        raise KeyError(f"unknown stepper {name!r} (known: {', '.join(sorted(STEPPERS))})")
    return STEPPERS[name](model, tol)


class Stepper:
    """Base class: one step of ``M du/dt = F`` and its local error."""

    name: ClassVar[str] = ""
    order: ClassVar[int] = 1
    implicit: ClassVar[bool] = True
    #: largest ratio of consecutive steps the scheme tolerates
    max_step_ratio: ClassVar[float] = np.inf

    def __init__(self, model: LayerModel, tol: Tolerances):
        self.model = model
        self.tol = tol

    # -- shared pieces ------------------------------------------------------
    def f_of(self, big_f: np.ndarray) -> np.ndarray:
        """``F/M`` on the differential rows, 0 on the algebraic row."""
        m = self.model
        return np.where(m.differential, big_f / np.where(m.differential, m.mass, 1.0), 0.0)

    def start(self, t: float, u: np.ndarray) -> dict[str, Any]:
        """History at the initial state (the rate there)."""
        return {"F": self.model.rate(u, t)}

    def error_norm(self, e: np.ndarray, u0: np.ndarray, u1: np.ndarray) -> float:
        """Weighted RMS norm of a local error over the differential rows."""
        d = self.model.differential
        w = self.tol.atol + self.tol.rtol * np.maximum(np.abs(u0), np.abs(u1))
        return float(np.sqrt(np.mean((e[d] / w[d]) ** 2)))

    def newton(self, guess: np.ndarray, r: np.ndarray, h: float, t1: float) -> tuple[np.ndarray, np.ndarray, int]:
        """Solve ``M u - r - h F(u, t1) = 0``; return u, F(u) and the iteration count.

        Each iteration assembles the bordered Jacobian and solves it in O(N).
        Converged when every increment is below ``newton_tol (|u| + atol)``.
        """
        m = self.model
        u = guess.copy()
        last = np.inf
        for k in range(1, self.tol.max_newton + 1):
            big_f, jac = m.rate_and_jacobian(u, t1)
            g = m.mass * u - r - h * big_f
            if not np.all(np.isfinite(g)):
                raise StepFailed("non-finite residual in Newton iteration")
            delta = jac.shifted(m.mass, h).solve(-g)
            u = u + delta
            m.check(u)
            size = float(np.max(np.abs(delta) / (np.abs(u) + self.tol.atol)))
            if size <= self.tol.newton_tol:
                return u, (m.mass * u - r) / h, k
            if k >= 3 and size > last:
                raise StepFailed(f"Newton diverging (increment {size:.3g} after {k} iterations)")
            last = size
        raise StepFailed(f"Newton did not converge in {self.tol.max_newton} iterations")

    def guess(self, u0: np.ndarray, dt: float, history: dict[str, Any]) -> np.ndarray:
        """Newton's first iterate: extrapolation from the last two states, else ``u0``.

        Without history the iterate is ``u0`` itself, not the explicit Euler
        predictor ``u0 + dt f0``: beyond the explicit stability limit (the
        reason to step implicitly) that predictor is wild (e.g. a stress of
        -12 for s = 0.45 at 100x the limit) and Newton, started there,
        diverges although it converges from ``u0`` in a few iterations.
        """
        if "u_prev" in history:
            g = u0 + (dt / history["dt_prev"]) * (u0 - history["u_prev"])
            if np.all(np.isfinite(g)) and np.all(g[:-1] > 0.0):
                return g
        return u0.copy()

    def hermite_predictor(self, u0: np.ndarray, dt: float, history: dict[str, Any]) -> np.ndarray:
        """Quadratic through u_prev and u0 with slope f0 at u0, evaluated dt ahead."""
        h0 = history["dt_prev"]
        f0 = self.f_of(history["F"])
        a = (history["u_prev"] - u0 + f0 * h0) / h0**2
        return u0 + f0 * dt + a * dt * dt

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: dict[str, Any]) -> StepResult:
        raise NotImplementedError


@register
class BackwardEuler(Stepper):
    """``M (u1 - u0) = dt F(u1, t + dt)``; error ``dt/2 (f1 - f0)``."""

    name = "backward_euler"
    order = 1

    def attempt(self, t, u0, dt, history):
        m = self.model
        u1, f1, its = self.newton(self.guess(u0, dt, history), m.mass * u0, dt, t + dt)
        e = 0.5 * dt * (self.f_of(f1) - self.f_of(history["F"]))
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": f1, "u_prev": u0, "dt_prev": dt}, its)


@register
class BDF2(BackwardEuler):
    """Variable-step BDF2, ``omega = dt / dt_prev``::

        u1 - (1+omega)^2/(1+2 omega) u0 + omega^2/(1+2 omega) u_prev
            = dt (1+omega)/(1+2 omega) M^-1 F(u1)

    The first step (no ``u_prev``) is backward Euler.  Variable-step BDF2
    is zero-stable only for step ratios below ``1 + sqrt(2)``.
    """

    name = "bdf2"
    order = 2
    max_step_ratio = 2.4

    def attempt(self, t, u0, dt, history):
        if "u_prev" not in history:
            return super().attempt(t, u0, dt, history)
        m = self.model
        w = dt / history["dt_prev"]
        c0 = (1.0 + w) ** 2 / (1.0 + 2.0 * w)
        c1 = w * w / (1.0 + 2.0 * w)
        h = dt * (1.0 + w) / (1.0 + 2.0 * w)
        r = m.mass * (c0 * u0 - c1 * history["u_prev"])
        u1, f1, its = self.newton(self.guess(u0, dt, history), r, h, t + dt)
        e = 0.4 * (u1 - self.hermite_predictor(u0, dt, history))
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": f1, "u_prev": u0, "dt_prev": dt}, its)


@register
class CrankNicolson(Stepper):
    """The trapezoidal rule ``M (u1 - u0) = dt/2 (F(u1) + F(u0))``.

    A-stable but not L-stable: stiff components are not damped, so a sharp
    band edge can ring.  ``bdf2`` (L-stable) is the default for that reason.
    """

    name = "crank_nicolson"
    order = 2

    def attempt(self, t, u0, dt, history):
        m = self.model
        f0 = history["F"]
        r = m.mass * u0 + 0.5 * dt * f0
        u1, f1, its = self.newton(self.guess(u0, dt, history), r, 0.5 * dt, t + dt)
        if "u_prev" in history:
            e = 0.2 * (u1 - self.hermite_predictor(u0, dt, history))
        else:
            e = 0.5 * dt * (self.f_of(f1) - self.f_of(f0))
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": f1, "u_prev": u0, "dt_prev": dt}, its)


class _Explicit(Stepper):
    """Explicit schemes: the rigid stress row is re-solved after every stage."""

    implicit = False

    def consistent(self, u: np.ndarray, t: float) -> np.ndarray:
        """``u`` with the stress that solves the algebraic row at time ``t`` (rigid loading).

        The row is ``q_b + f_s(t) - <q(s, chi)> = 0``: with a forcing
        (manufactured solutions) the stress carries ``q_b + f_s``.
        """
        m = self.model
        if m.mode != "rigid":
            return u
        u = u.copy()
        target = m.q_b + (float(m.forcing(t)[1]) if m.forcing is not None else 0.0)
        u[-1] = m.carried_stress(u[:-1], u[-1], target)
        return u

    def start(self, t, u):
        return {"F": self.model.rate(self.consistent(u, t), t)}

    def stage(self, t: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.model.check(u)
        u = self.consistent(u, t)
        return u, self.f_of(self.model.rate(u, t))


@register
class ForwardEuler(_Explicit):
    """``u1 = u0 + dt f(u0)``; error ``dt/2 (f1 - f0)``.

    Stable for diffusion only while ``dt < c0 dy^2 / (2 ell^2 max|q|)``.
    """

    name = "forward_euler"
    order = 1

    def attempt(self, t, u0, dt, history):
        f0 = self.f_of(history["F"])
        u1, f1 = self.stage(t + dt, u0 + dt * f0)
        e = 0.5 * dt * (f1 - f0)
        big_f1 = f1 * self.model.mass
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": big_f1})


@register
class RK23(_Explicit):
    """Bogacki-Shampine 3(2) with first-same-as-last."""

    name = "rk23"
    order = 3

    def attempt(self, t, u0, dt, history):
        k1 = self.f_of(history["F"])
        _, k2 = self.stage(t + 0.5 * dt, u0 + 0.5 * dt * k1)
        _, k3 = self.stage(t + 0.75 * dt, u0 + 0.75 * dt * k2)
        u1, k4 = self.stage(t + dt, u0 + dt * (2.0 / 9.0 * k1 + 1.0 / 3.0 * k2 + 4.0 / 9.0 * k3))
        e = dt * (-5.0 / 72.0 * k1 + 1.0 / 12.0 * k2 + 1.0 / 9.0 * k3 - 1.0 / 8.0 * k4)
        return StepResult(u1, self.error_norm(e, u0, u1), {"F": k4 * self.model.mass})
