"""The local physics of one cell, written once and compiled (numba, :mod:`shearband.physics.jit`).

Scalar functions, inlined where they are called, that every path composes:
the layer kernel (:mod:`shearband.model.kernel`) cell by cell, and
:func:`cell_pass` over arrays for everything else (:mod:`shearband.physics.arrays`).
Stress in units of p, rates in 1/tau; the rheology is odd in s.  Equations
(labels of Lieou et al. 2014; ``docs/model.md``)::

    rheology        Lambda = 2 exp(-1/chi)                              eq:Lambda_eq
                    T = tanh(eps0 s / (epsZ chi))                       eq:Ts
                    m = 2T / (b + sqrt(b^2 - 4uT)), u = s/s0,           eq:m_eq
                        b = 1 + uT + rho/2C0 (rho = 0: m = T below yield, 1/u above)
                    Gamma = 2 u C0 (T - m),  q = 2 eps0 Lambda C0 (T - m)  eq:Gamma, eq:q_s
                    xi = xi0 tanh(beta Gamma^2)                         eq:xi
    yield_stress    (s/s0) T(s) = 1                                     (rho = 0)
    vft_g           g(chihat) = A/chihat + alpha_eff(chihat) = ln(q0/q)   eq:vft
    excess          x = chihat - chihat0: the table, or Newton in ln x
    reciprocal_chihat  w = 1/chihat(|q|): 0 at and past q0, 1/chihat0 at q = 0
    source          S = eps0 Lambda [Gamma (1 - chi w) - (xi + rho)(chi - theta) w] / (1 - theta w)
                    (eq:X_ss2's entropy balance with A = B/(chihat - theta), B = eps0 Lambda)
    wall_cell       overburden: q = R q_loc(s/P, chi), S = R S_loc; d/dchi times R, d/ds times R/P
    volume          V/V0 = 1 - eta^2 eps_a + eps1 (chi - chihat0),  eta = tanh(2 eta eps_a/(epsZ chi))
                                                                        eq:V4, eq:eta_eq

Every derivative the implicit solvers need comes with its value.  The
scalar constants travel as one float vector (:func:`constants`, indexed by
the names below), the chihat table as its arrays.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .jit import get_num_threads, jit, prange, set_num_threads
from .params import Parameters

# Indices of the constants vector.
S0, C0, XI0, BETA, CHIHAT0, CHIHAT1, CHIHATA, A, Q0, LOG_Q0 = range(10)
EPS0, EPSZ, RHO, THETA, FRICTIONAL, U_LO, U_HI, INV_SEG_WIDTH = range(10, 18)
EPS1, EPS_A, CHI_C, MISALIGNED = range(18, 22)
SIZE = 22

#: Range of ``u = ln ln(q0/q)`` the chihat table covers, and its number of equal segments.
TABLE_U_RANGE = (-37.0, float(np.log(760.0)))
TABLE_SEGMENTS = 64
#: Bracket of ``z = ln(chihat - chihat0)`` the Newton inversion searches (x from 1e-326 to 5e21).
Z_RANGE = (-750.0, 50.0)
#: Iterations of the inversion: ~60 bisections span the bracket to 1e-15, Newton needs a few.
NEWTON_ITERATIONS = 200

# What cell_pass computes (``mode``) and the rows of its output.
RHEOLOGY, SOURCE, INVERT, NEWTON, YIELD, NOISE, VFT, VOLUME, LAYER = range(9)
LAM, T, M, Q, DQ_DS, DQ_DCHI, GAMMA, DGAMMA_DS, DGAMMA_DCHI, XI, DXI, CAPACITY = range(12)  # RHEOLOGY
VALUE, D_CHI, D_S, W = range(12, 16)  # and these four: SOURCE
INV_L, INV_X, INV_DZ, INV_W, INV_DW, INV_CH, INV_DCH, INV_DCH_DQ = range(8)  # INVERT
NEWTON_X, NEWTON_DZ = range(2)  # NEWTON
YIELD_S = 0  # YIELD
NOISE_XI, NOISE_DXI = range(2)  # NOISE
VFT_G, VFT_DG = range(2)  # VFT
VOLUME_ETA, VOLUME_V = range(2)  # VOLUME
#: Rows of each mode's output.
ROWS = {RHEOLOGY: 12, SOURCE: 16, INVERT: 8, NEWTON: 2, YIELD: 1, NOISE: 2, VFT: 2, VOLUME: 2, LAYER: 16}
#: The rows a ``LAYER`` pass fills (those of ``SOURCE`` the layer kernel's face pass reads).
LAYER_ROWS = (Q, DQ_DS, DQ_DCHI, VALUE, D_CHI, D_S)

_inline = jit(inline="always", error_model="numpy")
_jit = jit(error_model="numpy", nogil=True)


@lru_cache(maxsize=64)
def constants(p: Parameters) -> np.ndarray:
    """The scalar inputs of the cell functions for ``p`` (read-only, cached per Parameters)."""
    return _vector(
        {
            S0: p.s0, C0: p.C0, XI0: p.xi0, BETA: p.beta,
            CHIHAT0: p.chihat0, CHIHAT1: p.chihat1, CHIHATA: p.chihatA, A: p.A,
            Q0: p.q0, LOG_Q0: np.log(p.q0),
            EPS0: p.eps0, EPSZ: p.epsZ, RHO: p.rho, THETA: p.theta,
            FRICTIONAL: 1.0 if p.frictional else 0.0,
            EPS1: p.eps1, EPS_A: p.eps_a, CHI_C: p.chi_c, MISALIGNED: 1.0 if p.misalignment else 0.0,
        }
    )  # fmt: skip


def vft_constants(chihat0: float, chihat1: float, chihatA: float, A_: float) -> np.ndarray:
    """The constants of ``eq:vft`` alone (what :func:`excess_newton` reads), the rest NaN."""
    return _vector({CHIHAT0: chihat0, CHIHAT1: chihat1, CHIHATA: chihatA, A: A_})


def _vector(values: dict[int, float]) -> np.ndarray:
    c = np.full(SIZE, np.nan)
    for k, v in values.items():
        c[k] = v
    u_lo, u_hi = TABLE_U_RANGE
    c[U_LO], c[U_HI], c[INV_SEG_WIDTH] = u_lo, u_hi, 1.0 / ((u_hi - u_lo) / TABLE_SEGMENTS)
    c.flags.writeable = False
    return c


def _frozen(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


#: The table arguments of a pass that reads no table: every segment ``exact`` (Newton everywhere).
NO_TABLE = (
    _frozen(np.zeros((1, 7))),
    _frozen(np.zeros(TABLE_SEGMENTS + 1)),
    _frozen(np.zeros(TABLE_SEGMENTS + 1)),
    _frozen(np.ones(TABLE_SEGMENTS + 1, dtype=bool)),
)
#: The argument of a pass that does not read it.
EMPTY = np.empty(0)


def column(x: np.ndarray) -> np.ndarray:
    """``x`` as the passes take their inputs: a contiguous, writable 1-D float array (copied if not)."""
    v = np.ascontiguousarray(np.ravel(x), dtype=float)
    return v if v.flags.writeable else v.copy()


def run(
    mode: int,
    c: np.ndarray,
    a: np.ndarray = EMPTY,
    b: np.ndarray = EMPTY,
    ratio: np.ndarray = EMPTY,
    root: np.ndarray = EMPTY,
    table: tuple[np.ndarray, ...] = NO_TABLE,
    threads: int = 1,
) -> np.ndarray:
    """:func:`cell_pass` of ``mode`` over the (1-D, :func:`column`) inputs: its ``ROWS[mode]`` rows
    (the rheology and the source on ``threads`` of numba's threads, :func:`cell_pass_threaded`)."""
    n = max(a.size, b.size)
    if mode == RHEOLOGY or mode == SOURCE or mode == LAYER:
        if ratio.size == 0:
            ratio = root = np.ones(n)
        if not a.size == b.size == ratio.size == root.size:
            raise ValueError(f"s, chi and the pressures differ in size: {a.size}, {b.size}, {ratio.size}")
    out = np.empty((ROWS[mode], n))
    if threads > 1 and (mode == RHEOLOGY or mode == SOURCE):
        if get_num_threads() != threads:
            set_num_threads(threads)
        cell_pass_threaded(mode, a, b, ratio, root, c, *table, out)
    else:
        cell_pass(mode, a, b, ratio, root, c, *table, out)
    return out


@_inline
def held(v: np.ndarray) -> tuple:
    """The constants vector as a tuple of its values: held in registers through a pass, where
    array reads would be repeated after every store (numba cannot tell the arrays apart)."""
    return (
        v[0],
        v[1],
        v[2],
        v[3],
        v[4],
        v[5],
        v[6],
        v[7],
        v[8],
        v[9],
        v[10],
        v[11],
        v[12],
        v[13],
        v[14],
        v[15],
        v[16],
        v[17],
        v[18],
        v[19],
        v[20],
        v[21],
    )


@_inline
def signum(v: float) -> float:
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v  # 0 (of its sign) and NaN, as np.sign


@_inline
def noise(gamma: float, c: np.ndarray) -> tuple:
    """``xi = xi0 tanh(beta Gamma^2)`` and ``dxi/dGamma`` (``eq:xi``); zero for glass beads."""
    if c[FRICTIONAL] == 0.0:
        return 0.0, 0.0
    th = math.tanh(c[BETA] * gamma * gamma)
    return c[XI0] * th, c[XI0] * (1.0 - th * th) * 2.0 * c[BETA] * gamma


@_inline
def rheology(s: float, chi: float, c: np.ndarray) -> tuple:
    """The local state at ``(s, chi)``: ``Lambda, T, m, q, dq/ds, dq/dchi, Gamma, dGamma/ds,
    dGamma/dchi, xi, dxi/dGamma`` and the capacity ``2 eps0 C0 Lambda`` (``eq:Lambda_eq`` ..
    ``eq:xi``).

    With ``phi = T - m`` the root of ``eq:m_eq`` is written ``m = 2T / (b + R)``,
    ``R = sqrt(b^2 - 4uT)``, and ``phi = T (b + R - 2) / (b + R)`` with
    ``b + R - 2 = 4r / (R - b + 2)`` (``r = rho/2C0``) where ``b < 2``, so no
    digits are lost where T and m nearly agree.  With rho = 0 it is the yield
    branch: ``m = T`` below yield (``phi = 0`` exactly), ``m = 1/u`` above, where
    ``phi = (u - 1)/u - 2/(exp(2x) + 1)`` keeps its digits just above yield.
    """
    sign = signum(s)
    a = abs(s)
    lam = 2.0 * math.exp(-1.0 / chi)
    x = c[EPS0] * a / (c[EPSZ] * chi)
    t = math.tanh(x)
    sech2 = 1.0 - t * t
    dt_ds = sech2 * c[EPS0] / (c[EPSZ] * chi)
    dt_dchi = -sech2 * x / chi
    u = a / c[S0]
    if c[RHO] == 0.0:  # the yield branch of m_eq
        if u * t >= 1.0:
            m = 1.0 / u
            phi = (u - 1.0) / u - 2.0 / (math.exp(2.0 * x) + 1.0)
            dm_dt = 0.0
            dm_du = -1.0 / u**2
        else:
            m, phi, dm_dt, dm_du = t, 0.0, 1.0, 0.0
    else:
        r = c[RHO] / (2.0 * c[C0])
        b = 1.0 + u * t + r
        root = math.sqrt((1.0 - u * t + r) ** 2 + 4.0 * r * u * t)  # = sqrt(b^2 - 4uT), no cancellation
        den = b + root
        m = 2.0 * t / den
        excess = b - 2.0 + root if b >= 2.0 else 4.0 * r / (root - b + 2.0)
        phi = t * excess / den
        droot_dt = u * (b - 2.0) / root
        droot_du = t * (b - 2.0) / root
        dm_dt = (2.0 * den - 2.0 * t * (u + droot_dt)) / den**2
        dm_du = -2.0 * t * (t + droot_du) / den**2
    dphi_ds = dt_ds * (1.0 - dm_dt) - dm_du / c[S0]
    dphi_dchi = dt_dchi * (1.0 - dm_dt)
    rate = 2.0 * c[EPS0] * c[C0]
    q = rate * lam * phi
    dq_ds = rate * lam * dphi_ds
    dq_dchi = rate * (lam / chi**2 * phi + lam * dphi_dchi)
    gamma = 2.0 * c[C0] * u * phi
    dgamma_ds = 2.0 * c[C0] * (phi / c[S0] + u * dphi_ds) * sign
    dgamma_dchi = 2.0 * c[C0] * u * dphi_dchi
    xi, dxi = noise(gamma, c)
    return (
        lam,
        sign * t,
        sign * m,
        sign * q,
        dq_ds,
        sign * dq_dchi,
        gamma,
        dgamma_ds,
        dgamma_dchi,
        xi,
        dxi,
        rate * lam,
    )


@_inline
def yield_stress(chi: float, c: np.ndarray) -> float:
    """The yield stress of the jammed (rho = 0) material, ``(s/s0) T(s) = 1``, by Newton from ``s0``:
    ``s T(s)`` is increasing and concave past its inflection, so the iterates rise to the root."""
    k = c[EPS0] / (c[EPSZ] * chi)
    s = c[S0]
    for _ in range(100):
        t = math.tanh(k * s)
        f = s * t - c[S0]
        df = t + s * k * (1.0 - t * t)
        step = f / df
        s = s - step
        if abs(step) <= 1e-15 * s:
            break
    return s


@_inline
def vft_g(x: float, c: np.ndarray) -> tuple:
    """``g`` and ``dg/dchihat`` of ``eq:vft`` at ``x = chihat - chihat0``."""
    width = c[CHIHATA] - c[CHIHAT0]
    alpha = c[CHIHAT1] / x * math.exp(-3.0 * x / width)
    ch = c[CHIHAT0] + x
    return c[A] / ch + alpha, -c[A] / ch**2 - alpha * (1.0 / x + 3.0 / width)


@_jit
def excess_newton(lr: float, c: np.ndarray) -> tuple:
    """``x = chihat - chihat0`` and ``dz/du`` for one ``L = ln(q0/q) > 0`` by Newton's method.

    ``g(chihat0 + x) = L`` is solved for ``z = ln x`` on ``F(z) = ln g - ln L``,
    close to linear in z where either term of g dominates (slope -1 at both
    ends) and decreasing: a step that leaves the bracket, or does not halve
    the step before last, is a bisection instead (as in ``rtsafe``), to
    about 1e-15.  The start is the root of ``A/(chihat0 + x) + chihat1/x = L``.
    """
    b = lr * c[CHIHAT0] - c[A] - c[CHIHAT1]
    guess = (-b + math.sqrt(b * b + 4.0 * lr * c[CHIHAT1] * c[CHIHAT0])) / (2.0 * lr)
    target = math.log(lr)
    lo, hi = Z_RANGE[0], Z_RANGE[1]
    z = min(max(math.log(guess), lo), hi)
    old_step = hi - lo
    step = old_step
    for _ in range(NEWTON_ITERATIONS):
        g, dg = vft_g(math.exp(z), c)
        f = math.log(g) - target
        newton = -f * g / (dg * math.exp(z))
        if f > 0.0:  # F decreases with z: the root lies at larger z
            lo = z
        elif f <= 0.0:
            hi = z
        z_newton = z + newton
        slow = abs(newton) > 0.5 * abs(old_step)
        if z_newton <= lo or z_newton >= hi or not math.isfinite(z_newton) or slow:
            z_new = 0.5 * (lo + hi)
        else:
            z_new = z_newton
        if f == 0.0:
            z_new = z
        old_step, step = step, z_new - z
        z = z_new
        if abs(step) <= 1e-15 * max(1.0, abs(z)):
            break
    x = math.exp(z)
    _, dg = vft_g(x, c)
    return x, lr / (dg * x)


@_inline
def log_rate(aq: float, c: np.ndarray) -> float:
    """``L = ln(q0/|q|)``, by ``log1p`` of the exact ``(q0 - |q|)/|q|`` near q0: positive below
    q0, 0 at q0, negative past it, ``+inf`` at q = 0, ``-inf`` at ``|q| = inf``; NaN stays NaN."""
    if aq > 0.0:
        lr = c[LOG_Q0] - math.log(aq)
    elif aq <= 0.0:
        lr = math.inf
    else:
        lr = math.nan
    if 0.5 * c[Q0] < aq < 2.0 * c[Q0]:
        lr = math.log1p((c[Q0] - aq) / aq)
    return lr


@_inline
def excess(
    lr: float, c: np.ndarray, rows: np.ndarray, seg_scale: np.ndarray, seg_base: np.ndarray, exact: np.ndarray
) -> tuple:
    """``x = chihat - chihat0`` and ``dz/du`` (``z = ln x``, ``u = ln L``) for a finite ``L > 0``: from
    the table (:mod:`shearband.physics.chihat_table`), by Newton where it does not hold."""
    u = math.log(lr)
    j = 0
    inside = u >= c[U_LO] and u <= c[U_HI]
    if inside:
        j = int((u - c[U_LO]) * c[INV_SEG_WIDTH])
        inside = not exact[j]
    if inside:
        k = min(int(u * seg_scale[j] + seg_base[j]), rows.shape[0] - 1)
        d = u - rows[k, 0]
        z = rows[k, 1] + d * (rows[k, 2] + d * (rows[k, 3] + d * rows[k, 4]))
        dz = rows[k, 2] + d * (rows[k, 5] + d * rows[k, 6])
        return math.exp(z), dz
    return excess_newton(lr, c)


@_inline
def _reciprocal(lr: float, x: float, dz: float, c: np.ndarray) -> tuple:
    """``w = 1/chihat`` and ``dw/dln|q| = w^2 x (dz/du) / L`` from the excess (``0 < L < inf``)."""
    w = 1.0 / (c[CHIHAT0] + x)
    return w, w * w * x * dz / lr


@_inline
def _reciprocal_limit(lr: float, c: np.ndarray) -> tuple:
    """``w`` and its slope where ``L`` is not finite and positive: q = 0, ``|q| >= q0``, NaN."""
    if lr > 0.0:
        return 1.0 / c[CHIHAT0], 0.0  # nothing flows: the limit chihat0
    if lr <= 0.0:
        return 0.0, 0.0  # at or past q0: no steady state
    return math.nan, math.nan


@_inline
def reciprocal_chihat(
    q: float, c: np.ndarray, rows: np.ndarray, seg_scale: np.ndarray, seg_base: np.ndarray, exact: np.ndarray
) -> tuple:
    """``w = 1/chihat(|q|)`` and ``dw/dln|q|`` at any rate (``w`` continuous at q0, with a kink)."""
    lr = log_rate(abs(q), c)
    if not (lr > 0.0 and lr < math.inf):
        return _reciprocal_limit(lr, c)
    x, dz = excess(lr, c, rows, seg_scale, seg_base, exact)
    return _reciprocal(lr, x, dz, c)


@_inline
def source(
    chi: float,
    lam: float,
    q: float,
    dq_ds: float,
    dq_dchi: float,
    gamma: float,
    dgamma_ds: float,
    dgamma_dchi: float,
    xi: float,
    dxi: float,
    w: float,
    dw_dlnq: float,
    c: np.ndarray,
) -> tuple:
    """The source ``S = eps0 Lambda N / D`` and ``dS/dchi``, ``dS/ds``, with
    ``N = Gamma (1 - chi w) - (xi + rho)(chi - theta) w``, ``D = 1 - theta w``::

        dS/dx = eps0 [Lambda_x N / D + Lambda (N_x D - N D_x) / D^2],   D_x = -theta w_x
        N_x   = Gamma_x [1 - chi w - xi' (chi - theta) w] - [Gamma chi + (xi + rho)(chi - theta)] w_x
                - [x == chi] (Gamma + xi + rho) w,                      w_x = (dw/dln q) q_x / q
    """
    dw_dq = dw_dlnq / q if q != 0.0 else 0.0
    dw_dchi = dw_dq * dq_dchi
    dw_ds = dw_dq * dq_ds
    theta = c[THETA]
    noise_rho = xi + c[RHO]
    num = gamma * (1.0 - chi * w) - noise_rho * (chi - theta) * w
    den = 1.0 - theta * w
    rate = c[EPS0] * lam
    dgamma_factor = 1.0 - chi * w - dxi * (chi - theta) * w
    dw_factor = gamma * chi + noise_rho * (chi - theta)
    dnum_dchi = dgamma_dchi * dgamma_factor - dw_factor * dw_dchi - (gamma + noise_rho) * w
    dnum_ds = dgamma_ds * dgamma_factor - dw_factor * dw_ds
    value = rate * num / den
    d_chi = c[EPS0] * lam / chi**2 * num / den + rate * (dnum_dchi * den + num * theta * dw_dchi) / den**2
    d_s = rate * (dnum_ds * den + num * theta * dw_ds) / den**2
    return value, d_chi, d_s


@_inline
def misalignment(chi: float, c: np.ndarray) -> float:
    """The non-negative root of ``eta = tanh(k eta)``, ``k = chi_c / chi`` (``eq:eta_eq``): Newton
    from eta = 1 (``eta - tanh(k eta)`` is convex on eta > 0); 0 where k <= 1 (chi >= chi_c)."""
    k = c[CHI_C] / chi
    if not k > 1.0:
        return 0.0
    eta = 1.0
    for _ in range(200):
        t = math.tanh(k * eta)
        step = (eta - t) / (1.0 - k * (1.0 - t * t))
        eta -= step
        if abs(step) <= 1e-15:
            break
    return eta


@_inline
def volume(chi: float, eta: float, c: np.ndarray) -> float:
    """``V/V0 = 1 - eta^2 eps_a + eps1 (chi - chihat0)`` (``eq:V4``; no eta term for glass beads)."""
    v = 1.0 + c[EPS1] * (chi - c[CHIHAT0])
    if c[MISALIGNED] != 0.0:
        v = v - eta**2 * c[EPS_A]
    return v


@_inline
def to_wall(ratio: float, root: float, local: tuple) -> tuple:
    """The rows of :func:`rheology` at pressure ``P = ratio`` (``R = root = sqrt(P)``) in wall
    units (``docs/model.md``, "Overburden"): ``q`` and ``dq/dchi`` take the factor ``R``, ``dq/ds``
    ``R/P``, ``dGamma/ds`` ``1/P``; ``Gamma``, ``xi``, ``Lambda``, ``T``, ``m`` stay local; the
    capacity takes ``R``."""
    return (
        local[LAM],
        local[T],
        local[M],
        root * local[Q],
        root * local[DQ_DS] / ratio,
        root * local[DQ_DCHI],
        local[GAMMA],
        local[DGAMMA_DS] / ratio,
        local[DGAMMA_DCHI],
        local[XI],
        local[DXI],
        root * local[CAPACITY],
    )


@_inline
def wall_rheology(s: float, chi: float, ratio: float, root: float, c: np.ndarray) -> tuple:
    """One cell at pressure ``P = ratio`` under the wall stress ``s``: its rheology sees ``s/P``,
    in wall units (:func:`to_wall`): the rows of :data:`RHEOLOGY`."""
    return to_wall(ratio, root, rheology(s / ratio, chi, c))


@_inline
def wall_cell(
    s: float,
    chi: float,
    ratio: float,
    root: float,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
) -> tuple:
    """:func:`wall_rheology` and the source, ``S = R S_loc`` with ``dS/dchi`` times ``R`` and
    ``dS/ds`` times ``R/P``, and ``w`` of the local rate: the rows of :data:`SOURCE`."""
    local = rheology(s / ratio, chi, c)
    lam, q, dq_ds, dq_dchi = local[LAM], local[Q], local[DQ_DS], local[DQ_DCHI]
    w, dw_dlnq = reciprocal_chihat(q, c, rows, seg_scale, seg_base, exact)
    value, d_chi, d_s = source(
        chi, lam, q, dq_ds, dq_dchi, local[GAMMA], local[DGAMMA_DS], local[DGAMMA_DCHI], local[XI], local[DXI], w,
        dw_dlnq, c,
    )  # fmt: skip
    return to_wall(ratio, root, local) + (root * value, root * d_chi, root * d_s / ratio, w)


@_inline
def _fill_rheology(
    i: int, s: np.ndarray, chi: np.ndarray, ratio: np.ndarray, root: np.ndarray, c: np.ndarray, out: np.ndarray
) -> None:
    """Column ``i`` of ``out``: :func:`wall_rheology` of cell ``i``."""
    (lam, t, m, q, dq_ds, dq_dchi, gamma, dgamma_ds, dgamma_dchi, xi, dxi, cap) = wall_rheology(
        s[i], chi[i], ratio[i], root[i], c
    )
    out[LAM, i], out[T, i], out[M, i], out[Q, i] = lam, t, m, q
    out[DQ_DS, i], out[DQ_DCHI, i], out[GAMMA, i], out[DGAMMA_DS, i] = dq_ds, dq_dchi, gamma, dgamma_ds
    out[DGAMMA_DCHI, i], out[XI, i], out[DXI, i], out[CAPACITY, i] = dgamma_dchi, xi, dxi, cap


@_inline
def _fill(
    i: int,
    all_rows: bool,
    s: np.ndarray,
    chi: np.ndarray,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    out: np.ndarray,
) -> None:
    """Column ``i`` of ``out``: :func:`wall_cell` of cell ``i`` (:data:`LAYER_ROWS` alone without
    ``all_rows``: the stores the layer kernel does not read cost it a tenth)."""
    (lam, t, m, q, dq_ds, dq_dchi, gamma, dgamma_ds, dgamma_dchi, xi, dxi, cap, value, d_chi, d_s, w) = wall_cell(
        s[i], chi[i], ratio[i], root[i], c, rows, seg_scale, seg_base, exact
    )
    out[Q, i], out[DQ_DS, i], out[DQ_DCHI, i] = q, dq_ds, dq_dchi
    out[VALUE, i], out[D_CHI, i], out[D_S, i] = value, d_chi, d_s
    if all_rows:
        out[LAM, i], out[T, i], out[M, i], out[GAMMA, i], out[DGAMMA_DS, i] = lam, t, m, gamma, dgamma_ds
        out[DGAMMA_DCHI, i], out[XI, i], out[DXI, i], out[CAPACITY, i], out[W, i] = dgamma_dchi, xi, dxi, cap, w


@_jit
def cell_pass(
    mode: int,
    a: np.ndarray,
    b: np.ndarray,
    ratio: np.ndarray,
    root: np.ndarray,
    constants: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (``ROWS[mode]`` rows, one column per entry of ``a`` or ``b``) on one thread.

    ``RHEOLOGY``, ``SOURCE``: :func:`wall_rheology`, :func:`wall_cell` at ``s = a``,
    ``chi = b``, pressures ``ratio``/``root``; ``LAYER``: ``SOURCE``'s :data:`LAYER_ROWS`.
    ``INVERT``: at the rates ``a``: ``L``, ``x``, ``dz/du``,
    ``dw/dln|q|``, ``chihat`` (``chihat0`` at q = 0, inf at and past q0),
    ``dchihat/dln|q|``, ``dchihat/dq`` and ``w`` (``exact`` all True: Newton
    everywhere).  ``NEWTON``: ``x`` and ``dz/du`` at ``L = a``.  ``YIELD``: the
    yield stress at ``chi = b``.  ``NOISE``: ``xi``, ``dxi/dGamma`` at ``Gamma = a``.
    ``VFT``: ``g``, ``dg/dchihat`` at ``chihat = a``.  ``VOLUME``: ``eta``, ``V/V0`` at ``chi = b``.
    """
    c = held(constants)
    if mode == RHEOLOGY:
        for i in range(b.size):
            _fill_rheology(i, a, b, ratio, root, c, out)
    elif mode == SOURCE or mode == LAYER:
        all_rows = mode == SOURCE
        for i in range(b.size):
            _fill(i, all_rows, a, b, ratio, root, c, rows, seg_scale, seg_base, exact, out)
    elif mode == INVERT:
        for i in range(a.size):
            q = a[i]
            lr = log_rate(abs(q), c)
            if lr > 0.0 and lr < math.inf:
                x, dz = excess(lr, c, rows, seg_scale, seg_base, exact)
                w, dw = _reciprocal(lr, x, dz, c)
                ch, dch, dch_dq = c[CHIHAT0] + x, -x * dz / lr, -x * dz / (lr * q)
            else:
                w, dw = _reciprocal_limit(lr, c)
                x, dz, dch, dch_dq = math.nan, math.nan, dw, dw
                ch = c[CHIHAT0] if lr > 0.0 else (math.inf if lr <= 0.0 else math.nan)
            out[INV_L, i], out[INV_X, i], out[INV_DZ, i], out[INV_W, i] = lr, x, dz, w
            out[INV_DW, i], out[INV_CH, i], out[INV_DCH, i], out[INV_DCH_DQ, i] = dw, ch, dch, dch_dq
    elif mode == NEWTON:
        for i in range(a.size):
            out[NEWTON_X, i], out[NEWTON_DZ, i] = excess_newton(a[i], c)
    elif mode == YIELD:
        for i in range(b.size):
            out[YIELD_S, i] = yield_stress(b[i], c)
    elif mode == NOISE:
        for i in range(a.size):
            out[NOISE_XI, i], out[NOISE_DXI, i] = noise(a[i], c)
    elif mode == VFT:
        for i in range(a.size):
            out[VFT_G, i], out[VFT_DG, i] = vft_g(a[i] - c[CHIHAT0], c)
    elif mode == VOLUME:
        for i in range(b.size):
            eta = misalignment(b[i], c)
            out[VOLUME_ETA, i], out[VOLUME_V, i] = eta, volume(b[i], eta, c)


@jit(error_model="numpy", nogil=True, parallel=True)
def cell_pass_threaded(
    mode: int,
    s: np.ndarray,
    chi: np.ndarray,
    ratio: np.ndarray,
    root: np.ndarray,
    constants: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`cell_pass` ``RHEOLOGY``/``SOURCE`` with the cells shared among numba's threads (each on
    its own: the numbers of one thread, to the last bit); compiled only where a run uses threads."""
    c = held(constants)
    if mode == SOURCE or mode == LAYER:
        all_rows = mode == SOURCE
        for i in prange(chi.size):
            _fill(i, all_rows, s, chi, ratio, root, c, rows, seg_scale, seg_base, exact, out)
    else:
        for i in prange(chi.size):
            _fill_rheology(i, s, chi, ratio, root, c, out)
