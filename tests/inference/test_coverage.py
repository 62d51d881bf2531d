"""Coverage: the 95 % intervals contain the truth in 90-99 % of synthetic data sets.

Sand without tapping, the thickness change relative to the lowest rate at 20 rates
(omega = 0.01 .. 100 rad/s), 1 % noise, Table I as the truth; each data set is a
new noise draw (seeded), fitted from the truth.  Least squares: 200 data sets, free
xi0 and eps_a, the interval ``v +- t sigma`` with the covariance scaled by the reduced
chi-square.  MCMC: 40 data sets, free eps1 and eps_a (the parameters of eq:V4 alone:
each of the 48 000 samples of a chain costs eq:V4 at the steady state kept for the
other parameters, not a root search), the 2.5-97.5 percentile interval, each chain
converged (ArviZ's R-hat <= 1.01, ESS >= 400).  With 200 (40) data sets a true
coverage of 95 % falls in 90-99 % with probability 0.998 (0.93).  Slow tier: some
two minutes (least squares) and ten (MCMC) on a shared 2-core machine.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fit_helpers import TABLE_I, tapping_sets, write_fit

from shearband.inference.fit import run_fit
from shearband.inference.spec import load_fit
from shearband.inference.synthetic import synthesize, truth_values

pytestmark = pytest.mark.slow


def coverage(tmp_path, keys, bounds, sets, seed, method=None):
    parameters = {k: {"start": TABLE_I[k], "bounds": b} for k, b in zip(keys, bounds)}
    spec = load_fit(write_fit(tmp_path, tapping_sets("sand")[:1], parameters, method=method))
    truth = {k: TABLE_I[k] for k in keys}
    exact = truth_values(spec, truth)
    rng = np.random.default_rng(seed)
    hits = np.zeros(len(keys))
    for _ in range(sets):
        ((y, sigma),) = synthesize(spec, truth, 0.01, rng, exact=exact)
        data = replace(spec.datasets[0], table=replace(spec.datasets[0].table, y=y, sigma=sigma))
        result = run_fit(replace(spec, datasets=(data,)))
        assert result.converged, result.message
        interval = result.posterior.interval if result.posterior is not None else result.uncertainty.interval
        hits += [interval[i, 0] <= truth[k] <= interval[i, 1] for i, k in enumerate(keys)]
    print(f"coverage of {', '.join(keys)} over {sets} data sets: {hits / sets}")  # (docs/fitting.md)
    return hits / sets


def test_least_squares_intervals_cover_the_truth(tmp_path):
    fractions = coverage(tmp_path, ("material.xi0", "material.eps_a"), ([0.2, 5.0], [0.01, 0.3]), 200, seed=26)
    assert np.all((fractions >= 0.90) & (fractions <= 0.99)), fractions


def test_mcmc_intervals_cover_the_truth(tmp_path):
    pytest.importorskip("emcee")
    # (3000 steps: at 2000 one chain of the 40 ended at R-hat 1.011)
    method = {"name": "mcmc", "walkers": 16, "steps": 3000, "burn": 600, "seed": 3}
    fractions = coverage(tmp_path, ("material.eps1", "material.eps_a"), ([0.05, 1.0], [0.01, 0.3]), 40, 27, method)
    assert np.all((fractions >= 0.90) & (fractions <= 0.99)), fractions
