"""The compiled layer kernel: the chi rows of ``F`` and the Jacobian blocks (a pass over the cells, one over the faces).

The same equations as the numpy reference, cell by cell, compiled by numba
(``@njit(cache=True)``): the local rheology of
:func:`~shearband.physics.rheology.local_state` (``eq:Lambda_eq`` .. ``eq:xi``,
both branches of ``m_eq``), ``w = 1/chihat(|q|)`` from the table of
:func:`~shearband.physics.chihat_table.chihat_table` (Newton's method where the table
does not hold, as :func:`~shearband.physics.vft.reciprocal_chihat_flow`),
the source of :func:`~shearband.physics.source.chi_source`, each cell at its
own pressure (:mod:`shearband.model.overburden`: ``q = R q_loc(s/P, chi)``,
``S = R S_loc``, ``d/dchi`` times ``R``, ``d/ds`` times ``R/P``), and the
face diffusivities, fluxes and their derivatives of
:meth:`~shearband.model.layer.LayerModel.rate_and_jacobian`.  The stress row
(the loading) and a manufactured forcing stay with the caller: the kernel
returns ``sum_i q_i``, ``dq_i/dchi_i`` and ``sum_i dq_i/ds`` for it.

Every expression keeps the reference's order of operations, so the two agree
to rounding: they differ only where numpy's vectorized ``exp, log, tanh``
and the C library's round differently in the last place, and in the order
of the layer sum ``<q>`` (sequential here, pairwise in numpy).

The scalar constants travel as one float vector (:func:`constants`, indexed
by the names below) and the table as its arrays, so the compiled functions
take plain floats and arrays only.  Importing this module imports numba; the
layer model falls back to the numpy reference where that fails.

Two passes: the cells, each on its own (on one thread, or shared among
numba's threads: :mod:`shearband.model.threads` picks by measured cost),
then the faces in order on one thread.  The per-cell functions are inlined
into the cell pass (``inline="always"``: 1.25x faster than calls, measured
at N = 3200 in ``docs/performance.md``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, get_num_threads, njit, prange, set_num_threads

from ..physics.chihat_table import ChihatTable, chihat_table
from ..physics.params import Parameters
from ..physics.vft_inversion import _NEWTON_ITERATIONS, _Z_RANGE

# Indices of the constants vector (compile-time constants in the kernel).
S0, C0, XI0, BETA, CHIHAT0, CHIHAT1, CHIHATA, A, Q0, LOG_Q0 = range(10)
EPS0, EPSZ, RHO, THETA, FRICTIONAL, SOURCE, DIFFUSIVITY, ELL2, HALF_ELL2, INV_DY2 = range(10, 20)
U_LO, U_HI, INV_SEG_WIDTH = range(20, 23)
SIZE = 23

_jit = njit(cache=True, error_model="numpy", nogil=True)
#: The per-cell functions, inlined where they are called (numba IR inlining).
_inline = njit(cache=True, error_model="numpy", nogil=True, inline="always")
#: The cells' pass on every thread numba has (``parallel=True``), for large layers.
_parallel_jit = njit(cache=True, error_model="numpy", nogil=True, parallel=True)


def threads() -> int:
    """How many threads the parallel cell pass has (``NUMBA_NUM_THREADS``, by default the cores)."""
    return int(get_num_threads())


def limit_threads(count: int) -> None:
    """Give the parallel cell pass at most ``count`` threads (at least one) from this thread on."""
    set_num_threads(max(1, min(int(count), int(config.NUMBA_NUM_THREADS))))  # type: ignore[attr-defined]


def constants(
    p: Parameters, ell: float, dy: float, source: bool, diffusivity: float | None, table: ChihatTable | None = None
) -> np.ndarray:
    """The kernel's scalar inputs: ``p``, the transport (``ell``, a constant ``D`` or NaN),
    ``1/dy^2``, the source switch and the table's range."""
    t = chihat_table(p) if table is None else table
    c = np.empty(SIZE)
    c[S0], c[C0], c[XI0], c[BETA] = p.s0, p.C0, p.xi0, p.beta
    c[CHIHAT0], c[CHIHAT1], c[CHIHATA], c[A] = p.chihat0, p.chihat1, p.chihatA, p.A
    c[Q0], c[LOG_Q0] = p.q0, np.log(p.q0)
    c[EPS0], c[EPSZ], c[RHO], c[THETA] = p.eps0, p.epsZ, p.rho, p.theta
    c[FRICTIONAL] = 1.0 if p.frictional else 0.0
    c[SOURCE] = 1.0 if source else 0.0
    c[DIFFUSIVITY] = np.nan if diffusivity is None else float(diffusivity)
    c[ELL2] = ell**2
    c[HALF_ELL2] = 0.5 * ell**2
    c[INV_DY2] = 1.0 / dy**2
    c[U_LO], c[U_HI], c[INV_SEG_WIDTH] = t.u_lo, t.u_hi, 1.0 / t.seg_width
    return c


