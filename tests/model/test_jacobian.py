"""The layer Jacobian ``dF/du`` against central differences of ``F``, entry by entry.

Problem: on a banded, non-uniform state of the layer, every entry of the
bordered Jacobian returned by ``LayerModel.rate_and_jacobian`` (the
tridiagonal lower/diag/upper, the dense column ``dF_i/ds``, the dense stress
row ``dF_s/dchi_j`` and the corner ``dF_s/ds``) must equal the central
difference ``(F(u + h_j e_j) - F(u - h_j e_j)) / (2 h_j)`` of ``F`` itself,
with ``h_j = 1e-6 max(|u_j|, 1e-3)``, for every switch of the model:
elastic and rigid loading, source off, constant diffusivity, a manufactured
forcing, tapping, glass beads, a reversed stress (q < 0), one cell (0D), and
an overburden (``G = 0.5``: the pressure rises by half from the moving wall
to ``y = 0``) on the banded state at ``s = 0.7`` (every cell flows, ``s/P``
from 0.70 down to 0.47) and on a half-jammed one at ``s = 0.5`` (the deepest
eight cells below their yield stress ``s/P < s_y(chi)``).

The banded state is ``chi = 0.1 + 0.12 exp(-(y - 0.4 L)^2 / 8)`` at s = 0.46,
where q ranges from 3.6e-5 (outside) to 8.3e-3 (in the band).  The jammed
state (rho = 0) has a hot core ``chi = 0.1 + 0.6 exp(...)`` at s = 0.403,
below the core's yield stress (q = 0 in three cells, the rest flowing): its
faces are half-flowing and the rows inside the core vanish.

Tolerance.  The central difference errs by ``h^2 F'''/6`` (truncation) plus
``~eps |F| / h`` (rounding).  Measured on the banded state (elastic): the
largest relative error over the non-zero entries is 9.8e-7 at h/u = 1e-4
and 9.8e-9 at 1e-5 (the h^2 law, so ~1e-10 at 1e-6), and 4.5e-9 at 1e-6,
where rounding dominates.  An entry passes when
``|J_fd - J| <= 1e-7 |J| + 1e-10 R_i / max(|u_j|, 1e-3)`` with
``R_i = max_j |J_ij| max(|u_j|, 1e-3)`` the row's scale.  The largest
error / tolerance measured over all switches and blocks is 0.06 (the
forcing, whose size adds to the rounding), while dropping any block is an
O(1) error in its entries.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pytest

from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, Loading, RigidLoading
from shearband.physics.params import Parameters, make_parameters
from shearband.physics.rheology import local_state, yield_stress

SAND = make_parameters("sand", "off")
WIDTH = 20.0
CELLS = 16
Q_B = 1e-3
ELL = 2.0  # diffusion comparable to the source on this grid (dy = 1.25)
REL_STEP = 1e-6
RTOL = 1e-7
ROW_ATOL = 1e-10


def banded_chi(grid: Grid, amplitude: float = 0.12) -> np.ndarray:
    y = grid.centres
    return 0.1 + amplitude * np.exp(-((y - 0.4 * grid.width) ** 2) / 8.0)


@dataclass
class Switch:
    """One configuration of the model and the state its Jacobian is checked at."""

    params: Parameters = SAND
    loading: Loading = field(default_factory=lambda: ElasticLoading(Q_B, 300.0))
    options: dict[str, Any] = field(default_factory=dict)
    s: float = 0.46
    amplitude: float = 0.12
    cells: int = CELLS

    def model(self) -> LayerModel:
        return LayerModel(self.params, Grid(WIDTH, self.cells), self.loading, c0=1.3, ell=ELL, **self.options)

    def state(self, model: LayerModel) -> np.ndarray:
        return np.append(banded_chi(model.grid, self.amplitude), self.s)


def forcing(t: float) -> tuple[np.ndarray, float]:
    """A manufactured source: F gains (f_chi(t), f_s(t)), which do not depend on u."""
    y = Grid(WIDTH, CELLS).centres
    return 1e-3 * np.cos(np.pi * y / WIDTH) * (1.0 + t), 2e-4 * np.sin(t)


SWITCHES = {
    "elastic": Switch(),
    "rigid": Switch(loading=RigidLoading(Q_B)),
    "source-off": Switch(options={"source": False}),
    "source-off-rigid": Switch(loading=RigidLoading(Q_B), options={"source": False}),
    "diffusivity": Switch(options={"diffusivity": 0.3}),
    "forcing": Switch(options={"forcing": forcing}),
    "forcing-rigid": Switch(loading=RigidLoading(Q_B), options={"forcing": forcing}),
    "tapping": Switch(params=make_parameters("sand", "on")),
    "tapping-rigid": Switch(params=make_parameters("sand", "on"), loading=RigidLoading(Q_B)),
    "glass": Switch(params=make_parameters("glass", "off")),
    "reversed-stress": Switch(loading=ElasticLoading(-Q_B, 300.0), s=-0.46),
    "jammed-core": Switch(s=0.403, amplitude=0.6),
    "jammed-core-rigid": Switch(loading=RigidLoading(Q_B), s=0.403, amplitude=0.6),
    "jammed-core-glass": Switch(params=make_parameters("glass", "off"), s=0.403, amplitude=0.6),
    "one-cell": Switch(cells=1),
    "one-cell-rigid": Switch(loading=RigidLoading(Q_B), cells=1),
    "overburden": Switch(options={"overburden": 0.5}, s=0.7),
    "overburden-rigid": Switch(loading=RigidLoading(Q_B), options={"overburden": 0.5}, s=0.7),
    "overburden-tapping": Switch(params=make_parameters("sand", "on"), options={"overburden": 0.5}, s=0.7),
    "overburden-glass": Switch(params=make_parameters("glass", "off"), options={"overburden": 0.5}, s=0.7),
    "overburden-jammed": Switch(options={"overburden": 0.5}, s=0.5),
    "overburden-jammed-rigid": Switch(loading=RigidLoading(Q_B), options={"overburden": 0.5}, s=0.5),
}

T_EVAL = 0.7


def central_differences(model: LayerModel, u: np.ndarray, t: float) -> np.ndarray:
    """The dense ``dF/du`` by central differences, column by column."""
    n = u.size
    jac = np.empty((n, n))
    for j in range(n):
        h = REL_STEP * max(abs(u[j]), 1e-3)
        up, um = u.copy(), u.copy()
        up[j] += h
        um[j] -= h
        jac[:, j] = (model.rate(up, t) - model.rate(um, t)) / (up[j] - um[j])
    return jac


def block_masks(n_cells: int) -> dict[str, np.ndarray]:
    """Where each block of the bordered matrix sits in the dense (N+1) x (N+1) matrix."""
    n = n_cells
    masks = {
        name: np.zeros((n + 1, n + 1), dtype=bool)
        for name in ("lower", "diag", "upper", "column", "row", "corner", "outside")
    }
    idx = np.arange(n)
    masks["diag"][idx, idx] = True
    masks["lower"][idx[1:], idx[:-1]] = True
    masks["upper"][idx[:-1], idx[1:]] = True
    masks["column"][:n, n] = True
    masks["row"][n, :n] = True
    masks["corner"][n, n] = True
    inside = np.zeros_like(masks["diag"])
    for mask in masks.values():
        inside |= mask
    masks["outside"] = ~inside
    return masks


def jacobian_mismatch(model: LayerModel, u: np.ndarray, t: float) -> dict[str, float]:
    """For each block: the largest ``|J_fd - J|`` over the entry's tolerance (<= 1 passes)."""
    _, jac = model.rate_and_jacobian(u, t)
    exact = jac.to_sparse().toarray()
    approx = central_differences(model, u, t)
    scale_u = np.maximum(np.abs(u), 1e-3)
    row_scale = np.max(np.abs(exact) * scale_u[None, :], axis=1)
    tol = RTOL * np.abs(exact) + ROW_ATOL * row_scale[:, None] / scale_u[None, :]
    err = np.abs(approx - exact)
    ratio = np.where(err == 0.0, 0.0, err / np.where(tol > 0.0, tol, 1e-300))
    return {name: float(np.max(ratio[mask], initial=0.0)) for name, mask in block_masks(u.size - 1).items()}


