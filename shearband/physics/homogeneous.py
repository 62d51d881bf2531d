"""The homogeneous (0D) steady state of the paper, at an imposed rate q.

Solves ``eq:X_ss2`` together with ``eq:q_s2`` for ``chi_ss`` and ``s/p``::

    chi_ss = (Gamma chihat(q) + (xi + rho) theta) / (Gamma + xi + rho)     eq:X_ss2
    q      = 4 eps0 exp(-1/chi_ss) C0 [T(s, chi_ss) - m_eq(s, chi_ss)]    eq:q_s2

then ``V/V0`` by ``eq:V4``.  For each q, chi runs over ``[theta, chihat(q)]``
(above the compactivity whose capacity is q); at each chi the stress that
carries q is found (q rises monotonically with s), and with it

    Gamma = (s/s0) q / (eps0 Lambda(chi))                                   eq:q_s

(not ``2 (s/s0) C0 (T - m)``, which is rounding noise just above the jammed
yield stress once q is below about 1e-16), ``xi(Gamma)`` and the scaled residual

    r(chi) = R / (Gamma + xi + rho) = (chihat - chi) - g (chihat - theta),
    R = Gamma (chihat - chi) - (xi + rho)(chi - theta),  g = (xi + rho) / (Gamma + xi + rho),

of order one at every rate, where R itself scales with q and underflows.
r is positive at the compact end and ``<= 0`` at ``chi = chihat``.  Every
sign change of r on a grid of ``_GRID`` compactivities is a steady state,
refined by the Illinois method to 2 ulps; a grid point where r is exactly 0
is one by itself (``chi_ss = chihat`` when ``xi + rho`` vanishes,
``chi_ss = theta`` when Gamma underflows against rho).  A root is stable when
r falls through it.  Everything is vectorized over q.

Accuracy (tests/physics/test_homogeneous_slow.py, against a 60-digit
reference): chi_ss, s/p and Gamma to 2e-14 relative for every q in
``[1e-300, q0)``, limited by the chihat table (1e-13 in ``chihat - chihat0``);
Gamma below the smallest normal double (tapping, q < ~1e-154) is subnormal or 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Parameters
from .rheology import frictional_noise, local_state, max_plastic_rate, stz_density, yield_stress
from .vft import chihat
from .volume import volume

_GRID = 192
#: The slowest rate the steady state is solved at (and tested at): ``[SLOWEST_RATE, q0)``.
SLOWEST_RATE = 1e-300


def stress_for_rate(q: np.ndarray, chi: np.ndarray, p: Parameters) -> np.ndarray:
    """The stress s > 0 at which ``q(s, chi) = q`` (NaN if q >= 2 eps0 C0 Lambda).

    Safeguarded Newton on the monotone ``q(s)``, bracketed between the yield
    stress (rho = 0) or 0 (rho > 0) and a stress found by doubling; each
    entry stops when its Newton step is below 2 ulps.
    """
    q, chi = np.broadcast_arrays(np.asarray(q, float), np.asarray(chi, float))
    q, chi = q.copy(), chi.copy()
    q_max = max_plastic_rate(chi, p)
    reachable = q < q_max
    lo = yield_stress(chi, p) if p.rho == 0.0 else np.zeros_like(chi)
    hi = np.maximum(2.0 * lo, p.s0)
    for _ in range(200):
        short = reachable & (local_state(hi, chi, p).q < q)
        if not np.any(short):
            break
        lo = np.where(short, hi, lo)
        hi = np.where(short, 2.0 * hi, hi)
    # Start from the saturated-drive estimate q = q_max (1 - s0/s).
    with np.errstate(divide="ignore", invalid="ignore"):
        s = p.s0 / (1.0 - q / q_max)
    s = np.where((s > lo) & (s < hi), s, 0.5 * (lo + hi))
    # Newton's step is the convergence test: once it is below 2 ulps the
    # entry is frozen, so each root is independent of the rest of the batch,
    # and rounding noise in f near the root cannot throw it out of its
    # bracket into bisections.
    done = ~reachable
    for _ in range(200):
        st = local_state(s, chi, p)
        f = st.q - q
        lo = np.where(f < 0.0, s, lo)
        hi = np.where(f > 0.0, s, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = f / st.dq_ds
        s_newton = s - step
        small = (np.abs(step) <= 2.0 * np.spacing(s)) | (f == 0.0)
        # or the bracket has closed to 4 ulps around s: where q(s) is flat to
        # rounding (just above the jammed yield stress, q ~ 1e-300) Newton's step,
        # noise in f over the slope, stays above 2 ulps while s no longer moves;
        # s is then kept (the noisy step could leave the bracket)
        closed = hi - lo <= 4.0 * np.spacing(s)
        converged = small | closed
        bad = ~np.isfinite(s_newton) | (s_newton <= lo) | (s_newton >= hi)
        s_new = np.where(bad & ~converged, 0.5 * (lo + hi), s_newton)
        s_new = np.where(closed & ~small, s, s_new)
        s = np.where(done | (f == 0.0), s, s_new)
        done |= converged
        if np.all(done):
            break
    return np.where(reachable, s, np.nan)


def mechanical_noise_at_rate(q: np.ndarray, s: np.ndarray, chi: np.ndarray, p: Parameters) -> np.ndarray:
    """``Gamma = (s/s0) q / (eps0 Lambda)``: ``eq:q_s`` solved for Gamma at an imposed rate.

    The same Gamma as ``2 (s/s0) C0 (T - m)`` at ``s = s(q, chi)``, but
    computed from the imposed q and the stress, both known to a few ulps,
    instead of from ``T - m``.  Just above the jammed yield stress ``T - m``
    is a difference of two numbers of about 1e-3 and carries an absolute
    rounding error of about 1e-19: below ``q ~ 1e-16`` it is noise, while
    this product keeps its relative accuracy down to the smallest rate.
    """
    return (s / p.s0) * (q / (p.eps0 * stz_density(chi)))


def _balance(
    q: np.ndarray, chi: np.ndarray, ch: np.ndarray, p: Parameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``r = R / (Gamma + xi + rho)`` at fixed q, with Gamma, xi and the stress.

    ``R = Gamma (chihat - chi) - (xi + rho)(chi - theta)`` divided by the
    positive ``Gamma + xi + rho`` is ``r = (chihat - chi) - g (chihat - theta)``
    with ``g = (xi + rho)/(Gamma + xi + rho)`` in [0, 1]: the same signs and
    roots, of order one at every rate (R itself scales with q, and underflows
    as q -> 0).  Its root is ``eq:X_ss2``, ``chi = chihat - g (chihat - theta)``.
    """
    s = stress_for_rate(q, chi, p)
    gamma = mechanical_noise_at_rate(q, s, chi, p)
    xi = frictional_noise(gamma, p)
    noise = xi + p.rho
    total = gamma + noise
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.where(total > 0.0, noise / np.where(total > 0.0, total, 1.0), 0.0)
    # NaN where no stress carries q (q at or above the capacity of chi)
    r = np.where(np.isnan(s), np.nan, (ch - chi) - g * (ch - p.theta))
    return r, s, gamma, xi