@_inline
def _sign(v: float) -> float:
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return v  # 0 (of its sign) and NaN, as np.sign


@_inline
def _rheology(s: float, chi: float, c: np.ndarray) -> tuple:
    """``local_state`` at one cell: ``lam, q, dq/ds, dq/dchi, Gamma, dGamma/ds, dGamma/dchi, xi, dxi/dGamma``."""
    sign = _sign(s)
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
            phi = (u - 1.0) / u - 2.0 / (math.exp(2.0 * x) + 1.0)
            dm_dt = 0.0
            dm_du = -1.0 / u**2
        else:
            phi, dm_dt, dm_du = 0.0, 1.0, 0.0
    else:
        r = c[RHO] / (2.0 * c[C0])
        b = 1.0 + u * t + r
        root = math.sqrt((1.0 - u * t + r) ** 2 + 4.0 * r * u * t)
        den = b + root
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
    xi = 0.0
    dxi = 0.0
    if c[FRICTIONAL] != 0.0:
        th = math.tanh(c[BETA] * gamma * gamma)
        xi = c[XI0] * th
        dxi = c[XI0] * (1.0 - th * th) * 2.0 * c[BETA] * gamma
    return lam, sign * q, dq_ds, sign * dq_dchi, gamma, dgamma_ds, dgamma_dchi, xi, dxi


@_inline
def _g(x: float, c: np.ndarray) -> tuple:
    """``g`` and ``dg/dchihat`` of ``eq:vft`` at ``x = chihat - chihat0`` (vft_inversion._g)."""
    width = c[CHIHATA] - c[CHIHAT0]
    alpha = c[CHIHAT1] / x * math.exp(-3.0 * x / width)
    ch = c[CHIHAT0] + x
    return c[A] / ch + alpha, -c[A] / ch**2 - alpha * (1.0 / x + 3.0 / width)


@_jit
def _exact_excess(lr: float, c: np.ndarray) -> tuple:
    """``x`` and ``dz/du`` by the safeguarded Newton iteration of vft_inversion._invert, for one ``L > 0``."""
    b = lr * c[CHIHAT0] - c[A] - c[CHIHAT1]
    guess = (-b + math.sqrt(b * b + 4.0 * lr * c[CHIHAT1] * c[CHIHAT0])) / (2.0 * lr)
    target = math.log(lr)
    lo, hi = _Z_RANGE[0], _Z_RANGE[1]
    z = min(max(math.log(guess), lo), hi)
    old_step = hi - lo
    step = old_step
    for _ in range(_NEWTON_ITERATIONS):
        g, dg = _g(math.exp(z), c)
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
    _, dg = _g(x, c)
    return x, lr / (dg * x)


