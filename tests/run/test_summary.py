"""summary.json: the band section, the theory at q_b and at the band's rate, band against theory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shearband import __version__
from shearband.case.validation import case_from_dict
from shearband.physics.homogeneous import steady_state
from shearband.physics.observables import MISSING_COLUMNS
from shearband.physics.theory_table import ACCURACY
from shearband.run.band import BandTracker
from shearband.run.simulation import Simulation
from shearband.run.summary import summary


def localizing():
    return case_from_dict(
        {
            "layer": {"width": 20.0, "cells": 40},
            "loading": {"q": 1e-3, "strain": 0.02},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0},
            "output": {"every": 0.005},
        }
    )


@pytest.fixture(scope="module")
def ran():
    case = localizing()
    sim = Simulation(case)
    tracker = BandTracker()
    result = sim.run([tracker])
    assert result.finished
    return case, sim, result.state, tracker


def test_summary_sets_the_band_beside_the_theory(ran):
    """Every theory value is the steady state at the rate it names (the run's table: within
    its ACCURACY of the root search); the JSON is strict."""
    case, sim, state, tracker = ran
    out = summary(case, sim, state, {"status": "finished"}, 1.0, len(sim.times), sections={"band": tracker.summary()})
    json.dumps(out, allow_nan=False)  # what atomic_write_json demands
    assert out["version"] == __version__
    assert out["band"] == tracker.summary()
    p = case.params
    at_q_b = steady_state(1e-3, p)
    theory = out["homogeneous_theory"]
    assert theory["at_q_b"]["chi_ss"] == pytest.approx(at_q_b.chi_ss, rel=ACCURACY)
    expected = case.layer.width * (at_q_b.v_over_v0 - np.mean(sim.v_initial))
    assert theory["dilation_uniform_at_q_b"] == pytest.approx(expected, rel=1e-9)
    final = out["final"]
    assert final["band"] is True and final["band_count"] >= 1
    assert theory["at_band_rate"]["chi_ss"] == pytest.approx(steady_state(final["band_rate"], p).chi_ss, rel=ACCURACY)
    assert final["hom_chi_qband"] == pytest.approx(theory["at_band_rate"]["chi_ss"], rel=1e-12)
    narrow = out["band_vs_theory"]["narrowest"]
    band = out["band"]["narrowest"]
    assert narrow["band_chi"] == band["band_chi"] and narrow["strain"] == out["band"]["narrowest_band_strain"]
    at_rate = steady_state(band["band_rate"], p)
    assert narrow["chi_ss_at_band_rate"] == pytest.approx(at_rate.chi_ss, rel=ACCURACY)
    assert narrow["s_over_p_at_band_rate"] == pytest.approx(at_rate.s_over_p, rel=ACCURACY)
    assert narrow["v_over_v0_at_band_rate"] == pytest.approx(at_rate.v_over_v0, rel=ACCURACY)
    assert out["band_vs_theory"]["final"]["band_chi"] == final["band_chi"]


def test_summary_without_sections(ran):
    """The old call (no trackers) still works: no band section, no narrowest comparison."""
    case, sim, state, _ = ran
    out = summary(case, sim, state, {"status": "finished"}, 1.0, len(sim.times))
    json.dumps(out, allow_nan=False)
    assert "band" not in out
    assert out["band_vs_theory"]["narrowest"] is None
    assert out["band_vs_theory"]["final"] is not None


def test_a_summary_of_values_that_are_not_finite_is_still_strict_json(ran, monkeypatch):
    """A theory (or an observable) that comes out NaN is null: the summary is always writable."""
    import shearband.run.summary as module

    case, sim, state, tracker = ran
    monkeypatch.setattr(module, "theory_at", lambda q, params: (np.nan, np.inf, 1.0))
    data = summary(case, sim, state, {"status": "finished"}, 1.0, len(sim.times), {"band": tracker.summary()})
    json.dumps(data, allow_nan=False)
    assert data["homogeneous_theory"]["at_q_b"] == {
        "q": case.loading.q,
        "chi_ss": None,
        "s_over_p": None,
        "v_over_v0": 1.0,
    }


def test_a_state_without_a_band_has_null_band_measures(ran):
    """The initial state (at rest: no band): summary.json's final band is false, its band
    measures and the theory at band_rate null, band_count 0; the rest finite numbers."""
    case, sim, _, _ = ran
    out = summary(case, sim, sim.initial_state(), {"status": "finished"}, 1.0, 0)
    json.dumps(out, allow_nan=False)
    final = out["final"]
    assert final["band"] is False and final["band_count"] == 0
    for key in MISSING_COLUMNS:
        assert final[key] is None, key
    for key in ("mean_chi", "dilation"):  # (participation width and contrast: null at rest)
        assert isinstance(final[key], float), key
    assert out["homogeneous_theory"]["at_band_rate"] is None
    assert out["homogeneous_theory"]["at_q_b"] is not None
    assert out["band_vs_theory"]["final"]["band_width"] is None
