"""The resolved layer: data made by steady runs of the layer, fitted by steady runs of the layer.

The rheometer study's scene (cases/fits/rheometer_scene.toml: the experiment's cell, G
from experiment.gravity, N = 100), sand without tapping, the thickness change relative
to the slowest of 6 rates (omega = 0.03 .. 30 rad/s), 1 % noise; free xi0 and theta from
a start 30 % off, on two worker processes.  Slow tier (tens of minutes on a shared
2-core machine).  A second fit of the same data in the same directory with --resume
reads every point from the first fit's runs and starts none.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from fit_helpers import SCENE, write_fit

from shearband.cli import main
from shearband.inference.fit import run_fit
from shearband.inference.layer import LayerModel
from shearband.inference.spec import load_fit
from shearband.inference.synthetic import synthesize, write_csv

pytestmark = [pytest.mark.slow, pytest.mark.system]

OMEGA = np.geomspace(0.03, 30.0, 6)
TRUTH = {"material.xi0": 1.2, "tapping.theta": 0.2}
PARAMETERS = {
    "material.xi0": {"start": 1.56, "bounds": [0.6, 2.4]},
    "tapping.theta": {"start": 0.14, "bounds": [0.1, 0.28]},
}


def layer_data(tmp_path):
    """The fit file and its data, made by the layer at TRUTH (runs in tmp_path/truth)."""
    sets = [{"file": "off.csv", "x": OMEGA, "relative_to": "lowest", "set": {"tapping.preset": "off"}}]
    fit = write_fit(tmp_path, sets, PARAMETERS, model="layer", case=SCENE)
    spec = load_fit(fit)
    (tmp_path / "truth").mkdir()
    model = LayerModel(spec, tmp_path / "truth", workers=2)
    ((y, sigma),) = synthesize(spec, TRUTH, 0.01, np.random.default_rng(6), model=model)
    write_csv(tmp_path / "off.csv", "omega", OMEGA, "thickness_change", "mm", y, sigma)
    return fit


def test_the_layer_recovers_xi0_and_theta_and_resumes(tmp_path):
    fit = layer_data(tmp_path)
    out = tmp_path / "out"
    result = run_fit(fit, out, workers=2)
    assert result.converged, result.message
    for key, truth in TRUTH.items():
        assert abs(result.values[key] - truth) < 2.0 * result.standard_errors[key], (key, result.values[key])
    assert result.counters["runs_started"] > 0
    first = json.loads((out / "fit.json").read_text())
    assert first["model_counters"]["runs_started"] == result.counters["runs_started"]
    # every row's run directory is a normal run directory
    rows = (out / "model.csv").read_text().splitlines()[1:]
    for row in rows:
        directory = out / row.split(",")[-1]
        assert json.loads((directory / "summary.json").read_text())["status"] == "finished"
    # resumed: the same fit, every point read from the finished runs
    assert main(["fit", str(fit), "--out", str(out), "--resume", "--quiet"]) == 0
    again = json.loads((out / "fit.json").read_text())
    assert again["model_counters"]["runs_started"] == 0
    assert again["parameters"]["material.xi0"]["value"] == first["parameters"]["material.xi0"]["value"]
