"""MCMC: a short chain from the least-squares optimum writes its posterior (the [fit] extra).

eps1 and eps_a are free (eq:V4's parameters: a sample costs eq:V4 at the kept steady
state), so the chain is short to run; the coverage of its intervals is the slow tier's
test_coverage.py.
"""

from __future__ import annotations

import csv
import json

import pytest
from fit_helpers import TABLE_I, fill_with_model, tapping_sets, write_fit

from shearband.cli import main
from shearband.inference.spec import load_fit

pytest.importorskip("emcee")


@pytest.mark.slow
def test_a_chain_from_the_optimum_writes_its_posterior(tmp_path, capsys):
    keys = ("material.eps1", "material.eps_a")
    parameters = {
        "material.eps1": {"start": 0.25, "bounds": [0.05, 1.0]},
        "material.eps_a": {"start": 0.12, "bounds": [0.01, 0.3]},
    }
    # (eps_a's optimum is narrow: eq:V4's misalignment term switches off at chi_c = 2 eps_a / epsZ;
    # from (0.25, 0.12) least squares alone stops in a local minimum, so twelve starts: with
    # four, seeds 1-3 ended at the local one, eps1 ~ 0.54)
    # (a chain long enough that R-hat < 1.1 holds for any random stream, not one seed's luck)
    method = {"name": "mcmc", "walkers": 16, "steps": 600, "burn": 100, "seed": 4, "min_ess": 50, "max_rhat": 1.1}
    method["starts"] = 12
    spec = load_fit(write_fit(tmp_path, tapping_sets("sand")[:1], parameters, method=method))
    spec = fill_with_model(spec, {k: TABLE_I[k] for k in keys}, 8)
    out = tmp_path / "out"
    assert main(["fit", spec.source, "--out", str(out)]) == 0
    assert "posterior" in capsys.readouterr().out
    fit = json.loads((out / "fit.json").read_text())
    assert fit["status"] == "converged" and fit["mcmc"]["converged"]
    assert fit["mcmc"]["samples"] == 16 * 500 and fit["mcmc"]["evaluations"] == 16 * 601  # (and the start)
    for key in keys:
        entry = fit["parameters"][key]
        post = entry["posterior"]
        assert post["rhat"] <= 1.1 and post["ess"] >= 50
        # the posterior and least squares agree within their errors (1 % noise: nearly Gaussian)
        assert abs(post["median"] - entry["value"]) < entry["standard_error"]
        assert post["interval_95"][0] < TABLE_I[key] < post["interval_95"][1]
    with open(out / "chain.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [*keys, "log_posterior"] and len(rows) == 1 + 16 * 500
    assert (out / "corner.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_the_chain_diagnostics_are_arvizs():
    """R-hat and ESS of :func:`chain_diagnostics` against ArviZ's ``rhat`` and ``ess`` (its
    import alone takes seconds: slow tier), on correlated chains with a drifting walker."""
    import warnings

    import numpy as np

    from shearband.inference.stats import chain_diagnostics

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import arviz
    rng = np.random.default_rng(11)
    steps, walkers = 400, 6
    noise = rng.standard_normal((steps, walkers, 2))
    chain = np.zeros_like(noise)
    for t in range(1, steps):  # AR(1) chains of lag-one correlation 0.9
        chain[t] = 0.9 * chain[t - 1] + noise[t]
    chain[:, 0, 1] += np.linspace(0.0, 3.0, steps)  # one walker drifts: R-hat above 1
    rhat, ess = chain_diagnostics(chain)
    data = arviz.convert_to_dataset({"theta": np.swapaxes(chain, 0, 1)})
    np.testing.assert_allclose(rhat, arviz.rhat(data)["theta"].values, rtol=1e-10)
    np.testing.assert_allclose(ess, arviz.ess(data)["theta"].values, rtol=1e-10)
    assert rhat[1] > 1.05 and rhat[1] > rhat[0]
