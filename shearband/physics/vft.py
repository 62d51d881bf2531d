"""The steady-state compactivity of a driven, noiseless layer: chihat(q).

``eq:vft`` gives the rate as a function of chihat::

    1/q = (1/q0) exp[A/chihat + alpha_eff(chihat)],
    alpha_eff(chihat) = chihat1/(chihat - chihat0) exp(-3 (chihat - chihat0)/(chihatA - chihat0))

so ``g(chihat) = A/chihat + alpha_eff(chihat) = L``, ``L = ln(q0/q)``.  ``g``
falls monotonically from +inf (chihat -> chihat0+) to 0 (chihat -> inf), so
each 0 < q < q0 has exactly one chihat > chihat0; at and past q0 there is
none (no steady state: chihat -> inf as q -> q0-).

Two ways to invert it:

* :func:`chihat_exact`: a safeguarded Newton iteration in
  ``z = ln(chihat - chihat0)`` on ``ln g`` on every call (accurate to
  ~1e-15; :mod:`shearband.physics.vft_inversion`);
* :func:`chihat` and the solver-facing :func:`reciprocal_chihat_flow`: a
  cached table of ``z`` against ``u = ln L = ln ln(q0/q)``, within 1e-13 of
  the Newton root, with Newton's method where the table does not hold
  (:mod:`shearband.physics.chihat_table`).
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np

from .chihat_table import chihat_table
from .params import Parameters
from .vft_inversion import _exact_excess, _g, _invert


@overload
def vft_exponent(chihat_value: np.ndarray | float, p: Parameters, derivative: Literal[False] = False) -> np.ndarray: ...
@overload
def vft_exponent(
    chihat_value: np.ndarray | float, p: Parameters, derivative: Literal[True]
) -> tuple[np.ndarray, np.ndarray]: ...
def vft_exponent(
    chihat_value: np.ndarray | float, p: Parameters, derivative: bool = False
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """``g(chihat) = A/chihat + alpha_eff(chihat) = ln(q0/q)``: ``eq:vft`` in log form.

    With ``derivative=True`` also returns ``dg/dchihat < 0``.
    """
    ch = np.asarray(chihat_value, dtype=float)
    g, dg = _g(ch - p.chihat0, p)
    return (g, dg) if derivative else g


def vft_rate(chihat_value: np.ndarray | float, p: Parameters) -> np.ndarray:
    """Forward ``eq:vft``: the rate q at which chihat is the steady compactivity."""
    return p.q0 * np.exp(-vft_exponent(chihat_value, p))


def log_rate(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``L = ln(q0/|q|)`` without cancellation near q0 (``log1p`` of the exact ``q0 - |q|``).

    Positive below q0, zero at q0, negative past it, ``+inf`` at q = 0 and
    ``-inf`` at ``|q| = inf``; NaN stays NaN.
    """
    aq = np.abs(np.asarray(q, dtype=float))
    log_q = np.log(aq, out=np.full(aq.shape, -np.inf), where=~(aq <= 0.0))
    out = np.log(p.q0) - log_q
    near = (aq > 0.5 * p.q0) & (aq < 2.0 * p.q0)
    if np.any(near):
        out = np.where(near, np.log1p(np.where(near, (p.q0 - aq) / np.where(near, aq, 1.0), 0.0)), out)
    return out


def _check_range(q: np.ndarray, p: Parameters) -> None:
    bad = ~((q > 0.0) & (q < p.q0))
    if np.any(bad):
        first = q[bad].flat[0] if q.ndim else float(q)
        raise ValueError(f"chihat(q) needs 0 < q < q0 = {p.q0}, got q = {first!r}")