def _illinois(
    q: np.ndarray,
    ch: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    p: Parameters,
) -> np.ndarray:
    """Refine bracketed roots of r(chi) by the Illinois (modified regula falsi) method.

    Each root stops when its bracket is within 2 ulps or r is exactly 0.
    """
    converged = np.zeros(np.shape(b), bool)
    for _ in range(200):
        c = b - fb * (b - a) / (fb - fa)
        c = np.where((c > np.minimum(a, b)) & (c < np.maximum(a, b)), c, 0.5 * (a + b))
        fc = _balance(q, c, ch, p)[0]
        keep = np.sign(fc) == np.sign(fb)
        # a converged root stays put: each result is independent of the others
        fa = np.where(converged, fa, np.where(keep, 0.5 * fa, fb))
        a = np.where(converged, a, np.where(keep, a, b))
        b, fb = np.where(converged, b, c), np.where(converged, fb, fc)
        converged |= (np.abs(b - a) <= 2.0 * np.spacing(np.abs(b))) | (fb == 0.0)
        if np.all(converged):
            break
    return b


@dataclass(frozen=True)
class SteadyState:
    """One homogeneous steady state at rate ``q``."""

    q: float
    chi_ss: float
    s_over_p: float
    gamma: float
    xi: float
    chihat: float
    v_over_v0: float
    stable: bool


