"""The readable numpy reference of the per-cell physics, which the compiled path is held against.

The vectorized numpy functions of the rheology (``eq:Lambda_eq`` .. ``eq:xi``,
both branches of ``eq:m_eq``), the source with ``w = 1/chihat``, the inversion
of ``eq:vft`` (the table read in numpy, Newton's method in ``z = ln x``) and
``eq:V4``, as the package had them before its one compiled formulation
(:mod:`shearband.physics.cell`).  Tests only: the package never imports it.
The same expressions in the same order, so the two agree to rounding (numpy's
vectorized ``exp, log, tanh`` and the C library's round differently in the
last place).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol, overload

import numpy as np

from shearband.physics.chihat_table import ChihatTable, chihat_table
from shearband.physics.params import Parameters

ArrayLike = np.ndarray | float


# --- the table, read in numpy ----------------------------------------------------
def table_covers(table: ChihatTable, u: np.ndarray) -> np.ndarray:
    """Where the interpolant holds: u in ``[u_lo, u_hi]`` outside the ``exact`` segments."""
    inside = (u >= table.u_lo) & (u <= table.u_hi)
    j = ((np.where(inside, u, table.u_lo) - table.u_lo) * (1.0 / table.seg_width)).astype(np.intp)
    return inside & ~table.exact[j]


def table_evaluate(table: ChihatTable, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``z(u)`` and ``dz/du`` of the interpolant for u in ``[u_lo, u_hi]``."""
    j = ((u - table.u_lo) * (1.0 / table.seg_width)).astype(np.intp)
    k = (u * table.seg_scale[j] + table.seg_base[j]).astype(np.intp)
    row = table.rows[k]
    d = u - row[..., 0]
    z = row[..., 1] + d * (row[..., 2] + d * (row[..., 3] + d * row[..., 4]))
    dz = row[..., 2] + d * (row[..., 5] + d * row[..., 6])
    return z, dz


# --- the inversion of eq:vft by Newton's method ----------------------------------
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


# --- the rheology: eq:Lambda_eq .. eq:xi ------------------------------------------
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


def _drive(
    s: ArrayLike, chi: ArrayLike, p: Parameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``sign(s)``, ``Lambda``, ``x = eps0 |s| / (epsZ chi)``, ``T = tanh(x)``, ``u = |s|/s0``."""
    s = np.asarray(s, dtype=float)
    chi = np.asarray(chi, dtype=float)
    a = np.abs(s)
    x = p.eps0 * a / (p.epsZ * chi)
    return np.sign(s), stz_density(chi), x, np.tanh(x), a / p.s0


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


# --- the source -------------------------------------------------------------------
@dataclass(frozen=True)
class SourceTerms:
    """The source, its derivatives, and the local state it came from.

    ``chihat`` is ``1/w``: ``inf`` in cells at or past q0.
    """

    value: np.ndarray
    d_chi: np.ndarray
    d_s: np.ndarray
    chihat: np.ndarray
    local: LocalState


def steady_balance(gamma, chihat_value, xi, chi, p: Parameters):
    """The bracket ``Gamma (chihat - chi) - (xi + rho)(chi - theta)`` of the source."""
    return gamma * (chihat_value - chi) - (xi + p.rho) * (chi - p.theta)


def _fraction(
    gamma: np.ndarray, xi: np.ndarray, chi: np.ndarray, w: np.ndarray, p: Parameters
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``xi + rho``, ``N = Gamma (1 - chi w) - (xi + rho)(chi - theta) w`` and ``D = 1 - theta w``."""
    noise = xi + p.rho
    num = gamma * (1.0 - chi * w) - noise * (chi - p.theta) * w
    return noise, num, 1.0 - p.theta * w


def chi_source(s: np.ndarray | float, chi: np.ndarray, p: Parameters) -> SourceTerms:
    """Evaluate the source and its partial derivatives in chi and s, at any rate.

    With ``N = Gamma (1 - chi w) - (xi + rho)(chi - theta) w`` and
    ``D = 1 - theta w``::

        S      = eps0 Lambda N / D
        dS/dx  = eps0 [Lambda_x N / D + Lambda (N_x D - N D_x) / D^2],     D_x = -theta w_x
        N_x    = Gamma_x [1 - chi w - xi' (chi - theta) w]
                 - [Gamma chi + (xi + rho)(chi - theta)] w_x
                 - [x == chi] (Gamma + xi + rho) w
        w_x    = (dw / d ln q) q_x / q
    """
    chi = np.asarray(chi, dtype=float)
    st = local_state(s, chi, p)
    w, dw_dlnq = reciprocal_chihat_flow(st.q, p)
    safe_q = np.where(st.q != 0.0, st.q, 1.0)
    dw_dq = np.where(st.q != 0.0, dw_dlnq / safe_q, 0.0)
    dw_dchi = dw_dq * st.dq_dchi
    dw_ds = dw_dq * st.dq_ds
    noise, num, den = _fraction(st.gamma, st.xi, chi, w, p)
    rate = p.eps0 * st.lam
    value = rate * num / den
    dgamma_factor = 1.0 - chi * w - st.dxi_dgamma * (chi - p.theta) * w
    dw_factor = st.gamma * chi + noise * (chi - p.theta)
    dnum_dchi = st.dgamma_dchi * dgamma_factor - dw_factor * dw_dchi - (st.gamma + noise) * w
    dnum_ds = st.dgamma_ds * dgamma_factor - dw_factor * dw_ds
    d_chi = p.eps0 * st.lam / chi**2 * num / den + rate * (dnum_dchi * den + num * p.theta * dw_dchi) / den**2
    d_s = rate * (dnum_ds * den + num * p.theta * dw_ds) / den**2
    with np.errstate(divide="ignore"):
        ch = 1.0 / w
    return SourceTerms(value=value, d_chi=d_chi, d_s=d_s, chihat=ch, local=st)


# --- eq:vft and chihat(q) ----------------------------------------------------------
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
        z, dz = table_evaluate(table, u)
        return np.exp(z), dz
    inside = table_covers(table, u)
    z, dz = table_evaluate(table, np.where(inside, u, table.u_lo))
    x = np.exp(z)
    out = ~inside
    x[out], dz[out] = _exact_excess(log_rate[out], p)
    return x, dz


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


# --- eq:V4 ------------------------------------------------------------------------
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
