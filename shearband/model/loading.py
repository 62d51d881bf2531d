"""How the wall drives the layer: the stress equation of the state vector.

The layer carries one stress ``s(t)`` (no inertia across a thin layer).  The
top wall moves at a nominal rate ``q_b``; the stress row of ``M du/dt = F``
is (``docs/model.md``, "Loading")::

    elastic:  ds/dt = mu (q_b - <q>)            mass 1, row scale mu
    rigid:        0 = q_b - <q>                 mass 0, row scale 1 (algebraic)

with ``<q>`` the layer average of ``q(s, chi_i)``.  Both are the one form
``mass ds/dt = scale (q_b - <q>)``, so the model assembles the row, its
derivatives and the stress of an implicit step once, for either drive.
Rigid loading has no solution when the layer is too compact to carry q_b at
any stress: ``<q>`` saturates at ``<2 eps0 C0 Lambda>`` (the capacity).

Under an overburden (:mod:`shearband.model.overburden`) ``q`` is each cell's
rate in units of ``1/tau_w``, ``sqrt(P) q_loc(s/P, chi)``: every method takes
the profile as ``pressure`` (None: the uniform layer, ``P = 1``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import ClassVar

import numpy as np

from ..errors import StepFailed
from ..physics.params import Parameters
from ..physics.rheology import local_state, max_plastic_rate
from .overburden import Overburden

#: Bisection/Newton iterations allowed when solving the stress row for s.
MAX_STRESS_ITERATIONS = 200


@dataclass(frozen=True)
class Loading:
    """The drive: nominal rate ``q_b``; subclasses fix the stress row."""

    q_b: float
    name: ClassVar[str] = ""
    #: the stress row's mass (1: an ODE for s; 0: an algebraic constraint)
    mass: ClassVar[float] = 1.0

    @property
    def scale(self) -> float:
        """Factor of ``q_b - <q>`` in the stress row."""
        raise NotImplementedError

    def stress_rate(self, mean_q: float) -> float:
        """The stress row ``scale (q_b - <q>)``."""
        return self.scale * (self.q_b - mean_q)

    def check(self, chi: np.ndarray, p: Parameters, extra: float = 0.0, pressure: Overburden | None = None) -> None:
        """Raise :class:`StepFailed` if no stress makes ``chi`` carry the rate ``q_b + extra``
        (rigid only; ``extra`` is a manufactured forcing of the stress row)."""

    def stress(
        self,
        chi: np.ndarray,
        p: Parameters,
        s_old: float,
        s_guess: float,
        h: float,
        extra: float = 0.0,
        pressure: Overburden | None = None,
    ) -> float:
        """The stress that solves the row of an implicit step at fixed ``chi``::

            g(s) = mass (s - s_old) - h (scale (q_b - <q(s, chi)>) + extra) = 0

        ``extra`` is a manufactured forcing of the row.  ``g`` rises with s
        (``g' = mass + h scale <dq/ds> >= 0``), so a safeguarded Newton inside
        a bracket finds its root to a few ulps.  With ``h = 0`` (rigid,
        mass 0) use ``h = 1``: the root does not depend on ``h`` then.
        """
        self.check(chi, p, extra, pressure)

        def g_of(s: float) -> tuple[float, float]:
            st = local_state(s, chi, p) if pressure is None else pressure.flow(s, chi, p)
            g = self.mass * (s - s_old) - h * (self.scale * (self.q_b - float(np.mean(st.q))) + extra)
            return g, self.mass + h * self.scale * float(np.mean(st.dq_ds))

        return _increasing_root(g_of, s_guess, start=max(4.0 * p.s0, 2.0 * abs(s_guess)))


@dataclass(frozen=True)
class ElasticLoading(Loading):
    """``ds/dt = mu (q_b - <q>)``: a spring of modulus ``mu`` (over p) drives the wall."""

    mu: float = 300.0
    name: ClassVar[str] = "elastic"
    mass: ClassVar[float] = 1.0

    @property
    def scale(self) -> float:
        return self.mu


@dataclass(frozen=True)
class RigidLoading(Loading):
    """``<q(s, chi)> = q_b`` at every instant: the quasi-static limit ``mu -> inf``."""

    name: ClassVar[str] = "rigid"
    mass: ClassVar[float] = 0.0

    @property
    def scale(self) -> float:
        return 1.0

    def capacity(self, chi: np.ndarray, p: Parameters, pressure: Overburden | None = None) -> float:
        """The largest ``<q>`` any stress gives (:func:`rigid_capacity`)."""
        return rigid_capacity(chi, p, pressure)

    def check(self, chi: np.ndarray, p: Parameters, extra: float = 0.0, pressure: Overburden | None = None) -> None:
        target = self.q_b + extra
        q_cap = self.capacity(chi, p, pressure)
        if target >= q_cap:
            raise StepFailed(
                f"rigid loading cannot carry q_b = {target:.4g}: the layer's rate saturates at {q_cap:.4g}"
            )

    def carried_stress(
        self, chi: np.ndarray, p: Parameters, s_guess: float, extra: float = 0.0, pressure: Overburden | None = None
    ) -> float:
        """The stress with ``<q(s, chi)> = q_b + extra``."""
        return self.stress(chi, p, s_old=0.0, s_guess=s_guess, h=1.0, extra=extra, pressure=pressure)


def rigid_capacity(chi: np.ndarray, p: Parameters, pressure: Overburden | None = None) -> float:
    """The largest layer-average rate any stress gives: ``<2 eps0 C0 Lambda(chi)>``
    (``<sqrt(P) 2 eps0 C0 Lambda(chi)>`` in units of ``1/tau_w`` under an overburden).

    Rigid loading at ``q_b`` has a solution only while ``q_b`` is below it.
    """
    with np.errstate(under="ignore"):
        cap = max_plastic_rate(chi, p) if pressure is None else pressure.capacity(chi, p)
        return float(np.mean(cap))


LOADINGS: dict[str, type[Loading]] = {"elastic": ElasticLoading, "rigid": RigidLoading}


def make_loading(mode: str, q_b: float, mu: float | None = None) -> Loading:
    """The loading named ``mode`` in :data:`LOADINGS`, driving at ``q_b``.

    ``mu`` is the modulus of a drive that has one (elastic; its default when
    None); a drive without one (rigid) takes no ``mu``.
    """
    if mode not in LOADINGS:
        raise ValueError(f"unknown loading mode {mode!r} (known: {', '.join(LOADINGS)})")
    cls = LOADINGS[mode]
    if mu is None or "mu" not in {f.name for f in fields(cls)}:
        return cls(float(q_b))
    return cls(float(q_b), float(mu))  # type: ignore[call-arg]


def _increasing_root(g_of: Callable[[float], tuple[float, float]], s: float, start: float) -> float:
    """Root of an increasing ``g`` (``g_of(s) -> (g, g')``): bracket, then safeguarded Newton."""
    lo, hi = -np.inf, np.inf
    for _ in range(MAX_STRESS_ITERATIONS):
        g, slope = g_of(s)
        if not np.isfinite(g):
            raise StepFailed("non-finite stress row")
        if g == 0.0:
            return s
        if g < 0.0:
            lo = s
        else:
            hi = s
        if np.isfinite(lo) and np.isfinite(hi) and hi - lo <= 4.0 * np.spacing(max(abs(lo), abs(hi))):
            return s
        s_new = s - g / slope if slope > 0.0 else np.nan
        if not (lo < s_new < hi):
            if np.isfinite(lo) and np.isfinite(hi):
                s_new = 0.5 * (lo + hi)
            elif np.isfinite(lo):  # root above: expand upward
                s_new = max(2.0 * abs(lo), start) if lo <= 0.0 else 2.0 * lo
            else:  # root below
                s_new = -max(2.0 * abs(hi), start) if hi >= 0.0 else 2.0 * hi
        if abs(s_new - s) <= 2.0 * np.spacing(s):
            return s_new
        s = s_new
    raise StepFailed(f"the stress row did not converge in {MAX_STRESS_ITERATIONS} iterations")