@_inline
def _reciprocal_chihat(
    q: float, c: np.ndarray, rows: np.ndarray, seg_scale: np.ndarray, seg_base: np.ndarray, exact: np.ndarray
) -> tuple:
    """``w = 1/chihat(|q|)`` and ``dw/dln|q|`` (vft.reciprocal_chihat_flow) at one cell."""
    aq = abs(q)
    if aq > 0.0:
        lr = c[LOG_Q0] - math.log(aq)
    elif aq <= 0.0:
        lr = math.inf
    else:
        lr = math.nan
    if 0.5 * c[Q0] < aq < 2.0 * c[Q0]:
        lr = math.log1p((c[Q0] - aq) / aq)
    if not (lr > 0.0 and lr < math.inf):
        if lr > 0.0:
            return 1.0 / c[CHIHAT0], 0.0  # nothing flows: the limit chihat0
        if lr <= 0.0:
            return 0.0, 0.0  # at or past q0: no steady state
        return math.nan, math.nan
    u = math.log(lr)
    inside = u >= c[U_LO] and u <= c[U_HI]
    if inside:
        j = int((u - c[U_LO]) * c[INV_SEG_WIDTH])
        inside = not exact[j]
    if inside:
        k = min(int(u * seg_scale[j] + seg_base[j]), rows.shape[0] - 1)
        d = u - rows[k, 0]
        z = rows[k, 1] + d * (rows[k, 2] + d * (rows[k, 3] + d * rows[k, 4]))
        dz = rows[k, 2] + d * (rows[k, 5] + d * rows[k, 6])
        x = math.exp(z)
    else:
        x, dz = _exact_excess(lr, c)
    w = 1.0 / (c[CHIHAT0] + x)
    return w, w * w * x * dz / lr


