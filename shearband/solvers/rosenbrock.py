"""Rosenbrock (linearly implicit) schemes: one loop, each scheme its tableau.

In the transformed variables of Hairer & Wanner (*Solving ODEs II*, IV.7,
with a mass matrix, the form of their code RODAS), a step of ``s`` stages is::

    (M/(gamma h) - J) k_i = F(t + alpha_i h, u0 + sum_{j<i} a_ij k_j) + M sum_{j<i} (C_ij / h) k_j
                            + h gamma_i dF/dt,                                        i = 1..s
    u1 = u0 + sum_i m_i k_i,      local error  sum_i e_i k_i

with ``J = dF/du`` at the start: one Jacobian, one O(N) factorization of
the bordered matrix and ``s`` solves per step, no Newton iteration.  Both
schemes are stiffly accurate (``u1`` is the last stage), hence L-stable and
fit for the index-1 system of rigid loading, whose algebraic stress row
(``M = 0``) is solved with the stages; the stress of ``u1`` is then put back
on the constraint ``<q(s, chi)> = q_b``.  The controller adds Gustafsson's
predictive limit.  ``dF/dt`` comes only from a manufactured forcing (the
layer is autonomous): a central difference of it.

The Jacobian is evaluated afresh at every step (kept only for the retries
of a rejected step, from the same state), so a step depends on
``(t, u0, dt)`` alone and a resumed run is exact.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import StepFailed
from ..model.bordered import BorderedMatrix
from .base import Stepper, StepResult
from .state import StepperHistory


@dataclass(frozen=True)
class Tableau:
    """A Rosenbrock method in the transformed variables, its order and its source.

    ``a`` and ``c`` strictly lower (row i = stage i), the step weights ``m``,
    the error weights ``e = m - m_hat``, ``gamma``, the stage times
    ``alpha`` and the time-derivative weights ``gamma_i``; the local error is
    ``O(h^(estimate_order + 1))``.
    """

    gamma: float
    a: np.ndarray
    c: np.ndarray
    m: np.ndarray
    e: np.ndarray
    alpha: np.ndarray
    gamma_i: np.ndarray
    order: int
    estimate_order: int
    citation: str


def transformed(
    alpha: np.ndarray,
    big_gamma: np.ndarray,
    b: np.ndarray,
    b_hat: np.ndarray,
    order: int,
    estimate_order: int,
    citation: str,
) -> Tableau:
    """The tableau of ``(alpha_ij, gamma_ij, b, b_hat)`` (``big_gamma`` with its diagonal)::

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
        order,
        estimate_order,
        citation,
    )


def _strictly_lower(rows: tuple[tuple[float, ...], ...]) -> np.ndarray:
    """The square matrix whose row i starts with ``rows[i]`` (zeros elsewhere)."""
    out = np.zeros((len(rows), len(rows)))
    for i, row in enumerate(rows):
        out[i, : len(row)] = row
    return out


