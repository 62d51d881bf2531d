"""The worked example of docs/fitting.md, run as the docs run it: it pins the numbers they quote."""

from __future__ import annotations

import json

import pytest
from fit_helpers import ROOT

from shearband.cli import main

EXAMPLE = ROOT / "cases" / "fits" / "sand_fig1.toml"


def test_the_worked_example(tmp_path, capsys):
    out = tmp_path / "fit_sand"
    assert main(["fit", str(EXAMPLE), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "fit converged (homogeneous, least_squares)" in printed
    fit = json.loads((out / "fit.json").read_text())
    values = {k: v["value"] for k, v in fit["parameters"].items()}
    # the numbers docs/fitting.md quotes
    assert values["material.xi0"] == pytest.approx(1.174, abs=5e-4)
    assert values["material.eps_a"] == pytest.approx(0.09974, abs=5e-6)
    assert values["tapping.theta"] == pytest.approx(0.1789, abs=5e-5)
    assert fit["chi_square"] == pytest.approx(32.07, abs=0.01)
    assert (fit["points"], fit["dof"]) == (38, 35)
    # the data were made at Table I: each 95 % interval holds it
    for key, truth in (("material.xi0", 1.2), ("material.eps_a", 0.1), ("tapping.theta", 0.18)):
        low, high = fit["parameters"][key]["interval_95"]
        assert low < truth < high
    assert sorted(p.name for p in out.iterdir()) == [".shearband-fit.json", "fit.json", "fit.png", "model.csv"]
