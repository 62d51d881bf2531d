"""Tests of the 1D layer as a whole: localization and the model description.

(The uniform limit is tested in ``test_limits.py``, the backends against each
other in ``tests/solvers/test_fipy.py``.)

* A compact layer with a weak spot localizes there: a narrow band
  (``W/L < 0.3``) centred on the seed, also when the seed sits on a wall.
* ``Simulation.describe()`` (the ``model`` entry of summary.json) names the
  terms a case runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.case.validation import case_from_dict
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


# --- a seeded layer localizes at the seed -----------------------------------------------
def seeded_case(center, strain=0.02, cells=CELLS, **numerics):
    """Compact sand (chi = 0.1) with a weak spot (dchi = 0.1, w = 2) at ``center``."""
    return case_from_dict(
        {
            "layer": {"width": WIDTH, "cells": cells},
            "loading": {"q": Q_B, "strain": strain},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": center, "width": 2.0},
            "numerics": numerics,
            "output": {"every": 0.005},
        }
    )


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

    ``band_center`` is the midpoint of the half-maximum piece that holds
    ``q_max``; that piece runs from the wall some grains into the layer, so
    the centre is asked only to lie within 0.1 L of the wall.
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
# --- the model description ----------------------------------------------------------------
def describe(material="sand", tapping="off", perturbation=0.1, resolve=False):
    case = case_from_dict(
        {
            "material": {"preset": material},
            "tapping": {"preset": tapping},
            "layer": {"width": WIDTH, "cells": 40, "resolve": resolve},
            "loading": {"q": Q_B, "strain": 0.01},
            "initial": {"chi": 0.1, "perturbation": perturbation, "center": 50.0},
        }
    )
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
    assert (model["backend"], model["stepper"]) == ("native", "rodas4p")
    assert model["terms"]["stz_plasticity"] is True
