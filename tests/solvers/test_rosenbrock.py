"""The Rosenbrock schemes rodas4p and ros34pw2: tableau, L-stability, rigid loading, exact resume.

Their orders (rodas4p 4, ros34pw2 3 in dt, elastic and rigid, and error ~
rtol under adaptive control) are checked with every other one-step scheme
in ``tests/solvers/test_mms.py``; the bordered LU of the stage matrix in
``tests/model/test_bordered.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from mms import native, run_controller
from run_helpers import resume_between_frames

from shearband.case.validation import case_from_dict
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state
from shearband.run.simulation import Simulation
from shearband.solvers.registry import entry
from shearband.solvers.rosenbrock import (
    ROS34PW2_ALPHA,
    ROS34PW2_B,
    ROS34PW2_B_HAT,
    ROS34PW2_GAMMA,
    Ros34PW2,
)

SAND = make_parameters("sand", "off")


def scene(cells: int, strain: float, mode: str = "elastic", chi: float = 0.08, seed: float = 0.02, **numerics) -> dict:
    """The localizing benchmark scene (L = 50, seed at mid-layer), small."""
    return {
        "material": {"preset": "sand"},
        "tapping": {"preset": "off"},
        "layer": {"width": 50.0, "cells": cells},
        "loading": {"q": 1e-3, "mode": mode, "mu": 100.0, "strain": strain},
        "initial": {"chi": chi, "perturbation": seed, "center": 25.0, "width": 2.0},
        "numerics": {"stepper": "rodas4p", **numerics},
        "output": {"every": strain / 4},
    }


def diffusion_model() -> LayerModel:
    """Constant diffusivity D = 1, no source, 16 cells on L = 4 (checkerboard eigenvalue -4D/dy^2 = -64)."""
    return LayerModel(SAND, Grid(4.0, 16), ElasticLoading(1e-3, 100.0), source=False, diffusivity=1.0)


def checkerboard(u: np.ndarray) -> float:
    chi = u[:-1]
    return float(abs(np.mean(chi * (-1.0) ** np.arange(chi.size))))


def damping(dt: float, stepper: str = "rodas4p") -> float:
    """The checkerboard's amplitude after one step of ``dt``, relative to before."""
    model = diffusion_model()
    u0 = np.append(0.2 + 0.01 * (-1.0) ** np.arange(16), 0.3)
    state = run_controller(native(model, stepper), u0, dt, dt=dt)
    assert abs(np.mean(state.u[:-1]) - np.mean(u0[:-1])) < 1e-12  # no flux through the walls
    return checkerboard(state.u) / checkerboard(u0)


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_huge_steps_damp_the_stiffest_mode_like_one_over_h_lambda(stepper):
    """L-stability: the stability function vanishes at infinity, like ``1/(h lambda)``.

    Pure diffusion (constant D = 1, source off) on 16 cells,
    chi = 0.2 + 0.01 (-1)^i: the checkerboard is an eigenvector of the
    chi block (eigenvalue -64) and one fixed step multiplies it by
    ``R(h lambda)``.  For a stiffly accurate (L-stable) scheme
    ``R(z) = O(1/z)`` as ``z -> -inf``: at ``h lambda = -6400`` the mode
    is below 1e-2, and ten times the step damps it about ten times more
    (factor between 5 and 20).  An A-stable scheme that is not L-stable
    tends to ``|R(inf)| > 0`` (Crank-Nicolson: 1) and gives a factor near 1.
    """
    r100, r1000 = damping(100.0, stepper), damping(1000.0, stepper)
    assert r100 < 1e-2
    assert 5.0 < r100 / r1000 < 20.0


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_rigid_loading_is_supported_and_holds_the_constraint(stepper):
    """Rigid loading (the algebraic stress row) runs, and every frame carries q_b.

    The registry lists rigid loading for rodas4p; the localizing scene with
    rigid loading (chi = 0.1 with a seed 0.1, which can carry q_b) on 100
    cells to strain 0.2: the layer average of q must
    equal q_b at every frame to 1e-10 relative (the stages meet it only to
    the local error, 1.4e-7 here, before the stress is put back on the
    constraint), and the run agrees with
    bdf2 at a tight tolerance in the final stress to 1e-5 relative.
    """
    assert "rigid" in entry("native", stepper).loadings
    sim = Simulation(case_from_dict(scene(100, 0.2, mode="rigid", chi=0.1, seed=0.1, stepper=stepper, rtol=1e-4)))
    frames = sim.run_in_memory()
    for f in frames[1:]:
        q = local_state(f.stress, f.fields["chi"], SAND).q
        assert abs(np.mean(q) / 1e-3 - 1.0) < 1e-10
    ref = Simulation(
        case_from_dict(scene(100, 0.2, mode="rigid", chi=0.1, seed=0.1, stepper="bdf2", rtol=1e-8, atol=1e-12))
    ).run_in_memory()
    assert abs(frames[-1].stress / ref[-1].stress - 1.0) < 1e-5


