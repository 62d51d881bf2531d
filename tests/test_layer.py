"""Tests of the 1D layer as a whole: uniform flow, localization, backends, model description.

* A uniform layer (no seed) must end on the homogeneous steady state of the
  physics core (``shearband.homogeneous.steady_state``), whether it is solved
  as one cell (the 0D path), on a grid (``layer.resolve = true``) or by the
  FiPy backend: at a steady uniform state diffusion vanishes and the layer's
  equations reduce to eq:X_ss2 with ``<q> = q(s, chi) = q_b``.
* A compact layer with a weak spot localizes there: a narrow band
  (``W/L < 0.3``) centred on the seed, also when the seed sits on a wall.
* FiPy and the native backward Euler solve the same discrete equations, so
  with the same fixed steps on the same mesh they give the same chi(y) and s.
* ``Simulation.describe()`` (the ``model`` entry of summary.json) names the
  terms a case runs.
"""
from __future__ import annotations

import numpy as np
import pytest

from shearband.io.case import case_from_dict
from shearband.physics.homogeneous import steady_state
from shearband.run.simulation import Simulation

#: The paper's four scenes: (material, tapping).
SCENES = [("sand", "off"), ("sand", "on"), ("glass", "off"), ("glass", "on")]
SCENE_IDS = [f"{m}-{t}" for m, t in SCENES]

Q_B = 1e-3
WIDTH = 100.0
CELLS = 400
DY = WIDTH / CELLS


def run(case):
    sim = Simulation(case)
    return sim, sim.run_in_memory()


# --- a uniform layer ends on the homogeneous steady state ------------------------------
def uniform_case(material, tapping, *, resolve, cells=CELLS, strain=30.0, initial=None, numerics=None):
    return case_from_dict({
        "material": {"preset": material},
        "tapping": {"preset": tapping},
        "layer": {"width": WIDTH, "cells": cells, "resolve": resolve},
        "loading": {"q": Q_B, "strain": strain, **({"s_initial": initial[1]} if initial else {})},
        "initial": {"chi": initial[0] if initial else 0.1},
        "numerics": numerics or {},
        "output": {"every": strain / 3},
    })


def assert_at_steady_state(case, frame):
    ss = steady_state(Q_B, case.params)
    np.testing.assert_allclose(frame.fields["chi"], ss.chi_ss, rtol=1e-8, atol=0.0)
    assert frame.stress == pytest.approx(ss.s_over_p, rel=1e-8)


@pytest.mark.parametrize("resolve, solved", [(False, 1), (True, 16)], ids=["0D", "grid"])
@pytest.mark.parametrize("material, tapping", SCENES, ids=SCENE_IDS)
def test_uniform_layer_reaches_the_homogeneous_steady_state(material, tapping, resolve, solved):
    """From chi = 0.1 and s = 0, the native default stepper reaches chi_ss and s/p to 1e-8 by strain 30.

    Measured (bdf2, rtol 1e-4): at strain 30 every scene on both paths is
    within 1.2e-10 of the theory; at strain 10 only within 8.6e-9, too close
    to 1e-8 to test there (the steps grow to hundreds of tau and the last
    approach is not monotone).
    """
    case = uniform_case(material, tapping, resolve=resolve, cells=16 if resolve else CELLS)
    sim, frames = run(case)
    assert sim.grid.cells == solved
    assert frames[0].fields["chi"].size == case.layer.cells  # 0D frames are broadcast to the cells
    assert frames[0].stress == 0.0 and frames[0].fields["chi"][0] == 0.1  # started far away
    assert_at_steady_state(case, frames[-1])


@pytest.mark.parametrize("material, tapping", [("sand", "off"), ("glass", "on")], ids=["sand-off", "glass-on"])
def test_uniform_layer_reaches_the_homogeneous_steady_state_with_fipy(material, tapping):
    """The FiPy backend on a 4-cell grid reaches chi_ss and s/p to 1e-8 by strain 30.

    Kept short (FiPy costs ~10 ms a sweep): it starts nearer the steady state
    (chi = 0.25, s = 0.4) with rtol = 1e-3, ~35 steps instead of ~360 from
    chi = 0.1.  Two scenes cover frictional noise on/off and tapping on/off.
    """
    import shearband.solvers.fipy  # noqa: F401  (a hard dependency: no skip)
    case = uniform_case(material, tapping, resolve=True, cells=4, initial=(0.25, 0.4),
                        numerics={"backend": "fipy", "rtol": 1e-3})
    sim, frames = run(case)
    assert sim.grid.cells == 4 and case.numerics.backend == "fipy"
    assert_at_steady_state(case, frames[-1])


# --- a seeded layer localizes at the seed -----------------------------------------------
def seeded_case(center, strain=0.02, cells=CELLS, **numerics):
    """Compact sand (chi = 0.1) with a weak spot (dchi = 0.1, w = 2) at ``center``."""
    return case_from_dict({
        "layer": {"width": WIDTH, "cells": cells},
        "loading": {"q": Q_B, "strain": strain},
        "initial": {"chi": 0.1, "perturbation": 0.1, "center": center, "width": 2.0},
        "numerics": numerics,
        "output": {"every": 0.005},
    })


