"""The table of chihat(q): a piecewise cubic Hermite interpolant of the inverse of ``eq:vft``.

The table holds ``z = ln(chihat - chihat0)`` against ``u = ln L = ln
ln(q0/q)``, with values and slopes at its nodes from the Newton iteration
:func:`shearband.physics.cell.excess_newton`, built once per set of VFT
constants and cached.  It covers ``u`` in ``[-37, ln 760]``: every
floating-point q in (0, q0) for ``q0 < e^15`` (the smallest positive ``L``
is ~2e-16, the largest ``ln q0 + 745``).  Each of its segments is refined
until the interpolant is within ``1e-13`` in ``z`` (so relative ``1e-13``
in ``chihat - chihat0``) of the Newton root at three points per interval,
up to ``2^14`` intervals; a segment still outside the tolerance there is
marked ``exact``, and rates in it (or outside the table) go to the Newton
iteration.  Within the parameter ranges (``params.RANGES``: ``q0 <= 1e3``)
every float rate lies inside the table, and its build takes at most a few
seconds (docs/model.md, "Parameter ranges").

``z(u)`` is smooth with slope ``-1`` at both ends (``chihat ~ A/L`` near
q0, ``chihat - chihat0 ~ chihat1/L`` as q -> 0); its one sharp feature is
where ``alpha_eff`` switches on, near ``L = A/chihat0``, where the segments
are finest.  It is read by :func:`shearband.physics.cell.excess`, the one
evaluation of the interpolant.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import cell
from .cell import TABLE_SEGMENTS, TABLE_U_RANGE
from .params import Parameters

__all__ = ["TABLE_SEGMENTS", "TABLE_TOLERANCE", "TABLE_U_RANGE", "ChihatTable", "chihat_table"]
#: Largest absolute error in ``z`` the refinement accepts.
TABLE_TOLERANCE = 1e-13
#: A segment stops refining at 2^14 intervals (Table I needs at most 2^12).
_MAX_LEVEL = 14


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


def _hermite(z0: np.ndarray, z1: np.ndarray, d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """Coefficients of the cubic in s on [0, 1] with values z0, z1 and slopes d0, d1."""
    return np.stack([z0, d0, 3.0 * (z1 - z0) - 2.0 * d0 - d1, 2.0 * (z0 - z1) + d0 + d1], axis=-1)


@lru_cache(maxsize=16)
def _build_table(chihat0: float, chihat1: float, chihatA: float, A: float) -> ChihatTable:
    """Refine every segment (doubling its intervals) until the check points pass."""
    vft = cell.vft_constants(chihat0, chihat1, chihatA, A)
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
        x, dz = cell.run(cell.NEWTON, vft, cell.column(np.exp(np.concatenate([u_nodes, u_checks]))))
        z = np.log(x)
        z_nodes, dz_nodes, z_checks = z[: u_nodes.size], dz[: u_nodes.size], z[u_nodes.size :]
        first, first_c = 0, 0
        retry = []
        for j, k in zip(todo, n):
            zs, ds = z_nodes[first : first + k + 1], dz_nodes[first : first + k + 1] * (width / k)
            c = _hermite(zs[:-1], zs[1:], ds[:-1], ds[1:])
            s = np.tile(checks, k)
            rows = c[np.repeat(np.arange(k), checks.size)]
            approx = rows[:, 0] + s * (rows[:, 1] + s * (rows[:, 2] + s * rows[:, 3]))
            err = np.max(np.abs(approx - z_checks[first_c : first_c + k * checks.size]))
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


def _assemble(
    u_lo: float, u_hi: float, width: float, starts: np.ndarray, coefs: list[np.ndarray], exact: np.ndarray
) -> ChihatTable:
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
    return ChihatTable(
        u_lo=u_lo, u_hi=u_hi, seg_width=width, seg_scale=seg_scale, seg_base=seg_base, rows=rows, exact=exact
    )


def chihat_table(p: Parameters) -> ChihatTable:
    """The cached table for the VFT constants of ``p`` (built on first use).

    Keyed by ``(chihat0, chihat1, chihatA, A)``: ``z(u)`` does not depend on
    q0, which enters only through ``u = ln ln(q0/q)``.
    """
    return _build_table(float(p.chihat0), float(p.chihat1), float(p.chihatA), float(p.A))
