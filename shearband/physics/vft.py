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
  ~1e-15; bisection wherever Newton would leave its bracket or stall);
* :func:`chihat` and the solver-facing :func:`reciprocal_chihat_flow`: a
  table of ``z`` against ``u = ln L = ln ln(q0/q)``, a piecewise cubic
  Hermite interpolant (values and slopes from the Newton iteration at the
  nodes) built once per set of VFT constants and cached.  It covers
  ``u`` in ``[-37, ln 760]``: every floating-point q in (0, q0) for
  ``q0 < e^15`` (the smallest positive ``L`` is ~2e-16, the largest
  ``ln q0 + 745``).  Each of its segments is refined until the interpolant
  is within ``1e-13`` in ``z`` (so relative ``1e-13`` in ``chihat -
  chihat0``) of the Newton root at three points per interval, up to
  ``2^14`` intervals; a segment still outside the tolerance there is
  marked ``exact``.  Rates in an exact segment or outside the table go to
  the Newton iteration.  Within the parameter ranges (``params.RANGES``:
  ``q0 <= 1e3``) every float rate lies inside the table, and its build
  takes at most a few seconds (docs/model.md, "Parameter ranges").

``z(u)`` is smooth with slope ``-1`` at both ends (``chihat ~ A/L`` near
q0, ``chihat - chihat0 ~ chihat1/L`` as q -> 0); its one sharp feature is
where ``alpha_eff`` switches on, near ``L = A/chihat0``, where the segments
are finest.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal, Protocol, overload

import numpy as np

from .params import Parameters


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

#: Range of ``u = ln ln(q0/q)`` the table covers.
TABLE_U_RANGE = (-37.0, float(np.log(760.0)))
#: Number of equal segments of that range; each holds ``2^k`` intervals.
TABLE_SEGMENTS = 64
#: Largest absolute error in ``z`` the refinement accepts.
TABLE_TOLERANCE = 1e-13
#: A segment stops refining at 2^14 intervals (Table I needs at most 2^12).
_MAX_LEVEL = 14
#: Bracket of ``z = ln(chihat - chihat0)`` the inversion searches (x from 1e-326 to 5e21).
_Z_RANGE = (-750.0, 50.0)
#: Iterations of the inversion: ~60 bisections span the bracket to 1e-15, Newton needs a few.
_NEWTON_ITERATIONS = 200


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


