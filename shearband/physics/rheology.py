"""Local STZ plasticity: pure, vectorized functions of (s, chi).

Every backend, the homogeneous theory and the postprocessing call these
functions; there is no second copy of any formula.  Stress ``s`` is in units
of the pressure p, rates in units of 1/tau.  All functions broadcast over
numpy arrays.  The stress may be of either sign: the rheology is odd in s
(``T, m, q`` odd; ``Gamma`` even).

Equations (labels of Lieou et al. 2014)::

    Lambda = 2 exp(-1/chi)                                       eq:Lambda_eq
    T      = tanh(eps0 s / (epsZ chi))                           eq:Ts
    m      = 2 T / (b + sqrt(b^2 - 4 u T)),  u = s/s0,
             b = 1 + u T + rho / (2 C0)                          eq:m_eq
             (rho = 0: m = T if u T < 1, else 1/u)
    Gamma  = 2 u C0 (T - m)                                      eq:Gamma
    q      = 2 eps0 Lambda C0 (T - m)                            eq:q_s
    xi     = xi0 tanh(beta Gamma^2)                              eq:xi

The derivatives an implicit solver needs are returned by :func:`local_state`
together with the values, since they share most of the work; :func:`local_rate`
evaluates the values alone (the same expressions) for a rate without its Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from .params import Parameters

ArrayLike = np.ndarray | float


def stz_density(chi: ArrayLike) -> np.ndarray:
    """``Lambda = 2 exp(-1/chi)`` (``eq:Lambda_eq``)."""
    return 2.0 * np.exp(-1.0 / np.asarray(chi, dtype=float))


def max_plastic_rate(chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``2 eps0 C0 Lambda``: the rate ``eq:q_s`` saturates at as ``T - m -> 1`` (s -> inf)."""
    return 2.0 * p.eps0 * p.C0 * stz_density(chi)