def test_band_forms_at_a_mid_layer_seed_and_widens():
    """W/L < 0.3 at strains 0.005-0.02 (measured 0.049 .. 0.084), growing; centre on the seed."""
    sim, frames = run(seeded_case(50.0))
    y = sim.output_grid.centres
    widths = [f.observables["band_width"] for f in frames[1:]]
    assert all(w / WIDTH < 0.3 for w in widths)
    assert np.all(np.diff(widths) > 0.0)  # the band widens
    for f in frames[1:]:
        assert abs(f.observables["band_center"] - 50.0) <= DY
        assert abs(y[np.argmax(f.fields["q"])] - 50.0) <= DY
        assert f.observables["band_chi"] - f.observables["mean_chi"] > 0.05  # a hot band in a cold layer


@pytest.mark.parametrize("center, cell", [(0.0, 0), (WIDTH, CELLS - 1)], ids=["y=0", "y=L"])
def test_band_forms_at_a_wall_seed(center, cell):
    """A seed on a wall gives a band on that wall: q peaks in the wall cell, W/L < 0.3.

    ``band_center`` is the |q|-weighted mean position; the bulk creeping above
    yield (q ~ 7e-5 against ~1e-2 in the band) pulls it some grains toward
    L/2 (measured 3.8 .. 6.6 at strains 0.005 .. 0.02 for the seed at y = 0),
    so it is asked only to lie within 0.1 L of the wall.
    """
    sim, frames = run(seeded_case(center))
    for f in frames[1:]:
        assert f.observables["band_width"] / WIDTH < 0.3
        assert int(np.argmax(f.fields["q"])) == cell
        assert abs(f.observables["band_center"] - center) < 0.1 * WIDTH


def test_wall_band_is_the_mirror_of_the_other_wall():
    """Seeds at y = 0 and y = L give mirror-image fields (the layer is symmetric)."""
    _, low = run(seeded_case(0.0, strain=0.01))
    _, high = run(seeded_case(WIDTH, strain=0.01))
    for a, b in zip(low, high):
        np.testing.assert_allclose(a.fields["chi"], b.fields["chi"][::-1], rtol=1e-9)
        assert a.stress == pytest.approx(b.stress, rel=1e-9)


# --- FiPy and native backward Euler agree ------------------------------------------------
def test_fipy_and_native_backward_euler_agree_on_the_same_mesh():
    """Same mesh (50 cells), same fixed dt = 1 tau: chi(y) and s agree to 1e-8 at strains 0-0.02.

    Both backends solve ``M (u1 - u0) = dt F(u1)`` with the same source and
    arithmetic-mean face diffusivity, each until its increment is below
    ``newton_tol = 1e-10`` relative; backward Euler damps differences rather
    than amplifying them, so over 20 steps they can differ by ~20 x 1e-10.
    Measured: 1.3e-11 (chi) and 5e-12 (s).  A different face average or
    source would differ by ~1e-3.
    """
    import shearband.solvers.fipy  # noqa: F401  (a hard dependency: no skip)
    runs = {}
    for backend in ("native", "fipy"):
        case = seeded_case(50.0, cells=50, backend=backend, stepper="backward_euler", dt=1.0)
        runs[backend] = run(case)[1]
    native, fipy = runs["native"], runs["fipy"]
    assert [f.strain for f in native] == pytest.approx([0.0, 0.005, 0.01, 0.015, 0.02])
    assert native[-1].observables["steps"] == fipy[-1].observables["steps"] == 20
    for a, b in zip(native, fipy):
        np.testing.assert_allclose(b.fields["chi"], a.fields["chi"], rtol=1e-8, atol=0.0)
        assert b.stress == pytest.approx(a.stress, rel=1e-8, abs=1e-300)
    assert native[-1].observables["band_width"] / WIDTH < 0.3  # a band had formed


# --- the model description ----------------------------------------------------------------
def describe(material="sand", tapping="off", perturbation=0.1, resolve=False):
    case = case_from_dict({
        "material": {"preset": material},
        "tapping": {"preset": tapping},
        "layer": {"width": WIDTH, "cells": 40, "resolve": resolve},
        "loading": {"q": Q_B, "strain": 0.01},
        "initial": {"chi": 0.1, "perturbation": perturbation, "center": 50.0},
    })
    return Simulation(case).describe()


def test_uniform_case_is_described_as_0d_in_one_cell():
    model = describe(perturbation=0.0)
    assert "0D" in model["dimension"]
    assert model["cells_solved"] == 1
    assert model["terms"]["disorder_diffusion"] is False


def test_resolved_and_seeded_cases_are_1d():
    for model in (describe(perturbation=0.0, resolve=True), describe()):
        assert model["dimension"] == "1D" and "0D" not in model["dimension"]
        assert model["cells_solved"] == 40
        assert model["terms"]["disorder_diffusion"] is True


def test_glass_beads_have_no_frictional_noise_and_no_misalignment_volume():
    terms = describe(material="glass")["terms"]
    assert terms["frictional_noise"] is False
    assert terms["misalignment_volume"] is False
    sand = describe(material="sand")["terms"]
    assert sand["frictional_noise"] is True and sand["misalignment_volume"] is True


def test_tapping_term_follows_the_tapping_preset():
    assert describe(tapping="off")["terms"]["tapping"] is False
    assert describe(tapping="on")["terms"]["tapping"] is True


def test_description_names_loading_backend_and_stepper():
    model = describe()
    assert model["loading"] == "elastic"
    assert (model["backend"], model["stepper"]) == ("native", "bdf2")
    assert model["terms"]["stz_plasticity"] is True