# --- the table -------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ChihatTable:
    """Piecewise cubic Hermite table of ``z = ln(chihat - chihat0)`` against ``u = ln ln(q0/q)``.

    ``TABLE_SEGMENTS`` equal segments of width ``seg_width`` from ``u_lo``;
    segment j holds ``2^k_j`` equal intervals.  ``r = u seg_scale[j] +
    seg_base[j]`` is the index of the interval holding u (its integer part),
    and row k of ``rows`` holds that interval's left end ``u_k`` and the
    coefficients of ``z = c0 + c1 d + c2 d^2 + c3 d^3`` and of its slope
    ``dz/du = c1 + 2 c2 d + 3 c3 d^2`` in ``d = u - u_k``:
    ``[u_k, c0, c1, c2, c3, 2 c2, 3 c3]``.  The last segment and row are
    repeated once so that ``u = u_hi`` needs no special case.  ``exact[j]``
    marks a segment whose interpolant missed the tolerance at the finest
    level allowed: rates there are inverted by Newton's method instead.
    """

    u_lo: float
    u_hi: float
    seg_width: float
    seg_scale: np.ndarray
    seg_base: np.ndarray
    rows: np.ndarray
    exact: np.ndarray

    @property
    def nodes(self) -> int:
        """Number of distinct nodes (intervals + 1)."""
        return int(self.rows.shape[0])

    @property
    def complete(self) -> bool:
        """Whether every segment meets the tolerance (no rate needs Newton's method)."""
        return not bool(np.any(self.exact))

    def covers(self, u: np.ndarray) -> np.ndarray:
        """Where the interpolant holds: u in ``[u_lo, u_hi]`` outside the ``exact`` segments."""
        inside = (u >= self.u_lo) & (u <= self.u_hi)
        j = ((np.where(inside, u, self.u_lo) - self.u_lo) * (1.0 / self.seg_width)).astype(np.intp)
        return inside & ~self.exact[j]

    def evaluate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``z(u)`` and ``dz/du`` of the interpolant for u in ``[u_lo, u_hi]``."""
        j = ((u - self.u_lo) * (1.0 / self.seg_width)).astype(np.intp)
        k = (u * self.seg_scale[j] + self.seg_base[j]).astype(np.intp)
        row = self.rows[k]
        d = u - row[..., 0]
        z = row[..., 1] + d * (row[..., 2] + d * (row[..., 3] + d * row[..., 4]))
        dz = row[..., 2] + d * (row[..., 5] + d * row[..., 6])
        return z, dz


def _hermite(z0, z1, d0, d1) -> np.ndarray:
    """Coefficients of the cubic in s on [0, 1] with values z0, z1 and slopes d0, d1."""
    return np.stack([z0, d0, 3.0 * (z1 - z0) - 2.0 * d0 - d1, 2.0 * (z0 - z1) + d0 + d1], axis=-1)


@lru_cache(maxsize=16)
def _build_table(chihat0: float, chihat1: float, chihatA: float, A: float) -> ChihatTable:
    """Refine every segment (doubling its intervals) until the check points pass."""
    p = _VftConstants(chihat0, chihat1, chihatA, A)
    u_lo, u_hi = TABLE_U_RANGE
    width = (u_hi - u_lo) / TABLE_SEGMENTS
    starts = u_lo + width * np.arange(TABLE_SEGMENTS)
    level = np.full(TABLE_SEGMENTS, 2)
    coefs: list[np.ndarray] = [np.empty((0, 4))] * TABLE_SEGMENTS
    exact = np.zeros(TABLE_SEGMENTS + 1, bool)
    todo = np.arange(TABLE_SEGMENTS)
    checks = np.array([0.25, 0.5, 0.75])
    while todo.size:
        n = 2 ** level[todo]
        # nodes and check points of every unfinished segment, in one Newton solve
        seg = np.repeat(todo, n + 1)
        local = np.concatenate([np.arange(k + 1) / k for k in n])
        u_nodes = starts[seg] + width * local
        seg_c = np.repeat(todo, n * checks.size)
        local_c = np.concatenate([(np.arange(k)[:, None] + checks).ravel() / k for k in n])
        u_checks = starts[seg_c] + width * local_c
        x, dz = _exact_excess(np.exp(np.concatenate([u_nodes, u_checks])), p)
        z = np.log(x)
        z_nodes, dz_nodes, z_checks = z[: u_nodes.size], dz[: u_nodes.size], z[u_nodes.size:]
        first, first_c = 0, 0
        retry = []
        for j, k in zip(todo, n):
            zs, ds = z_nodes[first: first + k + 1], dz_nodes[first: first + k + 1] * (width / k)
            c = _hermite(zs[:-1], zs[1:], ds[:-1], ds[1:])
            s = np.tile(checks, k)
            rows = c[np.repeat(np.arange(k), checks.size)]
            approx = rows[:, 0] + s * (rows[:, 1] + s * (rows[:, 2] + s * rows[:, 3]))
            err = np.max(np.abs(approx - z_checks[first_c: first_c + k * checks.size]))
            if err > TABLE_TOLERANCE and level[j] < _MAX_LEVEL:
                retry.append(j)
            else:
                coefs[j] = c
                exact[j] = not err <= TABLE_TOLERANCE  # (NaN too)
            first += k + 1
            first_c += k * checks.size
        todo = np.array(retry, dtype=np.intp)
        level[todo] += 1
    exact[-1] = exact[-2]
    return _assemble(u_lo, u_hi, width, starts, coefs, exact)


def _assemble(u_lo: float, u_hi: float, width: float, starts: np.ndarray,
              coefs: list[np.ndarray], exact: np.ndarray) -> ChihatTable:
    """Rows in ``d = u - u_k`` from the cubics in ``s = d/h`` of every segment."""
    intervals = np.array([c.shape[0] for c in coefs], dtype=float)
    offsets = np.concatenate([[0.0], np.cumsum(intervals)[:-1]])
    scale = intervals / width
    base = offsets - starts * scale
    blocks = []
    for start, c in zip(starts, coefs):
        n = c.shape[0]
        h = width / n
        left = start + h * np.arange(n)
        c1, c2, c3 = c[:, 1] / h, c[:, 2] / h**2, c[:, 3] / h**3
        blocks.append(np.stack([left, c[:, 0], c1, c2, c3, 2.0 * c2, 3.0 * c3], axis=-1))
    rows = np.concatenate(blocks + [blocks[-1][-1:]])
    seg_scale, seg_base = np.append(scale, scale[-1]), np.append(base, base[-1])
    for a in (rows, seg_scale, seg_base, exact):
        a.flags.writeable = False  # shared by every caller through the cache
    return ChihatTable(u_lo=u_lo, u_hi=u_hi, seg_width=width, seg_scale=seg_scale,
                       seg_base=seg_base, rows=rows, exact=exact)


@dataclass(frozen=True)
class _VftConstants:
    """The constants of ``g`` alone (what :func:`_g` and :func:`_invert` read)."""

    chihat0: float
    chihat1: float
    chihatA: float
    A: float


def chihat_table(p: Parameters) -> ChihatTable:
    """The cached table for the VFT constants of ``p`` (built on first use).

    Keyed by ``(chihat0, chihat1, chihatA, A)``: ``z(u)`` does not depend on
    q0, which enters only through ``u = ln ln(q0/q)``.
    """
    return _build_table(float(p.chihat0), float(p.chihat1), float(p.chihatA), float(p.A))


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
