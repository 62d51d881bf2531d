"""The homogeneous (0D) steady state of the paper, at an imposed rate q.

Solves ``eq:X_ss2`` together with ``eq:q_s2`` for ``chi_ss`` and ``s/p``::

    chi_ss = (Gamma chihat(q) + (xi + rho) theta) / (Gamma + xi + rho)     eq:X_ss2
    q      = 4 eps0 exp(-1/chi_ss) C0 [T(s, chi_ss) - m_eq(s, chi_ss)]    eq:q_s2

then ``V/V0`` by ``eq:V4``.  For each q, chi runs over ``(theta, chihat(q)]``;
at each chi the stress that carries q is found (q rises monotonically with s),
which gives Gamma and the residual

    R(chi) = Gamma (chihat - chi) - (xi(Gamma) + rho)(chi - theta),

positive at the compact end and ``<= 0`` at ``chi = chihat``.  Every sign
change of R on a fine grid is a steady state, refined by bisection; a root
is stable when R falls through it.  Everything is vectorized over q.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Parameters
from .rheology import local_state, max_plastic_rate, yield_stress
from .source import steady_balance
from .vft import chihat
from .volume import volume

_GRID = 192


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
        converged = (np.abs(step) <= 2.0 * np.spacing(s)) | (f == 0.0)
        bad = ~np.isfinite(s_newton) | (s_newton <= lo) | (s_newton >= hi)
        s_new = np.where(bad & ~converged, 0.5 * (lo + hi), s_newton)
        s = np.where(done | (f == 0.0), s, s_new)
        done |= converged
        if np.all(done):
            break
    return np.where(reachable, s, np.nan)


def _residual(q: np.ndarray, chi: np.ndarray, ch: np.ndarray, p: Parameters):
    s = stress_for_rate(q, chi, p)
    st = local_state(s, chi, p)
    return steady_balance(st.gamma, ch, st.xi, chi, p), s, st


def _illinois(q, ch, a, b, fa, fb, p: Parameters) -> np.ndarray:
    """Refine bracketed roots of R(chi) by the Illinois (modified regula falsi) method."""
    converged = np.zeros(np.shape(b), bool)
    for _ in range(100):
        c = b - fb * (b - a) / (fb - fa)
        c = np.where((c > np.minimum(a, b)) & (c < np.maximum(a, b)), c, 0.5 * (a + b))
        fc, _, _ = _residual(q, c, ch, p)
        keep = np.sign(fc) == np.sign(fb)
        # a converged root stays put: each result is independent of the others
        fa = np.where(converged, fa, np.where(keep, 0.5 * fa, fb))
        a = np.where(converged, a, np.where(keep, a, b))
        b, fb = np.where(converged, b, c), np.where(converged, fb, fc)
        converged |= (np.abs(b - a) <= 1e-15 * np.abs(b)) | (fb == 0.0)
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
    """All homogeneous steady states for each rate in ``q`` (0 < q < q0).

    Returns one list per q, ordered by chi; usually it holds one state.
    """
    q = np.atleast_1d(np.asarray(q, dtype=float))
    ch = chihat(q, p)
    chi_min = 1.0 / np.log(4.0 * p.eps0 * p.C0 / q)  # q = max rate at chi_min
    lo = np.maximum(p.theta, chi_min + 1e-9 * (ch - chi_min))
    frac = np.linspace(0.0, 1.0, _GRID)
    grid = lo[:, None] + (ch - lo)[:, None] * frac[None, :]
    big_q = np.broadcast_to(q[:, None], grid.shape)
    big_ch = np.broadcast_to(ch[:, None], grid.shape)
    r, _, _ = _residual(big_q, grid, big_ch, p)
    # Brackets: a sign change between grid points; the right end is a root
    # by itself when xi + rho vanishes there (noiseless flow, chi_ss = chihat).
    sign = np.sign(r)
    change = sign[:, :-1] * sign[:, 1:] < 0.0
    iq, ic = np.nonzero(change)
    roots = _illinois(q[iq], ch[iq], grid[iq, ic], grid[iq, ic + 1], r[iq, ic], r[iq, ic + 1], p)
    falling = r[iq, ic] > 0.0
    exact_i = np.nonzero(r[:, -1] == 0.0)[0]
    iq = np.concatenate([iq, exact_i])
    roots = np.concatenate([roots, ch[exact_i]])
    falling = np.concatenate([falling, np.ones(exact_i.size, bool)])
    r_root, s_root, st = _residual(q[iq], roots, ch[iq], p)
    v = volume(roots, p)
    out: list[list[SteadyState]] = [[] for _ in q]
    for k in np.argsort(roots, kind="stable"):
        i = iq[k]
        out[i].append(
            SteadyState(
                q=float(q[i]),
                chi_ss=float(roots[k]),
                s_over_p=float(s_root[k]),
                gamma=float(st.gamma[k]),
                xi=float(st.xi[k]),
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
