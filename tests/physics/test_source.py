"""Tests of shearband.physics.source: the source written with w = 1/chihat, at any rate.

Below q0 it must equal the paper's form with chihat; past q0 (no steady
state, w = 0) it is pure disordering ``eps0 Lambda Gamma``; it is continuous
at q0, and its derivatives have one-sided limits there whose difference is
the kink of w (``dw/dln q``: ``-1/A`` below, 0 above).  The derivatives are
checked against finite differences on cells below, at and above q0, and the
layer Jacobian on a state with a band past q0.  Then the runs that reach q0:
a compact layer driven fast, and a rate sweep of the default scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reference.physics import steady_balance

from shearband.case.validation import case_from_dict, load_case
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.homogeneous import stress_for_rate
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state, plastic_rate
from shearband.physics.source import chi_source
from shearband.physics.vft import chihat
from shearband.run.simulation import Simulation

SAND = make_parameters("sand", "off")
CASES = Path(__file__).resolve().parents[2] / "cases"
#: Compactivities that can flow past q0 (capacity 2 eps0 C0 Lambda > q0 needs chi > 0.91).
HOT_CHI = np.array([1.0, 1.3, 2.5])
REL_STEP = 1e-7
RTOL = 1e-6


def states_at(q_over_q0: np.ndarray, chi: np.ndarray, p) -> tuple[np.ndarray, np.ndarray]:
    """The (s, chi) pairs with ``q(s, chi) = q0 * q_over_q0`` that chi can carry, flattened.

    A rate at or above the capacity ``2 eps0 C0 Lambda(chi)`` has no stress and is left out.
    """
    r, c = (a.ravel() for a in np.meshgrid(q_over_q0, chi))
    s = stress_for_rate(p.q0 * r, c, p)
    keep = np.isfinite(s)
    assert keep.sum() >= 0.6 * keep.size
    return s[keep], c[keep]


def reference_source(s, chi, p):
    """The paper's form ``eps0 Lambda [Gamma (chihat - chi) - (xi + rho)(chi - theta)] / (chihat - theta)``."""
    st = local_state(s, chi, p)
    ch = chihat(np.abs(st.q), p)
    return p.eps0 * st.lam * steady_balance(st.gamma, ch, st.xi, chi, p) / (ch - p.theta)


