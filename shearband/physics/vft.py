"""The steady-state compactivity of a driven, noiseless layer: chihat(q), the inverse of ``eq:vft``.

``eq:vft`` gives the rate as a function of chihat::

    1/q = (1/q0) exp[A/chihat + alpha_eff(chihat)],
    alpha_eff(chihat) = chihat1/(chihat - chihat0) exp(-3 (chihat - chihat0)/(chihatA - chihat0))

so ``g(chihat) = A/chihat + alpha_eff(chihat) = L``, ``L = ln(q0/q)``.  ``g``
falls monotonically from +inf (chihat -> chihat0+) to 0, so each 0 < q < q0
has exactly one chihat > chihat0; at and past q0 there is none.  The law and
its inversion are written once, in :mod:`shearband.physics.cell`
(``vft_g``, ``excess``: the cached table of :mod:`shearband.physics.chihat_table`,
within 1e-13 of Newton's root, and Newton's method where it does not hold,
``excess_newton``); these functions read them over arrays.
"""

from __future__ import annotations

from typing import Literal, overload

import numpy as np

from . import cell
from .arrays import evaluate
from .params import Parameters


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
    rows = evaluate(cell.VFT, p, chihat_value)
    return (rows[cell.VFT_G], rows[cell.VFT_DG]) if derivative else rows[cell.VFT_G]


def vft_rate(chihat_value: np.ndarray | float, p: Parameters) -> np.ndarray:
    """Forward ``eq:vft``: the rate q at which chihat is the steady compactivity."""
    with np.errstate(under="ignore"):
        return p.q0 * np.exp(-vft_exponent(chihat_value, p))


def _inverted(q: np.ndarray | float, p: Parameters, newton: bool = False) -> np.ndarray:
    return evaluate(cell.INVERT, p, q, newton=newton)


def log_rate(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``L = ln(q0/|q|)`` without cancellation near q0 (``log1p`` of the exact ``(q0 - |q|)/|q|``).

    Positive below q0, zero at q0, negative past it, ``+inf`` at q = 0 and
    ``-inf`` at ``|q| = inf``; NaN stays NaN.
    """
    return _inverted(q, p)[cell.INV_L]


def _check_range(q: np.ndarray, p: Parameters) -> None:
    bad = ~((q > 0.0) & (q < p.q0))
    if np.any(bad):
        first = q[bad].flat[0] if q.ndim else float(q)
        raise ValueError(f"chihat(q) needs 0 < q < q0 = {p.q0}, got q = {first!r}")


def chihat_exact(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``chihat(q)`` for 0 < q < q0 by Newton's method on every call (the reference of the table).

    Accurate to about 1e-15 relative in ``chihat - chihat0``.  Raises
    ``ValueError`` for q outside (0, q0).
    """
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    return _inverted(q, p, newton=True)[cell.INV_CH]


def chihat(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``chihat(q)``, the inverse of ``eq:vft``, for 0 < q < q0 (from the table).

    Within 1e-13 relative of :func:`chihat_exact` in ``chihat - chihat0``
    (measured: 1e-13 at worst over every float rate in (0, q0), Table I);
    tends to ``chihat0`` as q -> 0 and diverges as q -> q0.  Raises
    ``ValueError`` for q outside (0, q0).
    """
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    return _inverted(q, p)[cell.INV_CH]


def dchihat_dq(q: np.ndarray | float, p: Parameters) -> np.ndarray:
    """``d chihat / d q = -(chihat - chihat0) (dz/du) / (q L)`` for 0 < q < q0."""
    q = np.asarray(q, dtype=float)
    _check_range(q, p)
    return _inverted(q, p)[cell.INV_DCH_DQ]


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
    rows = _inverted(q, p)
    return rows[cell.INV_W], rows[cell.INV_DW]


def chihat_flow(q: np.ndarray, p: Parameters) -> tuple[np.ndarray, np.ndarray]:
    """``chihat(|q|)`` and ``d chihat / d ln|q|`` for a solver's cells.

    Where nothing flows (q = 0) the limit ``chihat0`` and derivative 0 are
    returned.  At and past q0 there is no steady state: ``chihat = inf``
    (use :func:`reciprocal_chihat_flow`, which stays finite there) and the
    derivative is 0.
    """
    rows = _inverted(q, p)
    return rows[cell.INV_CH], rows[cell.INV_DCH]