def orientation_drive(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``T = tanh(eps0 s / (epsZ chi))`` (``eq:Ts`` with v0/vZ = eps0/epsZ)."""
    return np.tanh(p.eps0 * np.asarray(s, dtype=float) / (p.epsZ * np.asarray(chi, dtype=float)))


def _m_of(
    u: np.ndarray, x: np.ndarray, t: np.ndarray, p: Parameters, derivative: bool = True
) -> tuple[np.ndarray, ...]:
    """``m_eq`` for u = |s|/s0 >= 0, ``T = tanh(x) >= 0`` (``eq:m_eq``).

    Returns ``m``, ``phi = T - m``, ``dm/dT`` and ``dm/du`` (with
    ``derivative=False`` only ``m`` and ``phi``).  The root is
    written as ``m = 2T / (b + R)``, ``R = sqrt(b^2 - 4uT)``, finite at s = 0,
    and ``phi = T (b + R - 2) / (b + R)`` with ``b + R - 2 = 4 r / (R - b + 2)``
    (``r = rho / 2C0``) where ``b < 2``, so no digits are lost to
    cancellation when T and m nearly agree.  With rho = 0 it is the yield
    branch: ``m = T`` below yield (so T - m = 0 exactly) and ``m = 1/u``
    above, where ``phi = (u - 1)/u - 2/(exp(2x) + 1)`` keeps its digits
    just above yield.
    """
    if p.rho == 0.0:
        yielded = u * t >= 1.0
        u_safe = np.where(yielded, u, 1.0)
        m = np.where(yielded, 1.0 / u_safe, t)
        with np.errstate(over="ignore"):
            phi = np.where(yielded, (u_safe - 1.0) / u_safe - 2.0 / (np.exp(2.0 * x) + 1.0), 0.0)
        if not derivative:
            return m, phi
        dm_dt = np.where(yielded, 0.0, 1.0)
        dm_du = np.where(yielded, -1.0 / u_safe**2, 0.0)
        return m, phi, dm_dt, dm_du
    r = p.rho / (2.0 * p.C0)
    b = 1.0 + u * t + r
    root = np.sqrt((1.0 - u * t + r) ** 2 + 4.0 * r * u * t)  # = sqrt(b^2 - 4uT), no cancellation
    den = b + root
    m = 2.0 * t / den
    with np.errstate(divide="ignore"):
        excess = np.where(b >= 2.0, b - 2.0 + root, 4.0 * r / (root - b + 2.0))
    phi = t * excess / den
    if not derivative:
        return m, phi
    droot_dt = u * (b - 2.0) / root
    droot_du = t * (b - 2.0) / root
    dm_dt = (2.0 * den - 2.0 * t * (u + droot_dt)) / den**2
    dm_du = -2.0 * t * (t + droot_du) / den**2
    return m, phi, dm_dt, dm_du


def orientation_bias(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """Stationary STZ orientation bias ``m_eq(s, chi)`` (``eq:m_eq``)."""
    s = np.asarray(s, dtype=float)
    x = p.eps0 * np.abs(s) / (p.epsZ * np.asarray(chi, dtype=float))
    m = _m_of(np.abs(s) / p.s0, x, np.tanh(x), p, derivative=False)[0]
    return np.sign(s) * m


@dataclass(frozen=True)
class LocalState:
    """Values and first derivatives of the local rheology at (s, chi).

    ``q, gamma, lam, m, xi`` are the values; ``dq_ds, dq_dchi, dgamma_ds,
    dgamma_dchi`` their partial derivatives.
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


@dataclass(frozen=True)
class LocalRate:
    """Values alone of the local rheology at (s, chi): what the rate needs (no derivatives)."""

    lam: np.ndarray
    m: np.ndarray
    q: np.ndarray
    gamma: np.ndarray
    xi: np.ndarray


def _drive(
    s: ArrayLike, chi: ArrayLike, p: Parameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``sign(s)``, ``Lambda``, ``x = eps0 |s| / (epsZ chi)``, ``T = tanh(x)``, ``u = |s|/s0``."""
    s = np.asarray(s, dtype=float)
    chi = np.asarray(chi, dtype=float)
    a = np.abs(s)
    x = p.eps0 * a / (p.epsZ * chi)
    return np.sign(s), stz_density(chi), x, np.tanh(x), a / p.s0


def local_rate(s: ArrayLike, chi: ArrayLike, p: Parameters) -> LocalRate:
    """The values of :func:`local_state` (the same expressions, the same numbers) without its
    derivatives: ``q, Gamma, Lambda, m, xi``."""
    sign, lam, x, t, u = _drive(s, chi, p)
    m, phi = _m_of(u, x, t, p, derivative=False)
    q = 2.0 * p.eps0 * p.C0 * lam * phi
    gamma = 2.0 * p.C0 * u * phi
    return LocalRate(lam=lam, m=sign * m, q=sign * q, gamma=gamma, xi=frictional_noise(gamma, p))


def local_state(s: ArrayLike, chi: ArrayLike, p: Parameters) -> LocalState:
    """Evaluate ``eq:Lambda_eq, eq:Ts, eq:m_eq, eq:Gamma, eq:q_s, eq:xi``.

    With ``phi = T - m``::

        q     = 2 eps0 C0 Lambda phi,     dq/dchi = 2 eps0 C0 (Lambda' phi + Lambda dphi/dchi)
        Gamma = 2 C0 (s/s0) phi,          dGamma/ds = 2 C0 (phi/s0 + (s/s0) dphi/ds)
        dphi/ds   = T_s (1 - dm/dT) - dm/du / s0
        dphi/dchi = T_chi (1 - dm/dT)
    """
    chi = np.asarray(chi, dtype=float)
    sign, lam, x, t, u = _drive(s, chi, p)
    sech2 = 1.0 - t * t
    dt_ds = sech2 * p.eps0 / (p.epsZ * chi)
    dt_dchi = -sech2 * x / chi
    m, phi, dm_dt, dm_du = _m_of(u, x, t, p)
    dphi_ds = dt_ds * (1.0 - dm_dt) - dm_du / p.s0
    dphi_dchi = dt_dchi * (1.0 - dm_dt)
    rate = 2.0 * p.eps0 * p.C0
    q = rate * lam * phi
    dq_ds = rate * lam * dphi_ds
    dq_dchi = rate * (lam / chi**2 * phi + lam * dphi_dchi)
    gamma = 2.0 * p.C0 * u * phi
    dgamma_ds = 2.0 * p.C0 * (phi / p.s0 + u * dphi_ds) * sign
    dgamma_dchi = 2.0 * p.C0 * u * dphi_dchi
    xi, dxi = frictional_noise(gamma, p, derivative=True)
    return LocalState(
        lam=lam,
        m=sign * m,
        q=sign * q,
        gamma=gamma,
        xi=xi,
        dq_ds=dq_ds,
        dq_dchi=sign * dq_dchi,
        dgamma_ds=dgamma_ds,
        dgamma_dchi=dgamma_dchi,
        dxi_dgamma=dxi,
    )


def plastic_rate(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``q = 2 eps0 Lambda C0 (T - m)`` (``eq:q_s``, ``eq:q_s2``)."""
    return local_state(s, chi, p).q


def mechanical_noise(s: ArrayLike, chi: ArrayLike, p: Parameters) -> np.ndarray:
    """``Gamma = 2 (s/s0) C0 (T - m)`` (``eq:Gamma``)."""
    return local_state(s, chi, p).gamma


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
    gamma = np.asarray(gamma, dtype=float)
    if not p.frictional:
        zero = np.zeros_like(gamma)
        return (zero, zero.copy()) if derivative else zero
    th = np.tanh(p.beta * gamma * gamma)
    xi = p.xi0 * th
    if not derivative:
        return xi
    return xi, p.xi0 * (1.0 - th * th) * 2.0 * p.beta * gamma


def yield_stress(chi: ArrayLike, p: Parameters) -> np.ndarray:
    """Yield stress of the jammed (rho = 0) material: ``(s/s0) T(s) = 1``.

    Solved by Newton from ``s = s0``, where ``s T(s) < s0``; ``s T(s)`` is
    increasing and concave past its inflection, so the iterates rise
    monotonically to the root (machine precision in a few steps).
    """
    chi = np.asarray(chi, dtype=float)
    k = p.eps0 / (p.epsZ * chi)
    s = np.full_like(chi, p.s0)
    for _ in range(100):
        t = np.tanh(k * s)
        f = s * t - p.s0
        df = t + s * k * (1.0 - t * t)
        step = f / df
        s = s - step
        if np.all(np.abs(step) <= 1e-15 * s):
            break
    return s