def chihat_exact(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``chihat(q)`` for 0 < q < q0 by Newton's method on every call (the reference).

    Accurate to about 1e-15 relative in ``chihat - chihat0``.  Raises
    ``ValueError`` for q outside (0, q0).
    """
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    return p.chihat0 + _invert(log_rate(q, p), p)


def _excess(log_rate: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``x = chihat - chihat0`` and ``dz/du`` for finite L > 0: table, else Newton."""
    table = chihat_table(p)
    u = np.log(log_rate)
    if u.size and table.complete and u.min() >= table.u_lo and u.max() <= table.u_hi:
        z, dz = table.evaluate(u)
        return np.exp(z), dz
    inside = table.covers(u)
    z, dz = table.evaluate(np.where(inside, u, table.u_lo))
    x = np.exp(z)
    out = ~inside
    x[out], dz[out] = _exact_excess(log_rate[out], p)
    return x, dz


# --- public inversions -------------------------------------------------------------
def chihat(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``chihat(q)``, the inverse of ``eq:vft``, for 0 < q < q0 (from the table).

    Within 1e-13 relative of :func:`chihat_exact` in ``chihat - chihat0``
    (measured: 1e-13 at worst over every float rate in (0, q0), Table I);
    tends to ``chihat0`` as q -> 0 and diverges as q -> q0.  Raises
    ``ValueError`` for q outside (0, q0).
    """
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    x, _ = _excess(np.atleast_1d(log_rate(q, p)), p)
    return (p.chihat0 + x).reshape(q.shape)


def dchihat_dq(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``d chihat / d q = -(chihat - chihat0) (dz/du) / (q L)`` for 0 < q < q0."""
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    lr = np.atleast_1d(log_rate(q, p))
    x, dz = _excess(lr, p)
    return (-x * dz / (lr * np.atleast_1d(q))).reshape(q.shape)


def reciprocal_chihat_flow(q: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``w = 1/chihat(|q|)`` and ``dw / d ln|q|`` for a solver's cells, at any rate.

    * ``0 < |q| < q0``: ``w = 1/(chihat0 + x)``, ``dw/dln q = w^2 x (dz/du) / L``
      (``x = chihat - chihat0``, ``L = ln(q0/|q|)``, ``u = ln L``);
    * ``|q| >= q0``: no steady state; ``w = 0`` and ``dw/dln q = 0``;
    * ``q = 0`` (nothing flows, so ``Gamma = 0``): the limit ``w = 1/chihat0``, derivative 0.

    ``w`` is continuous at q0 (``w ~ L/A`` just below it) with a kink: its
    derivative in ln q tends to ``-1/A`` from below and is 0 above.  At
    ``|q| = q0`` exactly the value from above (0) is returned.
    """
    lr = np.atleast_1d(log_rate(q, p))
    below = (lr > 0.0) & (lr < np.inf)
    every = bool(np.all(below))
    safe = lr if every else np.where(below, lr, 1.0)
    x, dz = _excess(safe, p)
    w = 1.0 / (p.chihat0 + x)
    dw = w * w * x * dz / safe
    if not every:
        w = np.where(below, w, np.where(lr > 0.0, 1.0 / p.chihat0, np.where(lr <= 0.0, 0.0, np.nan)))
        dw = np.where(below, dw, np.where(np.isnan(lr), np.nan, 0.0))
    shape = np.shape(q)
    return w.reshape(shape), dw.reshape(shape)


def chihat_flow(q: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``chihat(|q|)`` and ``d chihat / d ln|q|`` for a solver's cells.

    Where nothing flows (q = 0) the limit ``chihat0`` and derivative 0 are
    returned.  At and past q0 there is no steady state: ``chihat = inf``
    (use :func:`reciprocal_chihat_flow`, which stays finite there) and the
    derivative is 0.
    """
    lr = np.atleast_1d(log_rate(q, p))
    below = (lr > 0.0) & np.isfinite(lr)
    safe = np.where(below, lr, 1.0)
    x, dz = _excess(safe, p)
    ch = np.where(below, p.chihat0 + x, np.where(lr > 0.0, p.chihat0, np.where(lr <= 0.0, np.inf, np.nan)))
    dch = np.where(below, -x * dz / safe, np.where(np.isnan(lr), np.nan, 0.0))
    shape = np.shape(q)
    return ch.reshape(shape), dch.reshape(shape)