def test_resume_from_a_checkpoint_between_frames_is_exact(tmp_path):
    """A run continued from a checkpoint written mid-segment ends bit for bit where the uninterrupted one does.

    The localizing scene on 60 cells to strain 0.05.  The uninterrupted run
    records its state after step 25 (between frames, the predictive
    controller's memory in its history); that state goes through
    ``save_checkpoint``/``read_checkpoint`` and a new Simulation (a fresh
    stepper, no cached Jacobian) continues it to the end.  u, dt and the
    step counts must be identical.
    """
    state, mid, resumed = resume_between_frames(case_from_dict(scene(60, 0.05)), 25, tmp_path)
    assert mid.history.control.accepted_dt is not None
    assert np.array_equal(resumed.u, state.u)
    assert resumed.dt == state.dt
    assert (resumed.steps, resumed.rejected) == (state.steps, state.rejected)


@pytest.mark.parametrize("stepper", ["rodas4p", "ros34pw2"])
def test_resume_with_the_regrowth_cap_active_is_exact(tmp_path, stepper):
    """The same resume, taken after step 6 of a loose run (rtol 0.1, to strain 0.5) where a failed
    stage (chi <= 0) has just set the controller's regrowth cap: the cap goes through the checkpoint
    in the history and the resumed run ends bit for bit where the uninterrupted one does."""
    case = case_from_dict(scene(60, 0.5, stepper=stepper, rtol=0.1, atol=1e-5))
    state, mid, resumed = resume_between_frames(case, 6, tmp_path)
    assert mid.history.control.regrowth_cap is not None and state.rejected > 0
    assert np.array_equal(resumed.u, state.u)
    assert resumed.dt == state.dt
    assert (resumed.steps, resumed.rejected) == (state.steps, state.rejected)


def test_ros34pw2_tableau_meets_the_order_conditions():
    """ROS34PW2's coefficients: order 3 for b, order 2 for b_hat, stiffly accurate.

    With ``beta = alpha + Gamma`` (off the diagonal), ``beta'_i = sum_j beta_ij``,
    ``alpha_i = sum_j alpha_ij``: ``sum b = 1``, ``b.beta' = 1/2 - gamma``,
    ``b.alpha^2 = 1/3``, ``b.beta beta' = 1/6 - gamma + gamma^2`` (Hairer &
    Wanner IV.7, Table 7.1), the first two for ``b_hat``, and ``b_hat`` not
    of order 3 (else the error estimate would vanish).  Stiffly accurate:
    in the transformed variables ``m_i = a_si`` (i < s) and ``m_s = 1``.
    A mistyped digit in a coefficient breaks one of these by far more than 1e-12.
    """
    alpha, big_gamma, b, b_hat = ROS34PW2_ALPHA, ROS34PW2_GAMMA, ROS34PW2_B, ROS34PW2_B_HAT
    g = big_gamma[0, 0]
    beta = alpha + big_gamma - np.diag(np.diag(big_gamma))
    bp, al = beta.sum(axis=1), alpha.sum(axis=1)

    def conditions(w):
        return [
            w.sum() - 1.0,
            w @ bp - (0.5 - g),
            w @ al**2 - 1.0 / 3.0,
            w @ beta @ bp - (1.0 / 6.0 - g + g * g),
        ]

    assert np.max(np.abs(conditions(b))) < 1e-12
    assert np.max(np.abs(conditions(b_hat)[:2])) < 1e-12
    assert np.max(np.abs(conditions(b_hat)[2:])) > 1e-3
    tab = Ros34PW2.tableau
    assert np.max(np.abs(tab.m[:-1] - tab.a[-1, :-1])) < 1e-12 and abs(tab.m[-1] - 1.0) < 1e-12