@pytest.mark.parametrize("name", list(SWITCHES))
def test_jacobian_matches_central_differences_in_every_block(name):
    """Every entry of ``rate_and_jacobian``'s matrix equals the central difference of ``rate``.

    The per-block ratio error/tolerance is reported, so a failure names the
    block (lower, diag, upper, column, row, corner, or an entry outside the
    bordered pattern that F depends on).
    """
    sw = SWITCHES[name]
    model = sw.model()
    u = sw.state(model)
    mismatch = jacobian_mismatch(model, u, T_EVAL)
    bad = {block: ratio for block, ratio in mismatch.items() if ratio > 1.0}
    assert not bad, f"{name}: error / tolerance above 1 in {bad}"


@pytest.mark.parametrize("name", ["jammed-core", "jammed-core-rigid", "jammed-core-glass"])
def test_jammed_state_has_jammed_and_flowing_cells_away_from_yield(name):
    """The jammed state is what the Jacobian test needs: q = 0 in some cells, q > 0 in others.

    Every cell's stress sits at least 1e-4 from its yield stress, i.e. 250x
    the difference step in s (4e-7), so no perturbation crosses yield.
    """
    sw = SWITCHES[name]
    model = sw.model()
    chi, s = model.split(sw.state(model))
    q = local_state(s, chi, sw.params).q
    assert 1 <= np.sum(q == 0.0) < chi.size - 1
    assert np.min(np.abs(yield_stress(chi, sw.params) - s)) > 1e-4


