"""The exact inversion of ``eq:vft``: chihat(q) by a safeguarded Newton iteration.

``g(chihat) = A/chihat + alpha_eff(chihat) = L``, ``L = ln(q0/q)``
(:mod:`shearband.physics.vft`), is solved for ``x = chihat - chihat0 > 0``
by Newton's method in ``z = ln x`` on ``ln g - ln L``, with bisection
wherever Newton would leave its bracket or stall, to about 1e-15.  It is
the reference every faster inversion is held to: the table of
:mod:`shearband.physics.chihat_table` is built from it, and
:func:`shearband.physics.vft.chihat_exact` and the compiled kernel's scalar
iteration (:mod:`shearband.model.kernel`) follow it step for step.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class _Constants(Protocol):
    """What :func:`_g` and :func:`_invert` read: the VFT constants (a Parameters has them)."""

    @property
    def chihat0(self) -> float: ...
    @property
    def chihat1(self) -> float: ...
    @property
    def chihatA(self) -> float: ...
    @property
    def A(self) -> float: ...


#: Bracket of ``z = ln(chihat - chihat0)`` the inversion searches (x from 1e-326 to 5e21).
_Z_RANGE = (-750.0, 50.0)
#: Iterations of the inversion: ~60 bisections span the bracket to 1e-15, Newton needs a few.
_NEWTON_ITERATIONS = 200


def _g(x: np.ndarray, p: _Constants) -> tuple[np.ndarray, np.ndarray]:
    """``g`` and ``dg/dchihat`` as functions of ``x = chihat - chihat0 > 0``."""
    width = p.chihatA - p.chihat0
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        alpha = p.chihat1 / x * np.exp(-3.0 * x / width)
        ch = p.chihat0 + x
        g = p.A / ch + alpha
        dg = -p.A / ch**2 - alpha * (1.0 / x + 3.0 / width)
    return g, dg


def _initial_guess(log_rate: np.ndarray, p: _Constants) -> np.ndarray:
    """Root of ``A/(chihat0 + x) + chihat1/x = L`` (alpha_eff without its exponential)."""
    b = log_rate * p.chihat0 - p.A - p.chihat1
    disc = b * b + 4.0 * log_rate * p.chihat1 * p.chihat0
    return (-b + np.sqrt(disc)) / (2.0 * log_rate)


def _invert(log_rate: np.ndarray, p: _Constants) -> np.ndarray:
    """Solve ``g(chihat0 + x) = log_rate`` for x > 0 (log_rate > 0), to ~1e-15.

    Safeguarded Newton in ``z = ln x`` on ``F(z) = ln g - ln L``, which is
    close to linear in z where either term of g dominates (slope -1 at both
    ends) and decreases monotonically: a step that leaves the bracket, or
    does not halve the step before last, is a bisection instead (as in
    ``rtsafe``), so every root converges within the iteration bound.
    """
    target = np.log(log_rate)
    z = np.log(_initial_guess(log_rate, p))
    lo = np.full_like(z, _Z_RANGE[0])
    hi = np.full_like(z, _Z_RANGE[1])
    z = np.clip(z, lo, hi)
    old_step = np.full_like(z, _Z_RANGE[1] - _Z_RANGE[0])
    step = old_step.copy()
    # Each root iterates until its own step is below 1e-15 (as the compiled
    # kernel's scalar iteration does); the converged ones drop out.
    active = np.arange(z.size)
    for _ in range(_NEWTON_ITERATIONS):
        za, lo_a, hi_a, old_a, step_a = z[active], lo[active], hi[active], old_step[active], step[active]
        x = np.exp(za)
        g, dg = _g(x, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.log(g) - target[active]
            newton = -f * g / (dg * x)
        # F decreases with z: F > 0 means the root lies at larger z.
        lo_a = np.where(f > 0.0, za, lo_a)
        hi_a = np.where(f <= 0.0, za, hi_a)
        z_newton = za + newton
        slow = np.abs(newton) > 0.5 * np.abs(old_a)
        bisect = (z_newton <= lo_a) | (z_newton >= hi_a) | ~np.isfinite(z_newton) | slow
        z_new = np.where(bisect, 0.5 * (lo_a + hi_a), z_newton)
        z_new = np.where(f == 0.0, za, z_new)
        old_a, step_a = step_a, z_new - za
        z[active], lo[active], hi[active], old_step[active], step[active] = z_new, lo_a, hi_a, old_a, step_a
        going = ~(np.abs(step_a) <= 1e-15 * np.maximum(1.0, np.abs(z_new)))
        active = active[going]
        if not active.size:
            break
    return np.exp(z)


def _exact_excess(log_rate: np.ndarray, p: _Constants) -> tuple[np.ndarray, np.ndarray]:
    """``x = chihat - chihat0`` and ``dz/du = L / (g'(chihat) x)`` by Newton (L > 0)."""
    x = _invert(log_rate, p)
    _, dg = _g(x, p)
    return x, log_rate / (dg * x)
