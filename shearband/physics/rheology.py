"""Local STZ plasticity at ``(s, chi)``: ``eq:Lambda_eq``, ``eq:Ts``, ``eq:m_eq``, ``eq:Gamma``,
``eq:q_s``, ``eq:xi`` and the jammed yield stress, over arrays.

Stress ``s`` in units of the pressure p, rates in units of 1/tau; every
function broadcasts over numpy arrays, and the rheology is odd in s (``T, m,
q`` odd, ``Gamma`` even).  The equations are written once, in
:func:`shearband.physics.cell.rheology` (compiled); these functions read its
rows (:mod:`shearband.physics.arrays`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Literal, overload

import numpy as np

from . import cell
from .arrays import evaluate
from .params import Parameters, make_parameters

ArrayLike = np.ndarray | float


@dataclass(frozen=True)
class LocalState:
    """Values and first derivatives of the local rheology at (s, chi).

    ``q, gamma, lam, m, xi`` are the values; ``dq_ds, dq_dchi, dgamma_ds,
    dgamma_dchi, dxi_dgamma`` their partial derivatives.
    """

    lam: np.ndarray
    m: np.ndarray
    q: np.ndarray
    gamma: np.ndarray
    xi: np.ndarray
    dq_ds: np.ndarray
    dq_dchi: np.ndarray
    dgamma_ds: np.ndarray
    dgamma_dchi: np.ndarray
    dxi_dgamma: np.ndarray

    @classmethod
    def of_rows(cls, rows: np.ndarray) -> LocalState:
        """The state from the rows of :data:`~shearband.physics.cell.RHEOLOGY` (or ``SOURCE``)."""
        return cls(
            lam=rows[cell.LAM],
            m=rows[cell.M],
            q=rows[cell.Q],
            gamma=rows[cell.GAMMA],
            xi=rows[cell.XI],
            dq_ds=rows[cell.DQ_DS],
            dq_dchi=rows[cell.DQ_DCHI],
            dgamma_ds=rows[cell.DGAMMA_DS],
            dgamma_dchi=rows[cell.DGAMMA_DCHI],
            dxi_dgamma=rows[cell.DXI],
        )


@cache
def _table_i() -> Parameters:
    return make_parameters()


def _rows(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    return evaluate(cell.RHEOLOGY, p, s, chi)


def local_state(s: ArrayLike, chi: ArrayLike, p: Parameters) -> LocalState:
    """``eq:Lambda_eq, eq:Ts, eq:m_eq, eq:Gamma, eq:q_s, eq:xi`` and their derivatives in s and chi."""
    return LocalState.of_rows(_rows(s, chi, p))


def stz_density(chi: ArrayLike) -> np.ndarray:
    """``Lambda = 2 exp(-1/chi)`` (``eq:Lambda_eq``; the same for every material)."""
    return _rows(0.0, chi, _table_i())[cell.LAM]


def max_plastic_rate(chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``2 eps0 C0 Lambda``: the rate ``eq:q_s`` saturates at as ``T - m -> 1`` (s -> inf)."""
    return _rows(0.0, chi, p)[cell.CAPACITY]


def orientation_drive(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``T = tanh(eps0 s / (epsZ chi))`` (``eq:Ts`` with v0/vZ = eps0/epsZ)."""
    return _rows(s, chi, p)[cell.T]


def orientation_bias(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """Stationary STZ orientation bias ``m_eq(s, chi)`` (``eq:m_eq``)."""
    return _rows(s, chi, p)[cell.M]


def plastic_rate(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``q = 2 eps0 Lambda C0 (T - m)`` (``eq:q_s``, ``eq:q_s2``)."""
    return _rows(s, chi, p)[cell.Q]


def mechanical_noise(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``Gamma = 2 (s/s0) C0 (T - m)`` (``eq:Gamma``)."""
    return _rows(s, chi, p)[cell.GAMMA]


@overload
def frictional_noise(gamma: ArrayLike, p: Parameters, derivative: Literal[False] = False) -> np.ndarray: ...
@overload
def frictional_noise(gamma: ArrayLike, p: Parameters, derivative: Literal[True]) -> tuple[np.ndarray, np.ndarray]: ...
def frictional_noise(
    gamma: ArrayLike, p: Parameters, derivative: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``xi = xi0 tanh(beta Gamma^2)`` (``eq:xi``); zero for glass beads.

    With ``derivative=True`` also returns ``dxi/dGamma``.
    """
    rows = evaluate(cell.NOISE, p, gamma)
    return (rows[cell.NOISE_XI], rows[cell.NOISE_DXI]) if derivative else rows[cell.NOISE_XI]


def yield_stress(chi: ArrayLike, p: Parameters) -> np.ndarray:
    """Yield stress of the jammed (rho = 0) material: ``(s/s0) T(s) = 1``, to a few ulps
    (:func:`shearband.physics.cell.yield_stress`)."""
    return evaluate(cell.YIELD, p, b=chi)[cell.YIELD_S]