def test_banded_state_flows_at_very_different_rates():
    """On the banded state q spans more than two decades and every cell flows (s above yield)."""
    sw = SWITCHES["elastic"]
    model = sw.model()
    chi, s = model.split(sw.state(model))
    q = local_state(s, chi, sw.params).q
    assert np.all(q > 0.0) and q.max() / q.min() > 100.0


def test_jacobian_blocks_are_not_negligible_on_the_checked_state():
    """Each block the test pins carries entries far above its tolerance, so dropping it would show.

    Diffusion (lower/upper, and the diagonal without the source), the source's
    d/dchi and d/ds, the column, the row and the corner are each >= 1e-3 of
    the largest entry in their rows.
    """
    sw = SWITCHES["elastic"]
    model = sw.model()
    u = sw.state(model)
    chi, s = model.split(u)
    _, jac = model.rate_and_jacobian(u, 0.0)
    src = model.source_terms(s, chi)
    big = np.max(np.abs(jac.to_sparse().toarray()[:-1, :-1]), axis=1)
    for name, values in {
        "lower": jac.lower[1:],
        "upper": jac.upper[:-1],
        "diag diffusion": jac.diag - src.d_chi,
        "source d_chi": src.d_chi,
        "source d_s": src.d_s,
        "column": jac.column,
    }.items():
        assert np.max(np.abs(values) / big[: values.size]) > 1e-3, name
    assert np.max(np.abs(jac.row)) > 1e-3 * abs(jac.corner) > 0.0


def test_rate_and_jacobian_returns_the_rate():
    """The ``F`` returned with the Jacobian is ``rate(u, t)`` (forcing included) to the last bit."""
    sw = SWITCHES["forcing"]
    model = sw.model()
    u = sw.state(model)
    f, _ = model.rate_and_jacobian(u, T_EVAL)
    np.testing.assert_array_equal(f, model.rate(u, T_EVAL))
    bare = Switch().model()
    f_chi, f_s = forcing(T_EVAL)
    np.testing.assert_allclose(f - bare.rate(u, T_EVAL), np.append(f_chi, f_s), rtol=1e-12, atol=1e-18)


def test_overburden_states_flow_as_described():
    """The overburden states are what the test needs: all flowing at ``s = 0.7`` over two decades
    of ``q``; at ``s = 0.5`` jammed below, flowing above, each cell's ``s/P`` at least 1e-3 from
    its yield stress (so no difference step crosses yield)."""
    flowing = SWITCHES["overburden"]
    model = flowing.model()
    chi, s = model.split(flowing.state(model))
    q = model.flow(s, chi).q
    assert np.all(q > 0.0) and q.max() / q.min() > 100.0
    jammed = SWITCHES["overburden-jammed"]
    model = jammed.model()
    chi, s = model.split(jammed.state(model))
    q = model.flow(s, chi).q
    assert np.all(q[:8] == 0.0) and np.all(q[8:] > 0.0)
    assert np.min(np.abs(yield_stress(chi, jammed.params) - s / model.pressure.ratio)) > 1e-3


@pytest.mark.parametrize("drop", ["rate factor", "stress chain rule", "source factor"])
def test_jacobian_test_catches_a_missing_overburden_term(drop, monkeypatch):
    """Leaving out any one factor of the chain rule through ``s/P`` and ``sqrt(P)`` in the
    Jacobian (the rate left as it is) fails the finite-difference comparison: the model's
    matrix with ``dq/dchi`` lacking ``sqrt(P)`` in the stress row, ``dq/ds`` lacking ``1/P`` in
    the corner, or ``dS/ds`` lacking ``1/P`` in the column."""
    sw = SWITCHES["overburden"]
    model = sw.model()
    u = sw.state(model)
    chi, s = model.split(u)
    p = model.pressure
    st, src = model.flow(s, chi), model.source_terms(s, chi)
    right = model.rate_and_jacobian

    def wrong(u: np.ndarray, t: float):
        f, jac = right(u, t)
        if drop == "rate factor":
            return f, replace(jac, row=jac.row / p.root)
        if drop == "stress chain rule":
            return f, replace(jac, corner=-model.loading.scale * float(np.mean(st.dq_ds * p.ratio)))
        return f, replace(jac, column=jac.column + src.d_s * (p.ratio - 1.0))

    assert jacobian_mismatch(model, u, T_EVAL)["corner"] <= 1.0
    monkeypatch.setattr(model, "rate_and_jacobian", wrong)
    mismatch = jacobian_mismatch(model, u, T_EVAL)  # F (q, S) as it is
    assert max(mismatch.values()) > 10.0, mismatch
