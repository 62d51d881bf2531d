"""Rosenbrock (linearly implicit) schemes: RODAS4P (order 4, six stages) and ROS34PW2 (order 3, four).

Both are stiffly accurate and L-stable; RODAS4P is described first, then
ROS34PW2, the cheaper step for loose tolerances (:class:`Ros34PW2`).

A Rosenbrock step needs no Newton iteration: every stage is one linear solve
with the same matrix ``E = M/(gamma h) - J`` (``J = dF/du`` at the start
of the step), so a step costs one Jacobian, one O(N) factorization of the
bordered matrix (:meth:`~shearband.model.bordered.BorderedMatrix.factor`) and six solves and rate
evaluations.  In the form of Hairer & Wanner (*Solving ODEs II*, IV.7,
with a mass matrix, the form of their code RODAS), with ``U_1 = u0``::

    E k_i = F(t + c_i h, U_i) + M sum_{j<i} (C_ij / h) k_j + h d_i dF/dt,    i = 1..6
    U_i   = u0 + sum_{j<i} a_ij k_j   (i = 2..5),     U_6 = U_5 + k_5,     u1 = U_6 + k_6

``U_5`` and ``U_6`` sit at ``t + h``; ``U_6`` is the order-3 embedded
solution and ``u1`` the order-4 one.  The scheme is stiffly accurate
(``u1`` is the last stage), hence L-stable and fit for the index-1 system
of rigid loading, whose algebraic stress row (``M = 0``) is solved with the
stages; the stress of ``u1`` is then put back on the constraint
``<q(s, chi)> = q_b`` (linear stages meet it only to the local error).
The local error estimate is ``k_6 = u1 - U_6``: the step advances
with the order-4 solution, so the step-size exponent is ``1/4``
(``estimate_order`` 3), and the controller adds Gustafsson's predictive
limit (``predictive_control``).

Coefficients: RODAS4P (Steinebach 1995), the RODAS form with the order
conditions of the Prothero-Robinson model added, which keeps order 4 on
stiff semi-discretized PDEs.  ``dF/dt`` comes only from a manufactured
forcing (the layer itself is autonomous): a central difference of it.

The Jacobian is evaluated afresh at every step (kept only for the retries
of a rejected step, from the same state), so a step depends on
``(t, u0, dt)`` alone: the stepper keeps no history (the controller keeps
its last accepted step and error), and a resumed run is exact.

ROS34PW2 (Rang & Angermann 2005) is the same kind of step with four stages:
order 3 with an embedded order-2 solution, stiffly accurate and L-stable,
order 3 also for index-1 DAEs (the rigid stress row), and a W-method (its
order holds with an inexact Jacobian).  A step costs one Jacobian and three
further rate evaluations instead of five; its stage coefficients are small
(|a_ij| <= 2.3 against 16 in RODAS4P), so the stages stray less far from
the solution, where chi <= 0 would fail the step.  Its coefficients are
given in the original form ``(alpha, Gamma, b, b_hat)`` and transformed once
(:func:`transformed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import StepFailed
from ..model.bordered import BorderedMatrix
from .base import Stepper, StepResult
from .state import StepperHistory

#: RODAS4P in the transformed variables: gamma, the a_ij and C_ij (row i = stage i+1),
#: the stage times c_i and the time-derivative weights d_i.
GAMMA = 0.25
A = (
    (),
    (3.0,),
    (1.831036793486759, 0.4955183967433795),
    (2.304376582692669, -0.05249275245743001, -1.176798761832782),
    (-7.170454962423024, -4.741636671481785, -16.31002631330971, -1.062004044111401),
)
C = (
    (),
    (-12.0,),
    (-8.791795173947035, -2.207865586973518),
    (10.81793056857153, 6.780270611428266, 19.53485944642410),
    (34.19095006749676, 15.49671153725963, 54.74760875964130, 14.16005392148534),
    (34.62605830930532, 15.30084976114473, 56.99955578662667, 18.40807009793095, -5.714285714285717),
)
TIMES = (0.0, 0.75, 0.21, 0.63, 1.0, 1.0)
D = (0.25, -0.5, -0.023504, -0.0362, 0.0, 0.0)


class _Rosenbrock(Stepper):
    """What the Rosenbrock steppers share: the cached start, dF/dt, the stage checks."""

    predictive_control = True

    def start(self, t: float, u: np.ndarray) -> StepperHistory:
        return StepperHistory()

    def _rate_and_jacobian(self, u0: np.ndarray, t: float) -> tuple[np.ndarray, BorderedMatrix]:
        """``F`` and ``J`` at the step's start, kept for the retries of a rejected step.

        A retry starts from the same ``(t, u0)``, so the cached pair is what a
        new evaluation would give: results (and resumed runs) do not change.
        """
        cached = getattr(self, "_start", None)
        if cached is not None and cached[0] == t and np.array_equal(cached[1], u0):
            return cached[2], cached[3]
        f0, jac = self.model.rate_and_jacobian(u0, t)
        self._start = (t, u0.copy(), f0, jac)
        return f0, jac

    def _time_derivative(self, t: float, h: float) -> np.ndarray | None:
        """``dF/dt`` at fixed u: only a forcing depends on t (central difference)."""
        forcing = self.model.forcing
        if forcing is None:
            return None
        delta = 6e-6 * max(1.0, abs(t), h)
        hi, lo = forcing(t + delta), forcing(t - delta)
        return np.append(hi[0] - lo[0], hi[1] - lo[1]) / (2.0 * delta)

    def _stage_state(self, u: np.ndarray) -> None:
        if not np.all(np.isfinite(u)):
            raise StepFailed("non-finite stage values")
        if np.any(u[:-1] <= 0.0):
            raise StepFailed("stage left chi > 0")

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        try:
            return self._attempt(t, u0, dt)
        except (FloatingPointError, ArithmeticError) as err:  # a wild stage under np.seterr(raise)
            raise StepFailed(f"floating-point error in a stage ({err})") from None

    def _attempt(self, t: float, u0: np.ndarray, dt: float) -> StepResult:
        raise NotImplementedError

    def _on_constraint(self, u1: np.ndarray, t1: float) -> np.ndarray:
        """Rigid loading: the stress of ``u1`` that carries q_b at its chi (the stages meet it to the local error)."""
        m = self.model
        if not m.differential[-1]:
            u1[-1] = m.stress_of_step(u1[:-1], u1[-1], u1[-1], 1.0, t1)
        return u1


class Rodas4P(_Rosenbrock):
    """RODAS4P: Rosenbrock, order 4 (embedded 3), stiffly accurate, one factorization per step."""

    name = "rodas4p"
    order = 4
    #: order of the local error estimate's leading term is dt^(estimate_order + 1)
    estimate_order = 3

    def _attempt(self, t: float, u0: np.ndarray, dt: float) -> StepResult:
        m = self.model
        h = dt
        f0, jac = self._rate_and_jacobian(u0, t)
        if not np.all(np.isfinite(f0)):
            raise StepFailed("non-finite rate")
        gh = GAMMA * h
        lu = jac.shifted(m.mass, gh).factor()  # gamma h E
        ft = self._time_derivative(t, h)
        k: list[np.ndarray] = []
        u_stage = u0
        for i in range(6):
            if i == 0:
                big_f = f0
            else:
                if i < 5:
                    u_stage = u0 + sum(a * kj for a, kj in zip(A[i], k))
                else:  # U_6 = U_5 + k_5: the embedded solution
                    u_stage = u_stage + k[4]
                self._stage_state(u_stage)
                big_f = m.rate(u_stage, t + TIMES[i] * h)
            rhs = big_f.copy()
            if i:
                rhs += m.mass * sum((c / h) * kj for c, kj in zip(C[i], k))
            if ft is not None and D[i] != 0.0:
                rhs += (h * D[i]) * ft
            k.append(lu.solve(gh * rhs))
        u1 = self._on_constraint(u_stage + k[5], t + h)
        return StepResult(u1, self.error_norm(k[5], u0, u1), StepperHistory(), 1)


@dataclass(frozen=True)
class Tableau:
    """A Rosenbrock method in the transformed variables of Hairer & Wanner (IV.7).

    ``a`` and ``c`` (strictly lower, row i = stage i), the step weights ``m``
    and the error weights ``e = m - m_hat``, ``gamma``, the stage times
    ``alpha_i`` and the time-derivative weights ``gamma_i``.
    """

    gamma: float
    a: np.ndarray
    c: np.ndarray
    m: np.ndarray
    e: np.ndarray
    alpha: np.ndarray
    gamma_i: np.ndarray


def transformed(alpha: np.ndarray, big_gamma: np.ndarray, b: np.ndarray, b_hat: np.ndarray) -> Tableau:
    """The transformed tableau of ``(alpha_ij, gamma_ij, b, b_hat)`` (``big_gamma`` with its diagonal)::

    a = alpha Gamma^-1,  C = diag(1/gamma) - Gamma^-1,  m = b Gamma^-1,  m_hat = b_hat Gamma^-1
    """
    inv = np.linalg.inv(big_gamma)
    gamma = float(big_gamma[0, 0])
    return Tableau(
        gamma,
        alpha @ inv,
        np.tril(np.eye(len(b)) / gamma - inv, -1),
        b @ inv,
        (b - b_hat) @ inv,
        alpha.sum(axis=1),
        big_gamma.sum(axis=1),
    )


_G = 0.435866521508459
#: ROS34PW2 (Rang & Angermann 2005, Table 2.5): alpha_ij, gamma_ij (diagonal gamma), b, b_hat.
ROS34PW2_ALPHA = np.array(
    [
        [0.0, 0.0, 0.0, 0.0],
        [0.87173304301691801, 0.0, 0.0, 0.0],
        [0.84457060015369423, -0.11299064236484185, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ]
)
ROS34PW2_GAMMA = np.array(
    [
        [_G, 0.0, 0.0, 0.0],
        [-0.87173304301691801, _G, 0.0, 0.0],
        [-0.90338057013044082, 0.054180672388095326, _G, 0.0],
        [0.24212380706095346, -1.2232505839045147, 0.54526025533510214, _G],
    ]
)
ROS34PW2_B = np.array([0.24212380706095346, -1.2232505839045147, 1.5452602553351020, _G])
ROS34PW2_B_HAT = np.array([0.37810903145819369, -0.096042292212423178, 0.5, 0.2179332607542295])


class Ros34PW2(_Rosenbrock):
    """ROS34PW2: Rosenbrock-W, order 3 (embedded 2), stiffly accurate, four stages per step."""

    name = "ros34pw2"
    order = 3
    estimate_order = 2
    tableau = transformed(ROS34PW2_ALPHA, ROS34PW2_GAMMA, ROS34PW2_B, ROS34PW2_B_HAT)

    def _attempt(self, t: float, u0: np.ndarray, dt: float) -> StepResult:
        """``(M/(gamma h) - J) k_i = F(t + alpha_i h, u0 + sum a_ij k_j) + M sum (C_ij/h) k_j + h gamma_i dF/dt``,
        ``u1 = u0 + sum m_i k_i``, error ``sum e_i k_i``."""
        m, tab = self.model, self.tableau
        h = dt
        f0, jac = self._rate_and_jacobian(u0, t)
        if not np.all(np.isfinite(f0)):
            raise StepFailed("non-finite rate")
        gh = tab.gamma * h
        lu = jac.shifted(m.mass, gh).factor()  # gamma h E
        ft = self._time_derivative(t, h)
        k: list[np.ndarray] = []
        for i in range(tab.m.size):
            if i == 0:
                big_f = f0
            else:
                u_stage = u0 + sum(a * kj for a, kj in zip(tab.a[i, :i], k))
                self._stage_state(u_stage)
                big_f = m.rate(u_stage, t + tab.alpha[i] * h)
            rhs = big_f.copy()
            if i:
                rhs += m.mass * sum((c / h) * kj for c, kj in zip(tab.c[i, :i], k))
            if ft is not None:
                rhs += (h * tab.gamma_i[i]) * ft
            k.append(lu.solve(gh * rhs))
        stages = np.array(k)
        u1 = u0 + tab.m @ stages
        error = tab.e @ stages
        u1 = self._on_constraint(u1, t + h)
        return StepResult(u1, self.error_norm(error, u0, u1), StepperHistory(), 1)
