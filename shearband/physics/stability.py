"""Linear stability of a uniform flowing layer: when do perturbations localize?

About a homogeneous state ``(s, chi)`` under rigid loading a zero-mean
compactivity perturbation ``delta cos(k y)`` (``k = j pi / L``, no-flux
walls) leaves the stress unchanged at first order and grows as
``d delta/dt = sigma delta`` with (docs/model.md, "The layer equations"; the
source is ``eq:X_ss2``'s entropy balance, the diffusivity ``ell^2 |q|``)::

    sigma(k) = (dS/dchi|_s - ell^2 |q| k^2) / c0

``dS/dchi|_s`` is the derivative of the source at fixed stress.  Modes with
``k < k_c = sqrt(dS/dchi / (ell^2 |q|))`` grow; ``pi / k_c`` is the narrowest
band the linear theory lets grow.  On a steady state ``dS/dchi < 0`` (rate
strengthening): every mode decays.  While a compact layer is loaded
``dS/dchi > 0`` can hold for a while; the growth of the longest mode over a
homogeneous path ``(t, s(t), chi(t))`` is ``exp(int sigma dt)``.
"""

from __future__ import annotations

import numpy as np

from .params import Parameters
from .source import chi_source


def source_slope(s: np.ndarray | float, chi: np.ndarray | float, params: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``dS/dchi`` at fixed stress, and ``|q|``, of homogeneous states (broadcast)."""
    s, chi = np.broadcast_arrays(np.asarray(s, float), np.asarray(chi, float))
    src = chi_source(s.ravel(), chi.ravel(), params)
    return src.d_chi.reshape(s.shape), np.abs(src.local.q).reshape(s.shape)


def growth_rate(
    s: np.ndarray | float, chi: np.ndarray | float, params: Parameters, ell: float, c0: float, k2: float
) -> np.ndarray:
    """``sigma = (dS/dchi|_s - ell^2 |q| k^2) / c0`` of the mode with wavenumber^2 ``k2``."""
    slope, q = source_slope(s, chi, params)
    return (slope - ell**2 * q * k2) / c0


def critical_wavenumber(s: np.ndarray | float, chi: np.ndarray | float, params: Parameters, ell: float) -> np.ndarray:
    """``k_c = sqrt(dS/dchi / (ell^2 |q|))`` (0 where dS/dchi <= 0, inf where q = 0 < dS/dchi)."""
    slope, q = source_slope(s, chi, params)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.sqrt(np.where(slope > 0.0, slope, 0.0) / (ell**2 * q))
    return np.where(slope > 0.0, np.where(q > 0.0, k, np.inf), 0.0)


def longest_mode_k2(length: float) -> float:
    """``k^2`` of the longest no-flux mode ``cos(pi y / L)``."""
    return (np.pi / length) ** 2


def path_growth(
    t: np.ndarray | float,
    s: np.ndarray | float,
    chi: np.ndarray | float,
    params: Parameters,
    ell: float,
    c0: float,
    k2: float,
) -> np.ndarray:
    """``int_0^t sigma dt`` along a homogeneous path (trapezoid over the samples)."""
    t = np.asarray(t, float)
    sigma = growth_rate(s, chi, params, ell, c0, k2)
    steps = 0.5 * (sigma[1:] + sigma[:-1]) * np.diff(t)
    return np.concatenate([[0.0], np.cumsum(steps)])


def cosine_modes(y: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """The no-flux cosine modes on cell centres ``y``: ``(k_j, basis[j, i] = cos(k_j y_i))``, j = 1..N-1."""
    k = np.arange(1, y.size) * np.pi / length
    return k, np.cos(k[:, None] * y[None, :])


def discrete_k2(k: np.ndarray, dy: float) -> np.ndarray:
    """The discrete Laplacian's eigenvalue ``2 (1 - cos(k dy)) / dy^2`` of ``cos(k y)``."""
    return 2.0 * (1.0 - np.cos(k * dy)) / dy**2


def linear_perturbation(
    t: np.ndarray | float,
    s: np.ndarray | float,
    chi: np.ndarray | float,
    delta0: np.ndarray,
    y: np.ndarray,
    dy: float,
    params: Parameters,
    ell: float,
    c0: float,
) -> np.ndarray:
    """``delta(t_n, y_i)``: a zero-mean perturbation ``delta0`` carried by the linear rates.

    Along a homogeneous path ``(t, s(t), chi(t))`` each cosine mode of
    ``delta0`` (on the cells ``y``, width ``dy``) is multiplied by
    ``exp(int sigma_j dt)`` with the discrete ``k_j^2``; rows are the path's
    samples.
    """
    length = dy * y.size
    k, basis = cosine_modes(y, length)
    amplitude = 2.0 / y.size * basis @ (delta0 - delta0.mean())
    k2 = discrete_k2(k, dy)
    slope, q = source_slope(np.asarray(s, float), np.asarray(chi, float), params)
    sigma = (slope[:, None] - ell**2 * q[:, None] * k2[None, :]) / c0
    t = np.asarray(t, float)
    growth = np.vstack([np.zeros(k.size), np.cumsum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(t)[:, None], axis=0)])
    return (amplitude[None, :] * np.exp(growth)) @ basis
