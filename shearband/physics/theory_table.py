"""The homogeneous steady state as a table: ``(chi_ss, s/p, V/V0)`` at any rate in microseconds.

:func:`~shearband.physics.homogeneous.steady_state` finds the steady state
at one rate by a root search (a grid of compactivities, then Illinois
refinement, with a Newton solve for the stress at each compactivity): some
milliseconds per rate.  A run asks for it at the band's rate on every frame,
so this module tabulates it per :class:`~shearband.physics.params.Parameters`
and interpolates.

**Variable.** The table is in ``u = ln L``, ``L = ln(q0/q)`` (as the chihat
table of :mod:`shearband.physics.vft`): smooth at both ends, where
``chi_ss ~ A/L`` as ``q -> q0`` and ``chi_ss`` tends to its slow limit as
``q -> 0``.  It covers ``u`` from ``ln L_MIN`` (``L = 1e-4``: a rate within
``1e-4`` of ``q0`` relative) to ``u_max`` at ``q = SLOWEST_RATE`` (1e-300).
Closer to ``q0`` the root search answers: a node's rate ``q0 exp(-L)`` is
rounded to ``ulp(q0)``, a relative error ``ulp(q0) / (q0 L)`` in ``L`` and so in
``chi_ss ~ A/L`` (``4e-12`` at ``L = 1e-4``, ``2e-10`` at ``1e-6``).

**Pieces.** ``u`` is cut into fixed pieces of width :data:`PIECE` (the same
cuts whatever the order of the requests, so a run and its resume read the
same values).  A piece is built the first time a rate in it is asked for:
the root search at :data:`NODES` Chebyshev points (one vectorized call), a
Chebyshev interpolant of ``ln chi_ss`` and ``ln s/p``; ``V/V0`` is ``eq:V4`` at the
interpolated ``chi_ss`` (:func:`~shearband.physics.volume.scalar_volume`, as the
root search computes it at its root; ``V/V0`` has a kink where ``chi_ss``
crosses ``chi_c`` of ``eq:eta_eq``, ``chi_ss`` has none).  A piece
whose last three coefficients are not all below :data:`TAIL` (or one of
whose nodes has no stable steady state) is halved, down to :data:`DEPTH`
halvings; a piece still unresolved there is left to the root search (every
rate in it is solved exactly: where tapping takes over from the shear
noise at the slowest rates, for one).  Built pieces are kept per Parameters for the life of
the process, so a sweep's worker pays for each piece once.  A run's band
rates span a few pieces (each one to a few vectorized root searches of 16 rates, paid once).

**Accuracy** (tests/physics/test_theory_table.py, against the root search at
dense random rates over every piece, Table I sand and glass, tapping off and
on): within :data:`ACCURACY` (``1e-9``) relative in each of ``chi_ss``, ``s/p``
and ``V/V0`` (measured over 600 random rates covering every piece: ``6e-13`` at
worst in ``chi_ss`` and ``V/V0``, ``1.2e-12`` in ``s/p``; the tail test of
:data:`TAIL` on ln values leaves a margin of about 100 to the stated bound); a
rate outside ``[SLOWEST_RATE, q0)``, or where the root search finds no stable
steady state, has no value (None), as with the root search.
One lookup costs some microseconds (two Clenshaw sums of :data:`NODES` terms
and eq:V4, in plain Python); building a piece costs one vectorized root search at
its nodes, and again at each halving.
"""

from __future__ import annotations

import bisect
import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from .homogeneous import SLOWEST_RATE, steady_states
from .params import Parameters
from .volume import scalar_volume

#: Chebyshev points per piece.
NODES = 16
#: Width of a piece in u = ln ln(q0/q).
PIECE = 0.25
#: Halvings of a piece at most.
DEPTH = 6
#: Largest magnitude of the last three Chebyshev coefficients of an accepted piece (of ln values).
TAIL = 1e-10
#: The stated relative accuracy of the table in chi_ss, s/p and V/V0 (tested).
ACCURACY = 1e-9
#: The smallest L = ln(q0/q) the table covers (closer to q0 the root search answers).
L_MIN = 1e-4
#: Parameters whose tables are kept.
KEPT = 16

_X = np.cos(np.pi * (np.arange(NODES) + 0.5) / NODES)  # Chebyshev points of the first kind, in (-1, 1)
_T = np.cos(np.outer(np.arange(NODES), np.pi * (np.arange(NODES) + 0.5) / NODES))  # T_k(x_j)


def stable_values(q: np.ndarray, p: Parameters) -> np.ndarray:
    """``(chi_ss, s/p, V/V0)`` of :func:`~shearband.physics.homogeneous.steady_state` at each rate
    (one vectorized root search; rows of NaN where no stable steady state exists)."""
    out = np.full((len(q), 3), np.nan)
    try:  # (the same arithmetic whatever the caller's numpy settings: a failure is "no value")
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            found = steady_states(np.asarray(q, float), p)
    except (ValueError, FloatingPointError, ArithmeticError):
        return out
    for i, states in enumerate(found):
        stable = [s for s in states if s.stable]
        if stable:
            s = stable[-1]
            out[i] = (s.chi_ss, s.s_over_p, s.v_over_v0)
    return out


