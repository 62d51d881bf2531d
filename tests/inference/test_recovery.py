"""Recovery: data made by the homogeneous model at Table I, fitted from a start 30 % off.

20 rates across omega = 0.01 .. 100 rad/s (the experiment's range), the thickness
change relative to the lowest rate, tapping off and on as two data sets sharing the
material's parameters (the paper's Fig. 1), noise of 1 % of each curve's span
(:mod:`shearband.inference.synthetic`).  The fit must converge and put every true
value within 2 standard errors, none of them flagged as unconstrained.  The start
is 30 % off each true value, alternately above and below.

The 4-parameter sets are the slow tier (a few seconds each).  Sand's 4 are the
material's noise (xi0, beta), its volume (eps1) and the tapping compactivity;
glass's add the stress (s/p against omega, tapping off and on) to its thickness
change, since the thickness of glass alone leaves theta and s0 correlated beyond
0.99 (tested as such in test_honest.py).
"""

from __future__ import annotations

import pytest
from fit_helpers import TABLE_I, fill_with_model, tapping_sets, write_fit

from shearband.inference.fit import run_fit
from shearband.inference.spec import load_fit

BOUNDS = {
    "material.xi0": [0.2, 5.0],
    "material.beta": [2.0, 200.0],
    "material.eps_a": [0.01, 0.3],
    "material.eps1": [0.05, 1.0],
    "material.s0": [0.1, 2.0],
    "tapping.theta": [0.05, 0.29],
    "tapping.rho": [1e-5, 1e-2],
}
TAPPED = {"tapping.theta", "tapping.rho"}  # free in the tapping-on data set only
LOG = {"material.beta", "tapping.rho"}

CASES = {
    "sand-2": ("sand", ("material.xi0", "material.eps_a"), ()),
    "glass-2": ("glass", ("material.eps1", "tapping.theta"), ()),
    "sand-4": ("sand", ("material.xi0", "material.beta", "material.eps1", "tapping.theta"), ()),
    "glass-4": ("glass", ("material.eps1", "tapping.theta", "tapping.rho", "material.s0"), ("s_over_p",)),
}


def recover(tmp_path, material, keys, extra_observables, seed=1):
    datasets = tapping_sets(material)
    for observable in extra_observables:
        datasets += tapping_sets(material, observable, "1")
    parameters = {}
    for i, key in enumerate(keys):
        start = TABLE_I[key] * (1.3 if i % 2 == 0 else 0.7)
        entry = {"start": start, "bounds": BOUNDS[key]}
        if key in LOG:
            entry["scale"] = "log"
        if key in TAPPED:
            entry["data"] = [d["name"] for d in datasets if d["set"]["tapping.preset"] == "on"]
        parameters[key] = entry
    spec = fill_with_model(load_fit(write_fit(tmp_path, datasets, parameters)), {k: TABLE_I[k] for k in keys}, seed)
    return run_fit(spec)


@pytest.mark.parametrize(
    "name",
    [
        "sand-2",
        "glass-2",
        pytest.param("sand-4", marks=pytest.mark.slow),
        pytest.param("glass-4", marks=pytest.mark.slow),
    ],
)
def test_recovers_table_one_within_two_standard_errors(tmp_path, name):
    material, keys, extra = CASES[name]
    result = recover(tmp_path, material, keys, extra)
    assert result.converged, result.message
    assert result.unconstrained == ()
    for key in keys:
        error = result.standard_errors[key]
        assert 0.0 < error < 0.1 * BOUNDS[key][1]
        assert abs(result.values[key] - TABLE_I[key]) < 2.0 * error, (key, result.values[key], error)
    # the start was 30 % off: the fit moved every parameter to within 2 errors of the truth
    assert 0.5 < result.reduced_chi_square < 2.0
