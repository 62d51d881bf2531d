"""The steady-state compactivity of a driven, noiseless layer: chihat(q).

``eq:vft`` gives the rate as a function of chihat::

    1/q = (1/q0) exp[A/chihat + alpha_eff(chihat)],
    alpha_eff(chihat) = chihat1/(chihat - chihat0) exp(-3 (chihat - chihat0)/(chihatA - chihat0))

so ``g(chihat) = A/chihat + alpha_eff(chihat) = ln(q0/q)``.  ``g`` falls
monotonically from +inf (chihat -> chihat0+) to 0 (chihat -> inf), so each
0 < q < q0 has exactly one chihat > chihat0.  :func:`chihat` inverts it by a
safeguarded Newton iteration in ``z = ln(chihat - chihat0)``.
"""
from __future__ import annotations

import numpy as np

from .params import Parameters


def vft_rate(chihat_value: np.ndarray | float, p: Parameters) -> np.ndarray:
    """Forward ``eq:vft``: the rate q at which chihat is the steady compactivity."""
    ch = np.asarray(chihat_value, dtype=float)
    return p.q0 * np.exp(-_g(ch - p.chihat0, p)[0])


def _g(x: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``g`` and ``dg/dchihat`` as functions of ``x = chihat - chihat0 > 0``."""
    width = p.chihatA - p.chihat0
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        alpha = p.chihat1 / x * np.exp(-3.0 * x / width)
        ch = p.chihat0 + x
        g = p.A / ch + alpha
        dg = -p.A / ch**2 - alpha * (1.0 / x + 3.0 / width)
    return g, dg


def _initial_guess(log_rate: np.ndarray, p: Parameters) -> np.ndarray:
    """Root of ``A/(chihat0 + x) + chihat1/x = L`` (alpha_eff without its exponential)."""
    b = log_rate * p.chihat0 - p.A - p.chihat1
    disc = b * b + 4.0 * log_rate * p.chihat1 * p.chihat0
    return (-b + np.sqrt(disc)) / (2.0 * log_rate)


def _invert(log_rate: np.ndarray, p: Parameters) -> np.ndarray:
    """Solve ``g(chihat0 + x) = log_rate`` for x > 0 (log_rate > 0), to ~1e-15."""
    z = np.log(_initial_guess(log_rate, p))
    lo = np.full_like(z, -750.0)
    hi = np.full_like(z, 50.0)
    for _ in range(100):
        x = np.exp(z)
        g, dg = _g(x, p)
        f = g - log_rate
        # g decreases with z: f > 0 means the root lies at larger z.
        lo = np.where(f > 0.0, z, lo)
        hi = np.where(f <= 0.0, z, hi)
        step = -f / (dg * x)
        z_new = z + step
        outside = (z_new < lo) | (z_new > hi) | ~np.isfinite(z_new)
        z_new = np.where(outside & (f != 0.0), 0.5 * (lo + hi), z_new)
        z_new = np.where(f == 0.0, z, z_new)
        done = np.abs(z_new - z) <= 1e-15 * np.maximum(1.0, np.abs(z))
        z = z_new
        if np.all(done):
            break
    return np.exp(z)


def chihat(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``chihat(q)``, the inverse of ``eq:vft``, for 0 < q < q0.

    Accurate to about 1e-15 relative in ``chihat - chihat0``; tends to
    ``chihat0`` as q -> 0 and diverges as q -> q0.  Raises ``ValueError``
    for q outside (0, q0).
    """
    q = np.asarray(q, dtype=float)
    bad = ~((q > 0.0) & (q < p.q0))
    if np.any(bad):
        first = q[bad].flat[0] if q.ndim else float(q)
        raise ValueError(f"chihat(q) needs 0 < q < q0 = {p.q0}, got q = {first!r}")
    return p.chihat0 + _invert(np.log(p.q0 / q), p)


def chihat_flow(q: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``chihat(|q|)`` and ``d chihat / d ln|q|`` for a solver's cells.

    Where nothing flows (q = 0) the limit ``chihat0`` and derivative 0 are
    returned: there ``Gamma = 0``, so chihat has no effect on the source.
    ``q >= q0`` (a compactivity far above any steady state) gives NaN, which
    the step controller rejects.
    """
    aq = np.abs(np.asarray(q, dtype=float))
    flowing = aq > 0.0
    log_rate = np.log(p.q0 / np.where(flowing, aq, p.q0 * 0.5))
    log_rate = np.where(log_rate > 0.0, log_rate, np.nan)
    x = _invert(np.where(np.isfinite(log_rate), log_rate, 1.0), p)
    x = np.where(np.isfinite(log_rate), x, np.nan)
    _, dg = _g(x, p)
    ch = np.where(flowing, p.chihat0 + x, p.chihat0)
    dch_dlnq = np.where(flowing, -1.0 / dg, 0.0)
    return ch, dch_dlnq


def dchihat_dq(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``d chihat / d q = -1 / (q g'(chihat))`` for 0 < q < q0."""
    q = np.asarray(q, dtype=float)
    ch = chihat(q, p)
    _, dg = _g(ch - p.chihat0, p)
    return -1.0 / (q * dg)