@dataclass
class _Leaf:
    """One accepted piece ``[a, b]`` in u: Chebyshev coefficients of ``ln chi_ss`` and
    ``ln s/p`` (two tuples of NODES), or None (the root search answers there)."""

    a: float
    b: float
    coefficients: tuple[tuple[float, ...], ...] | None


def log_log_rate(q: float, q0: float) -> float:
    """``ln L = ln ln(q0/q)`` for ``0 < q < q0`` (``log1p`` of the exact ``(q0 - q)/q`` near q0)."""
    big_l = math.log1p((q0 - q) / q) if q > 0.5 * q0 else math.log(q0 / q)
    return math.log(big_l) if big_l > 0.0 else -math.inf


def _clenshaw(c: tuple[float, ...], x: float) -> float:
    """``sum_k c_k T_k(x)`` by Clenshaw's recurrence."""
    b1 = b2 = 0.0
    x2 = 2.0 * x
    for ck in c[:0:-1]:
        b1, b2 = ck + x2 * b1 - b2, b1
    return c[0] + x * b1 - b2


@dataclass
class SteadyTable:
    """The steady state of one Parameters, tabulated piece by piece on demand (see the module docstring)."""

    params: Parameters
    #: built pieces: index -> their leaves, left to right
    pieces: dict[int, list[_Leaf]] = field(default_factory=dict)
    #: root searches spent on building (nodes solved)
    nodes_solved: int = 0
    _starts: dict[int, list[float]] = field(default_factory=dict, repr=False)

    @property
    def u_min(self) -> float:
        return math.log(L_MIN)

    @property
    def u_max(self) -> float:
        return log_log_rate(SLOWEST_RATE, self.params.q0)

    @property
    def leaves(self) -> int:
        """Accepted pieces so far (interpolated or left to the root search)."""
        return sum(len(v) for v in self.pieces.values())

    def __call__(self, q: float) -> tuple[float, float, float] | None:
        """``(chi_ss, s/p, V/V0)`` at ``q``, or None where the steady state has none."""
        p = self.params
        if not (math.isfinite(q) and SLOWEST_RATE <= q < p.q0):
            return None
        u = log_log_rate(q, p.q0)
        if not u >= self.u_min:
            return _exact(q, p)
        leaf = self._leaf(u)
        if leaf.coefficients is None:
            return _exact(q, p)
        x = (2.0 * u - leaf.a - leaf.b) / (leaf.b - leaf.a)
        chi, s = (math.exp(_clenshaw(c, x)) for c in leaf.coefficients)
        return chi, s, scalar_volume(chi, p)

    def _leaf(self, u: float) -> _Leaf:
        last = math.ceil(self.u_max / PIECE) - 1  # (the last piece ends at u_max)
        k = min(int(math.floor(u / PIECE)), last)
        leaves = self.pieces.get(k)
        if leaves is None:
            a, b = k * PIECE, min((k + 1) * PIECE, self.u_max)
            leaves = self.pieces[k] = self._build(max(a, self.u_min), b, 0)
            self._starts[k] = [leaf.a for leaf in leaves]
        i = bisect.bisect_right(self._starts[k], u) - 1
        return leaves[max(i, 0)]

    def _build(self, a: float, b: float, depth: int) -> list[_Leaf]:
        u = 0.5 * (a + b) + 0.5 * (b - a) * _X
        q = self.params.q0 * np.exp(-np.exp(u))
        values = stable_values(q, self.params)
        self.nodes_solved += NODES
        if np.all(np.isfinite(values)) and np.all(values > 0.0):
            c = (2.0 / NODES) * (_T @ np.log(values[:, :2]))
            c[0] *= 0.5
            if np.max(np.abs(c[-3:])) <= TAIL:
                return [_Leaf(a, b, tuple(tuple(float(x) for x in c[:, j]) for j in range(2)))]
        if depth >= DEPTH:
            return [_Leaf(a, b, None)]
        m = 0.5 * (a + b)
        return self._build(a, m, depth + 1) + self._build(m, b, depth + 1)


def _exact(q: float, p: Parameters) -> tuple[float, float, float] | None:
    values = stable_values(np.array([q]), p)[0]
    return (float(values[0]), float(values[1]), float(values[2])) if np.all(np.isfinite(values)) else None


_TABLES: OrderedDict[Parameters, SteadyTable] = OrderedDict()


def steady_table(p: Parameters) -> SteadyTable:
    """The table of ``p`` (kept for the process: the :data:`KEPT` most recently used Parameters)."""
    table = _TABLES.get(p)
    if table is None:
        table = _TABLES[p] = SteadyTable(p)
        while len(_TABLES) > KEPT:
            _TABLES.popitem(last=False)
    else:
        _TABLES.move_to_end(p)
    return table