#: RODAS4P's a_ij (stages 1-5) and C_ij (stages 1-6), as published in the transformed variables.
_RODAS4P_A = (
    (),
    (3.0,),
    (1.831036793486759, 0.4955183967433795),
    (2.304376582692669, -0.05249275245743001, -1.176798761832782),
    (-7.170454962423024, -4.741636671481785, -16.31002631330971, -1.062004044111401),
)
_RODAS4P_C = (
    (),
    (-12.0,),
    (-8.791795173947035, -2.207865586973518),
    (10.81793056857153, 6.780270611428266, 19.53485944642410),
    (34.19095006749676, 15.49671153725963, 54.74760875964130, 14.16005392148534),
    (34.62605830930532, 15.30084976114473, 56.99955578662667, 18.40807009793095, -5.714285714285717),
)
#: RODAS4P: order 4 with an embedded order 3, six stages; the order conditions of the
#: Prothero-Robinson model added keep order 4 on stiff semi-discretized PDEs.  In the RODAS
#: form the last two stages sit at t + h: U_6 = U_5 + k_5 is the embedded solution and
#: u1 = U_6 + k_6, so the error estimate is k_6.
RODAS4P = Tableau(
    gamma=0.25,
    a=_strictly_lower((*_RODAS4P_A, (*_RODAS4P_A[-1], 1.0))),
    c=_strictly_lower(_RODAS4P_C),
    m=np.array([*_RODAS4P_A[-1], 1.0, 1.0]),
    e=np.eye(6)[5],
    alpha=np.array([0.0, 0.75, 0.21, 0.63, 1.0, 1.0]),
    gamma_i=np.array([0.25, -0.5, -0.023504, -0.0362, 0.0, 0.0]),
    order=4,
    estimate_order=3,
    citation="Steinebach (1995), Order-reduction of ROW-methods for DAEs and method of lines applications, "
    "Preprint 1741, TH Darmstadt",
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
#: ROS34PW2: order 3 with an embedded order 2, four stages, order 3 also for index-1 DAEs
#: (the rigid stress row), and a W-method (its order holds with an inexact Jacobian).  Its
#: stage coefficients are small (|a_ij| <= 2.3 against 16 in RODAS4P), so the stages stray
#: less far from the solution, where chi <= 0 would fail the step.
ROS34PW2 = transformed(
    ROS34PW2_ALPHA,
    ROS34PW2_GAMMA,
    ROS34PW2_B,
    ROS34PW2_B_HAT,
    order=3,
    estimate_order=2,
    citation="Rang & Angermann (2005), New Rosenbrock W-methods of order 3 for partial differential "
    "algebraic equations of index 1, BIT 45, 761-787",
)


def combination(weights: np.ndarray, k: np.ndarray) -> np.ndarray:
    """``sum_j weights_j k_j``, summed in order (rounding as a loop's; no threaded BLAS)."""
    return np.einsum("j,jk->k", weights, k)


class Rosenbrock(Stepper):
    """The Rosenbrock step of :attr:`tableau`: one factorization per step, one solve per stage."""

    tableau: ClassVar[Tableau]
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

    @staticmethod
    def _stage_state(u: np.ndarray) -> None:
        if not np.isfinite(u).all():
            raise StepFailed("non-finite stage values")
        if u[:-1].min() <= 0.0:
            raise StepFailed("stage left chi > 0")

    def attempt(self, t: float, u0: np.ndarray, dt: float, history: StepperHistory) -> StepResult:
        try:
            return self._attempt(t, u0, dt)
        except (FloatingPointError, ArithmeticError) as err:  # a wild stage under np.seterr(raise)
            raise StepFailed(f"floating-point error in a stage ({err})") from None

    def _attempt(self, t: float, u0: np.ndarray, dt: float) -> StepResult:
        m, tab, h = self.model, self.tableau, dt
        f0, jac = self._rate_and_jacobian(u0, t)
        if not np.isfinite(f0).all():
            raise StepFailed("non-finite rate")
        gh = tab.gamma * h
        lu = jac.shifted(m.mass, gh).factor()  # gamma h (M/(gamma h) - J)
        ft = self._time_derivative(t, h)
        k = np.empty((tab.m.size, u0.size))
        for i in range(tab.m.size):
            if i == 0:
                rhs = f0
            else:
                u_stage = u0 + combination(tab.a[i, :i], k[:i])
                self._stage_state(u_stage)
                big_f = m.rate(u_stage, t + tab.alpha[i] * h)
                rhs = big_f + m.mass * combination(tab.c[i, :i] / h, k[:i])
            if ft is not None and tab.gamma_i[i] != 0.0:
                rhs = rhs + (h * tab.gamma_i[i]) * ft
            lu.solve(gh * rhs, out=k[i])
        u1 = self._on_constraint(u0 + combination(tab.m, k), t + h)
        return StepResult(u1, self.error_norm(combination(tab.e, k), u0, u1), StepperHistory(), 1)

    def _on_constraint(self, u1: np.ndarray, t1: float) -> np.ndarray:
        """Rigid loading: the stress of ``u1`` that carries q_b at its chi (the stages meet it to the local error)."""
        m = self.model
        if not m.differential[-1]:
            u1[-1] = m.stress_of_step(u1[:-1], u1[-1], u1[-1], 1.0, t1)
        return u1


class Rodas4P(Rosenbrock):
    """RODAS4P: Rosenbrock, order 4 (embedded 3), stiffly accurate, one factorization per step."""

    name = "rodas4p"
    tableau = RODAS4P
    order = RODAS4P.order
    estimate_order = RODAS4P.estimate_order


class Ros34PW2(Rosenbrock):
    """ROS34PW2: Rosenbrock-W, order 3 (embedded 2), stiffly accurate, four stages per step."""

    name = "ros34pw2"
    tableau = ROS34PW2
    order = ROS34PW2.order
    estimate_order = ROS34PW2.estimate_order
