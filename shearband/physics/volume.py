"""Volume of the packing as a function of compactivity (``eq:V4``).

::

    V/V0   = 1 - eta_eq(chi)^2 eps_a + eps1 (chi - chihat0)        eq:V4
    eta_eq = tanh(2 eta_eq eps_a / (epsZ chi))                     eq:eta_eq

``eta_eq`` is the misalignment bias of angular grains: nonzero below
``chi_c = 2 eps_a / epsZ``, zero above.  Glass beads have no misalignment
term (``Parameters.misalignment`` is False).
"""

from __future__ import annotations

import math

import numpy as np

from .params import Parameters


def misalignment_bias(chi: np.ndarray | float, p: Parameters) -> np.ndarray:
    """The non-negative root of ``eta = tanh(k eta)``, ``k = chi_c / chi`` (``eq:eta_eq``).

    ``f(eta) = eta - tanh(k eta)`` is convex on eta > 0 and positive at
    eta = 1, so Newton from eta = 1 decreases monotonically to the root.
    For k <= 1 (chi >= chi_c) the only root is 0.
    """
    chi = np.asarray(chi, dtype=float)
    k = p.chi_c / chi
    ordered = k > 1.0
    eta = np.ones_like(k)
    for _ in range(200):
        t = np.tanh(k * eta)
        f = eta - t
        df = 1.0 - k * (1.0 - t * t)
        step = np.where(ordered, f / np.where(ordered, df, 1.0), 0.0)
        eta = eta - step
        if np.all(np.abs(step) <= 1e-15):
            break
    return np.where(ordered, eta, 0.0)


def volume(chi: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``V/V0`` of ``eq:V4`` (without the eta term when ``p.misalignment`` is False)."""
    chi = np.asarray(chi, dtype=float)
    v = 1.0 + p.eps1 * (chi - p.chihat0)
    if p.misalignment:
        v = v - misalignment_bias(chi, p) ** 2 * p.eps_a
    return v


def scalar_volume(chi: float, p: Parameters) -> float:
    """:func:`volume` of one compactivity in plain floats (the same Newton iteration on
    ``eq:eta_eq`` from eta = 1, the same stopping rule), for lookups of microseconds."""
    v = 1.0 + p.eps1 * (chi - p.chihat0)
    if not p.misalignment:
        return v
    k = p.chi_c / chi
    if not k > 1.0:
        return v
    eta = 1.0
    for _ in range(200):
        t = math.tanh(k * eta)
        step = (eta - t) / (1.0 - k * (1.0 - t * t))
        eta -= step
        if abs(step) <= 1e-15:
            break
    return v - eta * eta * p.eps_a