def steady_states(q: np.ndarray | float, p: Parameters) -> list[list[SteadyState]]:
    """All homogeneous steady states for each rate in ``q`` (``SLOWEST_RATE <= q < q0``).

    Returns one list per q, ordered by chi; usually it holds one state.
    Raises ``ValueError`` for q outside ``[SLOWEST_RATE, q0)``.
    """
    q = np.atleast_1d(np.asarray(q, dtype=float))
    slow = ~(q >= SLOWEST_RATE)
    if np.any(slow):
        raise ValueError(f"the steady state is solved for q >= {SLOWEST_RATE:g}, got q = {q[slow][0]!r}")
    ch = chihat(q, p)
    chi_min = 1.0 / np.log(4.0 * p.eps0 * p.C0 / q)  # q = max rate at chi_min
    lo = np.maximum(p.theta, chi_min + 1e-9 * (ch - chi_min))
    frac = np.linspace(0.0, 1.0, _GRID)
    grid = lo[:, None] + (ch - lo)[:, None] * frac[None, :]
    grid[:, -1] = ch  # exactly: the noiseless root chi_ss = chihat lies there
    big_q = np.broadcast_to(q[:, None], grid.shape)
    big_ch = np.broadcast_to(ch[:, None], grid.shape)
    r = _balance(big_q, grid, big_ch, p)[0]
    # Brackets: a strict sign change between neighbouring grid points.
    change = r[:, :-1] * r[:, 1:] < 0.0
    iq, ic = np.nonzero(change)
    roots = _illinois(q[iq], ch[iq], grid[iq, ic], grid[iq, ic + 1], r[iq, ic], r[iq, ic + 1], p)
    falling = r[iq, ic] > 0.0
    # A grid point where r is exactly 0 is a root by itself: chi = chihat when
    # xi + rho vanishes (noiseless flow), chi = theta when Gamma underflows
    # against rho (tapping at the slowest rates).  The neighbours say whether
    # r crosses there (a missing neighbour at an end mirrors the other one).
    zq, zc = np.nonzero(r == 0.0)
    before = np.where(zc > 0, r[zq, np.maximum(zc - 1, 0)], -r[zq, np.minimum(zc + 1, _GRID - 1)])
    after = np.where(zc < _GRID - 1, r[zq, np.minimum(zc + 1, _GRID - 1)], -before)
    crossing = (before * after < 0.0) | ((before == 0.0) != (after == 0.0))
    zq, zc, before, after = zq[crossing], zc[crossing], before[crossing], after[crossing]
    iq = np.concatenate([iq, zq])
    roots = np.concatenate([roots, grid[zq, zc]])
    falling = np.concatenate([falling, (before > 0.0) | (after < 0.0)])
    _, s_root, gamma_root, xi_root = _balance(q[iq], roots, ch[iq], p)
    v = volume(roots, p)
    out: list[list[SteadyState]] = [[] for _ in q]
    for k in np.argsort(roots, kind="stable"):
        i = iq[k]
        out[i].append(
            SteadyState(
                q=float(q[i]),
                chi_ss=float(roots[k]),
                s_over_p=float(s_root[k]),
                gamma=float(gamma_root[k]),
                xi=float(xi_root[k]),
                chihat=float(ch[i]),
                v_over_v0=float(v[k]),
                stable=bool(falling[k]),
            )
        )
    return out


def steady_state(q: float, p: Parameters) -> SteadyState:
    """The stable steady state at q (the most dilated one if several are stable)."""
    states = [s for s in steady_states(q, p)[0] if s.stable]
    if not states:
        raise ValueError(f"no stable homogeneous steady state at q = {q!r}")
    return states[-1]
