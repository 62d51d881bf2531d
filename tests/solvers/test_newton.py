"""Newton's method of the implicit steps converges quadratically.

Problem: one backward-Euler step ``M (u1 - u0) = dt F(u1)`` of dt = 5 tau
(~20x the explicit diffusion limit dy^2 / (2 ell^2 max q) on this grid) from
the banded state ``chi = 0.1 + 0.12 exp(-(y - 0.4 L)^2 / 8)``, s = 0.46
(24 cells on L = 20, ell = 2), solved by ``Stepper.newton`` from u0.  The
iterates are recorded by wrapping ``model.rate_and_jacobian``; the
increments ``d_k = max_i |u_k - u_{k-1}|_i / |u_k|_i`` must shrink
quadratically once Newton is close: over the asymptotic iterations
(``d_k <= 1e-2`` and ``d_{k+1} >= 1e-15``, ten times the rounding floor ~1e-16)
the observed order ``log d_{k+1} / log d_k`` is >= 1.8 and
``d_{k+1} / d_k^2 <= 100``.

Measured (this file's setup): d = 1.6e-1, 7.0e-2, 4.7e-3, 2.2e-5, 5.4e-10,
1.7e-16 for sand, elastic loading: orders 2.00, 1.99 and ratios 1.0, 1.1
on the asymptotic iterations.  A Jacobian missing a block converges at
best linearly, where ``d_{k+1} / d_k^2`` grows like ``1 / d_k``.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.physics.params import make_parameters
from shearband.solvers.base import Tolerances
from shearband.solvers.implicit import BackwardEuler

WIDTH, CELLS, ELL, Q_B, DT = 20.0, 24, 2.0, 1e-3, 5.0
SCENES = {"sand-off": ("sand", "off"), "sand-on": ("sand", "on"), "glass-off": ("glass", "off")}


def newton_increments(scene: str, rigid: bool) -> list[float]:
    """The relative increments of Newton's iterates in one backward-Euler step."""
    p = make_parameters(*SCENES[scene])
    grid = Grid(WIDTH, CELLS)
    chi = 0.1 + 0.12 * np.exp(-((grid.centres - 0.4 * WIDTH) ** 2) / 8.0)
    loading = RigidLoading(Q_B) if rigid else ElasticLoading(Q_B, 300.0)
    model = LayerModel(p, grid, loading, ell=ELL)
    s0 = loading.carried_stress(chi, p, 0.46) if rigid else 0.46
    u0 = np.append(chi, s0)
    stepper = BackwardEuler(model, Tolerances(newton_tol=1e-14, max_newton=30))
    iterates = []
    assemble = model.rate_and_jacobian

    def recording(u, t):
        iterates.append(u.copy())
        return assemble(u, t)

    model.rate_and_jacobian = recording
    u1, _, iterations = stepper.newton(u0.copy(), model.mass * u0, DT, DT)
    iterates.append(u1)
    assert iterations == len(iterates) - 1
    return [float(np.max(np.abs(b - a) / np.abs(b))) for a, b in zip(iterates[:-1], iterates[1:])]


@pytest.mark.parametrize("rigid", [False, True], ids=["elastic", "rigid"])
@pytest.mark.parametrize("scene", list(SCENES))
def test_backward_euler_newton_converges_quadratically(scene, rigid):
    """Observed order >= 1.8 and d_{k+1} <= 100 d_k^2 over the asymptotic iterations (>= 2 of them)."""
    d = newton_increments(scene, rigid)
    pairs = [(a, b) for a, b in zip(d[:-1], d[1:]) if a <= 1e-2 and b >= 1e-15]
    assert len(pairs) >= 2, f"too few asymptotic iterations to judge: increments {d}"
    orders = [np.log(b) / np.log(a) for a, b in pairs]
    ratios = [b / a**2 for a, b in pairs]
    assert min(orders) >= 1.8, f"increments {d}, orders {orders}"
    assert max(ratios) <= 100.0, f"increments {d}, d_k+1 / d_k^2 = {ratios}"
    assert d[-1] <= 1e-14  # converged to the Newton tolerance
