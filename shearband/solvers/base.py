"""The one-step scheme: what every stepper of ``M du/dt = F(u, t)`` shares.

A stepper is a small class that attempts one step and estimates its local
error; step-size control lives in :mod:`shearband.solvers.controller`, and
the schemes are listed by name in :mod:`shearband.solvers.registry`.
Everything a stepper needs from earlier steps is in the
:class:`~shearband.solvers.state.StepperHistory` its last attempt returned
(plain arrays and floats), so a checkpoint that stores it continues a run
exactly.

``f = F/M`` on the differential rows; the stress row of rigid loading is
algebraic (``M = 0``): implicit schemes solve it with the rest, explicit
schemes put the stress that carries ``q_b`` back after each stage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import StepFailed
from ..model.layer import LayerModel
from .settings import Tolerances
from .state import StepperHistory

__all__ = ["StepResult", "Stepper", "Tolerances"]


@dataclass
class StepResult:
    """An attempted step: the new state, its error norm (accept if <= 1)."""

    u: np.ndarray
    error: float
    history: StepperHistory
    newton_iterations: int = 0


class Stepper:
    """Base class: one step of ``M du/dt = F`` and its local error."""

    name: ClassVar[str] = ""
    order: ClassVar[int] = 1
    implicit: ClassVar[bool] = True
    #: largest ratio of consecutive steps the scheme tolerates
    max_step_ratio: ClassVar[float] = np.inf
    #: the error estimate is O(dt^(estimate_order + 1)); None: ``order``
    estimate_order: ClassVar[int | None] = None
    #: whether the controller adds Gustafsson's predictive step limit
    #: (:meth:`~shearband.solvers.controller.Controller.predictive_step`)
    predictive_control: ClassVar[bool] = False

    def __init__(self, model: LayerModel, tol: Tolerances):
        self.model = model
        self.tol = tol

    # -- shared pieces ------------------------------------------------------
    def f_of(self, big_f: np.ndarray) -> np.ndarray:
        """``F/M`` on the differential rows, 0 on the algebraic row."""
        m = self.model
        return np.where(m.differential, big_f / np.where(m.differential, m.mass, 1.0), 0.0)

    def start(self, t: float, u: np.ndarray) -> StepperHistory:
        """History at the initial state (the rate there)."""
        return StepperHistory(F=self.model.rate(u, t))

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

    def guess(self, u0: np.ndarray, dt: float, history: StepperHistory) -> np.ndarray:
        """Newton's first iterate: extrapolation from the last two states, else ``u0``.

        Without history the iterate is ``u0`` itself, not the explicit Euler
        predictor ``u0 + dt f0``: beyond the explicit stability limit (the
        reason to step implicitly) that predictor is wild (e.g. a stress of
        -12 for s = 0.45 at 100x the limit) and Newton, started there,
        diverges although it converges from ``u0`` in a few iterations.
        """
        if history.u_prev is not None and history.dt_prev is not None:
            g = u0 + (dt / history.dt_prev) * (u0 - history.u_prev)
            if np.all(np.isfinite(g)) and np.all(g[:-1] > 0.0):
                return g
        return u0.copy()

    def hermite_predictor(self, u0: np.ndarray, dt: float, history: StepperHistory) -> np.ndarray:
        """Quadratic through u_prev and u0 with slope f0 at u0, evaluated dt ahead."""
        assert history.F is not None and history.u_prev is not None and history.dt_prev is not None
        h0 = history.dt_prev
        f0 = self.f_of(history.F)
        a = (history.u_prev - u0 + f0 * h0) / h0**2
        return u0 + f0 * dt + a * dt * dt

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        """One step of ``dt`` from ``(t, u0)``, given the history of the last accepted step."""
        raise NotImplementedError