def test_equals_the_chihat_form_below_q0(scene):
    """Below q0 the w form is the paper's chihat form, to 1e-12 (q from 1e-9 to 0.99 q0)."""
    s, chi = states_at(np.geomspace(5e-10, 0.99, 25), np.array([0.2, 0.5, 1.0, 2.0]), scene)
    s, chi = np.concatenate([s, -s]), np.concatenate([chi, chi])
    src = chi_source(s, chi, scene)
    assert np.any(src.value > 0.0) and np.any(src.value < 0.0)
    np.testing.assert_allclose(src.value, reference_source(s, chi, scene), rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(src.chihat, chihat(np.abs(src.local.q), scene), rtol=1e-14)


def test_pure_disordering_past_q0(scene):
    """At and past q0, w = 0: S = eps0 Lambda Gamma exactly, and chihat = inf."""
    s, chi = states_at(np.array([1.0 + 1e-9, 1.01, 1.3]), HOT_CHI, scene)
    src = chi_source(s, chi, scene)
    assert np.all(np.abs(src.local.q) >= scene.q0)
    np.testing.assert_array_equal(src.value, scene.eps0 * src.local.lam * src.local.gamma)
    assert np.all(src.chihat == np.inf)


def jump_at_q0(s, chi, p):
    """The predicted jump ``(below - above)`` of d_chi and d_s at q0, from the kink of w.

    ``dS/dw`` at ``w = 0`` is ``-eps0 Lambda (Gamma + xi + rho)(chi - theta)`` (with
    ``D = 1 - theta w``), and ``dw/dln q`` jumps from ``-1/A`` (below) to 0 (above).
    """
    st = local_state(s, chi, p)
    ds_dw = -p.eps0 * st.lam * (st.gamma + st.xi + p.rho) * (chi - p.theta)
    factor = ds_dw * (-1.0 / p.A) / st.q
    return factor * st.dq_dchi, factor * st.dq_ds


def test_continuous_at_q0_with_a_finite_kink(scene):
    """Approaching q0 from both sides (q = q0 (1 -+ d), d from 1e-3 to 1e-11, same chi):
    the gap in S shrinks like d (S is continuous), and the gaps in d_chi and d_s tend
    to the finite jump predicted by the kink of w (to 1e-6 at the smallest d)."""
    d = np.geomspace(1e-3, 1e-11, 9)
    for chi in HOT_CHI:
        s_lo = stress_for_rate(scene.q0 * (1.0 - d), np.full(d.size, chi), scene)
        s_hi = stress_for_rate(scene.q0 * (1.0 + d), np.full(d.size, chi), scene)
        lo, hi = chi_source(s_lo, np.full(d.size, chi), scene), chi_source(s_hi, np.full(d.size, chi), scene)
        assert np.all(lo.local.q < scene.q0) and np.all(hi.local.q > scene.q0)
        gap = np.abs(lo.value - hi.value) / np.abs(hi.value)
        # linear in d below d = 1e-5 (measured: gap ~ 22 d) and 2e-10 at d = 1e-11
        assert np.all(gap[2:] / d[2:] <= 1.5 * gap[2] / d[2]) and gap[-1] < 1e-9
        jump_chi, jump_s = jump_at_q0(s_hi, np.full(d.size, chi), scene)
        assert np.all(np.abs(jump_chi) > 1e-3 * np.abs(hi.d_chi))  # a real kink, not a zero
        np.testing.assert_allclose((lo.d_chi - hi.d_chi)[-1], jump_chi[-1], rtol=1e-6)
        np.testing.assert_allclose((lo.d_s - hi.d_s)[-1], jump_s[-1], rtol=1e-6)
        assert np.all(np.isfinite(lo.d_chi)) and np.all(np.isfinite(hi.d_s))


def one_sided_or_central(f, x, direction) -> np.ndarray:
    """Derivative of ``f`` at ``x`` by differences of relative step ``REL_STEP``.

    ``direction`` 0: central; +-1: the second-order one-sided difference
    ``(-3 f(x) + 4 f(x + h) - f(x + 2h)) / 2h`` towards ``direction``.
    """
    h = REL_STEP * np.abs(x)
    central = (f(x + h) - f(x - h)) / ((x + h) - (x - h))
    hs = np.where(direction == 0, h, direction * h)
    side = (-3.0 * f(x) + 4.0 * f(x + hs) - f(x + 2.0 * hs)) / (2.0 * hs)
    return np.where(direction == 0, central, side)


@pytest.mark.parametrize("variable", ["chi", "s"])
def test_derivatives_below_at_and_above_q0(scene, variable):
    """d_chi and d_s equal finite differences of S on cells below, at and above q0.

    Cells within 1e-4 of q0 (q = q0 (1 +- 1e-6) and q = q0 itself) are differenced
    one-sidedly, away from q0 (towards the side the cell is on; a cell exactly at
    q0 is on the w = 0 side), the others centrally; none straddles the kink.
    """
    targets = np.array([1e-3, 0.3, 0.9, 1.0 - 1e-6, 1.0, 1.0 + 1e-6, 1.1, 1.6])
    s, chi = states_at(targets, HOT_CHI, scene)
    src = chi_source(s, chi, scene)
    q = src.local.q
    assert np.any(q < scene.q0) and np.any(q > scene.q0) and np.any(np.abs(q / scene.q0 - 1.0) < 1e-12)
    near = np.abs(q / scene.q0 - 1.0) < 1e-4
    side = np.where(q >= scene.q0, 1.0, -1.0)
    if variable == "s":
        f = lambda x: chi_source(x, chi, scene).value  # noqa: E731
        x, analytic, slope = s, src.d_s, src.local.dq_ds
    else:
        f = lambda x: chi_source(s, x, scene).value  # noqa: E731
        x, analytic, slope = chi, src.d_chi, src.local.dq_dchi
    direction = np.where(near, side * np.sign(slope), 0.0)
    numeric = one_sided_or_central(f, x, direction)
    scale = np.abs(analytic) + np.abs(src.value / x)
    err = np.abs(analytic - numeric)
    worst = int(np.argmax(err / scale))
    assert np.all(err <= RTOL * scale), (variable, q[worst], analytic[worst], numeric[worst])


def test_layer_jacobian_with_a_band_past_q0():
    """The layer Jacobian (source, diffusion, stress row) equals central differences of F
    on a state whose band flows past q0 (q from 1e-4 to 1.7 q0; no cell within 1e-3 of q0)."""
    grid = Grid(20.0, 24)
    model = LayerModel(SAND, grid, ElasticLoading(0.1, 100.0), ell=1.0)
    chi = 0.3 + 2.2 * np.exp(-((grid.centres - 9.0) ** 2) / 10.0)
    s = 3.0
    q = plastic_rate(s, chi, SAND)
    assert q.max() > 1.5 * SAND.q0 and np.sum(q < SAND.q0) > 5
    assert np.min(np.abs(q / SAND.q0 - 1.0)) > 1e-3
    u = np.append(chi, s)
    _, jac = model.rate_and_jacobian(u, 0.0)
    dense = jac.to_sparse().toarray()
    numeric = np.empty_like(dense)
    for j in range(u.size):
        h = 1e-6 * abs(u[j])
        up, um = u.copy(), u.copy()
        up[j] += h
        um[j] -= h
        numeric[:, j] = (model.rate(up, 0.0) - model.rate(um, 0.0)) / (up[j] - um[j])
    row_scale = np.max(np.abs(dense) * np.abs(u)[None, :], axis=1, keepdims=True)
    assert np.all(np.abs(dense - numeric) <= 1e-6 * np.abs(dense) + 1e-9 * row_scale / np.abs(u)[None, :])


# --- runs that reach q0 ------------------------------------------------------------
def fast_case(cells: int) -> dict:
    """Compact sand (chi = 0.1, seed 0.02) driven at q_b = 0.1 through a soft spring (mu = 100)."""
    return {
        "material": {"preset": "sand"},
        "tapping": {"preset": "off"},
        "layer": {"width": 50.0, "cells": cells},
        "loading": {"q": 0.1, "mode": "elastic", "mu": 100.0, "s_initial": 0.0, "strain": 2.0},
        "initial": {"chi": 0.1, "perturbation": 0.02, "center": 25.0, "width": 2.0},
        "transport": {"c0": 1.0, "ell": 1.0},
    }


def run_recording(case):
    """Run in memory; return the frames and the largest |q| / q0 and stress over all steps."""
    sim = Simulation(case)
    seen = {"q": 0.0, "s": 0.0}

    def on_step(state) -> None:
        q = np.abs(plastic_rate(state.u[-1], state.u[:-1], case.params))
        seen["q"] = max(seen["q"], float(q.max()) / case.params.q0)
        seen["s"] = max(seen["s"], float(state.u[-1]))

    frames = sim.run_in_memory(on_step)
    return frames, seen


def check_fast_run(cells: int):
    frames, seen = run_recording(case_from_dict(fast_case(cells)))
    assert frames[-1].strain == pytest.approx(2.0, rel=1e-12)
    assert all(f.is_finite() for f in frames)
    assert seen["q"] > 2.0  # the band ran well past q0 (where runs used to stop at strain 0.095)
    return frames, seen


def test_fast_compact_layer_runs_past_q0():
    """The compact layer at q_b = 0.1 (N = 200) reaches strain 2: the seed's band flows at up to
    2.5 q0 (chi ~ 14) after an elastic peak s/p ~ 9.4, then the layer relaxes to s/p ~ 0.56."""
    frames, seen = check_fast_run(200)
    assert 9.0 < seen["s"] < 10.0
    assert 0.5 < frames[-1].stress < 0.65


@pytest.mark.slow
def test_fast_compact_layer_runs_past_q0_refined():
    """The same at N = 800: it finishes, with the stress peak of N = 200 to 1e-4."""
    _, coarse = check_fast_run(200)
    _, fine = check_fast_run(800)
    assert fine["s"] == pytest.approx(coarse["s"], rel=1e-4)


def sweep_point(q_b: float, cells: int, strain: float):
    case = load_case(
        CASES / "sand_localizing.toml",
        [f"layer.cells={cells}", f"loading.q={q_b!r}", f"loading.strain={strain!r}", f"output.every={strain / 4!r}"],
    )
    frames, seen = run_recording(case)
    assert frames[-1].strain == pytest.approx(strain, rel=1e-12)
    assert all(f.is_finite() for f in frames)
    return seen["q"]


def test_rate_sweep_of_the_default_scene():
    """The default scene (N = 100, to strain 1) finishes at 12 rates q_b = 1e-6 ... 0.5;
    before w = 1/chihat the four fastest stopped (non-finite residual) as a cell reached q0."""
    peaks = [sweep_point(float(q_b), 100, 1.0) for q_b in np.geomspace(1e-6, 0.5, 12)]
    assert sum(p > 1.0 for p in peaks) >= 4