@_inline
def _cell(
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
    """One cell in wall units: ``S, dS/dchi, dS/ds, q, dq/dchi, dq/ds`` (overburden.source, .to_wall)."""
    lam, q, dq_ds, dq_dchi, gamma, dgamma_ds, dgamma_dchi, xi, dxi = _rheology(s / ratio, chi, c)
    value, d_chi, d_s = 0.0, 0.0, 0.0
    if c[SOURCE] != 0.0:
        w, dw_dlnq = _reciprocal_chihat(q, c, rows, seg_scale, seg_base, exact)
        dw_dq = dw_dlnq / q if q != 0.0 else 0.0
        dw_dchi = dw_dq * dq_dchi
        dw_ds = dw_dq * dq_ds
        theta = c[THETA]
        noise = xi + c[RHO]
        num = gamma * (1.0 - chi * w) - noise * (chi - theta) * w
        den = 1.0 - theta * w
        rate = c[EPS0] * lam
        dgamma_factor = 1.0 - chi * w - dxi * (chi - theta) * w
        dw_factor = gamma * chi + noise * (chi - theta)
        dnum_dchi = dgamma_dchi * dgamma_factor - dw_factor * dw_dchi - (gamma + noise) * w
        dnum_ds = dgamma_ds * dgamma_factor - dw_factor * dw_ds
        value = root * (rate * num / den)
        d_chi = root * (c[EPS0] * lam / chi**2 * num / den + rate * (dnum_dchi * den + num * theta * dw_dchi) / den**2)
        d_s = root * (rate * (dnum_ds * den + num * theta * dw_ds) / den**2) / ratio
    return value, d_chi, d_s, root * q, root * dq_dchi, root * dq_ds / ratio


@_inline
def _fill_cell(
    i: int,
    chi: np.ndarray,
    s: float,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    cells: np.ndarray,
) -> None:
    """``cells[:, i] = _cell(...)``: cell ``i`` of the cell pass (the body of both variants)."""
    (cells[0, i], cells[1, i], cells[2, i], cells[3, i], cells[4, i], cells[5, i]) = _cell(
        s, chi[i], ratio[i], root[i], c, rows, seg_scale, seg_base, exact
    )


@_jit
def _cells_serial(
    chi: np.ndarray,
    s: float,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    cells: np.ndarray,
) -> None:
    """The cell pass on one thread, the cells in turn."""
    for i in range(chi.size):
        _fill_cell(i, chi, s, ratio, root, c, rows, seg_scale, seg_base, exact, cells)


@_parallel_jit
def _cells_parallel(
    chi: np.ndarray,
    s: float,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    cells: np.ndarray,
) -> None:
    """The cell pass with the cells shared among numba's threads (each cell on its own)."""
    for i in prange(chi.size):
        _fill_cell(i, chi, s, ratio, root, c, rows, seg_scale, seg_base, exact, cells)


@_jit
def layer_kernel(
    chi: np.ndarray,
    s: float,
    ratio: np.ndarray,
    root: np.ndarray,
    c: np.ndarray,
    rows: np.ndarray,
    seg_scale: np.ndarray,
    seg_base: np.ndarray,
    exact: np.ndarray,
    f: np.ndarray,
    jacobian: bool,
    lower: np.ndarray,
    diag: np.ndarray,
    upper: np.ndarray,
    column: np.ndarray,
    dq_dchi: np.ndarray,
    parallel: bool,
) -> tuple:
    """Fill ``f`` (the chi rows of ``F``) and, with ``jacobian``, the blocks; return the sums.

    ``f, lower, diag, upper, column, dq_dchi`` have N entries (the blocks are
    not touched without ``jacobian``); returns ``(sum_i q_i, sum_i dq_i/ds)``.
    Two passes: the cells (each on its own, so with ``parallel`` they are
    shared among numba's threads), then the faces in order, the face
    ``i+1/2`` completing cell ``i``.  The sums of ``div``, ``diag``,
    ``column`` and ``q`` are taken in the reference's order, on one thread:
    the result does not depend on the number of threads.
    """
    n = chi.size
    cells = np.empty((6, n))
    if parallel:
        _cells_parallel(chi, s, ratio, root, c, rows, seg_scale, seg_base, exact, cells)
    else:
        _cells_serial(chi, s, ratio, root, c, rows, seg_scale, seg_base, exact, cells)
    const_d = c[DIFFUSIVITY]
    constant = not math.isnan(const_d)
    inv_dy2 = c[INV_DY2]
    sum_q = 0.0
    sum_dq_ds = 0.0
    # cell i-1 (previous) carried into the next iteration
    p_value = p_dchi = p_ds = p_aq = p_a = p_b = 0.0
    value = d_chi = d_s = aq = a = b = 0.0
    p_div = 0.0  # -flux of the face left of the previous cell
    p_left = 0.0  # its diag term from the left face
    p_col = 0.0  # its column term from the left face
    for i in range(n + 1):
        if i < n:
            value, d_chi, d_s, q, dqc, dqs = (
                cells[0, i],
                cells[1, i],
                cells[2, i],
                cells[3, i],
                cells[4, i],
                cells[5, i],
            )
            sum_q += q
            sum_dq_ds += dqs
            aq = abs(q)
            sign = 0.0 if constant else _sign(q)
            a = c[ELL2] * sign * dqc
            b = c[ELL2] * sign * dqs
            if jacobian:
                dq_dchi[i] = dqc
        if i == 0:
            pass
        elif i < n:  # the face between cells i-1 and i completes cell i-1
            grad = chi[i] - chi[i - 1]
            d_face = const_d if constant else c[HALF_ELL2] * (p_aq + aq)
            flux = d_face * grad
            f[i - 1] = p_value + (p_div + flux) * inv_dy2
            if jacobian:
                upper[i - 1] = (0.5 * a * grad + d_face) * inv_dy2
                lower[i] = (d_face - 0.5 * p_a * grad) * inv_dy2
                right = (0.5 * p_a * grad - d_face) * inv_dy2
                diag[i - 1] = (p_dchi + right) + p_left if i > 1 else p_dchi + right
                face_b = 0.5 * (p_b + b) * grad * inv_dy2
                column[i - 1] = (p_ds + face_b) - p_col if i > 1 else p_ds + face_b
                p_left = (-0.5 * a * grad - d_face) * inv_dy2
                p_col = face_b
            p_div = -flux
        else:  # the last cell: no face on its right (a no-flux wall)
            f[n - 1] = p_value + p_div * inv_dy2
            if jacobian:
                upper[n - 1] = 0.0
                lower[0] = 0.0
                diag[n - 1] = p_dchi + p_left if n > 1 else p_dchi
                column[n - 1] = p_ds - p_col if n > 1 else p_ds
        if i < n:
            p_value, p_dchi, p_ds, p_aq, p_a, p_b = value, d_chi, d_s, aq, a, b
    return sum_q, sum_dq_ds
