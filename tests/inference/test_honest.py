"""Honest answers: what the data leave unconstrained is said so, an iteration limit exits 3,
and the fit's files say what they hold."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from fit_helpers import TABLE_I, fill_with_model, tapping_sets, write_fit

from shearband.cli import main
from shearband.inference.fit import run_fit
from shearband.inference.homogeneous import HomogeneousModel
from shearband.inference.spec import load_fit
from shearband.physics.theory_table import stable_values


def glass_fit(tmp_path, parameters, seed=5, method=None):
    spec = load_fit(write_fit(tmp_path, tapping_sets("glass"), parameters, method=method))
    truth = {k: TABLE_I[k] for k in parameters}
    return fill_with_model(spec, truth, seed)


def test_a_degenerate_pair_is_flagged_not_reported(tmp_path, capsys):
    """At slow rates the frictional noise is xi = xi0 tanh(beta Gamma^2) ~ xi0 beta Gamma^2
    (eq:xi, beta Gamma^2 << 1): sand's thickness change at omega = 0.01 .. 0.3 rad/s fixes
    the product xi0 beta, not each.  The pair is correlated beyond 0.99, both are flagged,
    and neither gets an interval."""
    sets = [{**tapping_sets("sand")[0], "x": np.geomspace(0.01, 0.3, 10), "file": "slow.csv"}]
    parameters = {
        "material.xi0": {"start": 1.5, "bounds": [0.2, 5.0]},
        "material.beta": {"start": 15.0, "bounds": [2.0, 200.0], "scale": "log"},
    }
    spec = fill_with_model(load_fit(write_fit(tmp_path, sets, parameters)), {k: TABLE_I[k] for k in parameters}, 5)
    code = main(["fit", spec.source, "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert code == 0
    assert "warning: material.xi0 and material.beta are correlated by -1.0000" in captured.err
    assert "the data constrain a combination of them, not each" in captured.err
    assert captured.out.count("unconstrained by the data") == 2
    fit = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert fit["unconstrained"] == ["material.xi0", "material.beta"]
    assert fit["parameters"]["material.xi0"]["constrained"] is False
    assert fit["parameters"]["material.xi0"]["interval_95"] is None
    assert fit["correlation"]["matrix"][0][1] < -0.99
    # the product is what the data fix: it is recovered
    product = fit["parameters"]["material.xi0"]["value"] * fit["parameters"]["material.beta"]["value"]
    assert product == pytest.approx(1.2 * 20.0, rel=0.05)


def test_a_parameter_the_data_never_see_is_undetermined(tmp_path):
    """eps_a enters eq:V4 only through the misalignment term, which glass does not have."""
    spec = glass_fit(tmp_path / "a", {"material.eps1": {"start": 0.25, "bounds": [0.05, 1.0]}}, seed=1)
    spec = load_fit(
        write_fit(
            tmp_path / "b",
            [{**d, "file": str(tmp_path / "a" / d["file"])} for d in tapping_sets("glass")],
            {
                "material.eps1": {"start": 0.25, "bounds": [0.05, 1.0]},
                "material.eps_a": {"start": 0.1, "bounds": [0.01, 0.3]},
            },
        )
    )
    result = run_fit(spec)
    assert result.unconstrained == ("material.eps_a",)
    assert np.isinf(result.standard_errors["material.eps_a"])
    assert any("do not determine material.eps_a" in w for w in result.warnings)
    assert abs(result.values["material.eps1"] - 0.3) < 2 * result.standard_errors["material.eps1"]


def test_the_iteration_limit_exits_3_and_says_so(tmp_path, capsys):
    spec = glass_fit(tmp_path, {"material.eps1": {"start": 0.6, "bounds": [0.05, 1.0]}}, method={"max_iterations": 1})
    code = main(["fit", spec.source, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3
    assert "iteration_limit: stopped on the iteration limit (method.max_iterations = 1 model evaluations)" in err
    fit = json.loads((tmp_path / "out" / "fit.json").read_text())
    assert fit["status"] == "iteration_limit" and fit["converged"] is False


def test_outputs_and_the_directory_modes(tmp_path, capsys, monkeypatch):
    spec = glass_fit(tmp_path, {"material.eps1": {"start": 0.4, "bounds": [0.05, 1.0]}})
    out = tmp_path / "out"
    assert main(["fit", spec.source, "--out", str(out), "--quiet"]) == 0
    fit = json.loads((out / "fit.json").read_text())
    for key in ("parameters", "correlation", "chi_square", "dof", "reduced_chi_square", "evaluations", "wall_time"):
        assert key in fit
    assert fit["status"] == "converged" and fit["message"]
    assert fit["dof"] == 38 - 1 and fit["points"] == 38  # 2 x 20 rows, the two reference rows not counted
    table = (out / "model.csv").read_text().splitlines()
    assert len(table) == 41 and table[0].startswith("data,control,x,x_unit,q_b,observable,unit,value,sigma,model")
    assert (out / "fit.png").read_bytes()[:4] == b"\x89PNG"
    # the model column is the homogeneous theory at the fitted value, relative to the lowest rate
    row = table[5].split(",")
    p = spec.datasets[0].case.params.with_values(eps1=fit["parameters"]["material.eps1"]["value"])
    v = stable_values(np.array([float(table[1].split(",")[4]), float(row[4])]), p)[:, 2]
    assert float(row[9]) == pytest.approx(1.0 * (v[1] - v[0]), rel=1e-12)
    # a second fit into the same directory is refused; --force replaces it
    assert main(["fit", spec.source, "--out", str(out)]) == 2
    assert "use --force to replace the fit or --resume to continue it" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert main(["fit", spec.source, "--out", str(out), "--force", "--quiet"]) == 0
    assert "warning: figures skipped: matplotlib is not installed" in capsys.readouterr().err
    assert not (out / "fit.png").exists()
    # a directory shearband did not make is never written
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    assert main(["fit", spec.source, "--out", str(foreign), "--force"]) == 2
    assert sorted(p.name for p in foreign.iterdir()) == ["notes.txt"]


def test_volume_parameters_reuse_the_steady_state_exactly(tmp_path):
    """A parameter set that differs in eps1 or eps_a alone costs eq:V4 at the kept chi_ss,
    and gives the root search's numbers."""
    spec = load_fit(
        write_fit(
            tmp_path,
            tapping_sets("sand"),
            {
                "material.xi0": {"start": 1.2, "bounds": [0.2, 5.0]},
                "material.eps_a": {"start": 0.1, "bounds": [0.01, 0.3]},
                "material.eps1": {"start": 0.3, "bounds": [0.05, 1.0]},
            },
        )
    )
    model = HomogeneousModel(spec)
    V = np.array([[1.2, 0.1, 0.3], [1.2, 0.12, 0.25], [1.3, 0.12, 0.25]])
    kept = model.predict(V)
    assert model.solves == 4 and model.reused == 2  # two data sets; the second row reuses both
    fresh = np.array([HomogeneousModel(spec).predict(v[None, :])[0] for v in V])
    np.testing.assert_array_equal(kept, fresh)


def test_several_starts_report_the_best_and_every_end(tmp_path):
    spec = glass_fit(
        tmp_path, {"material.eps1": {"start": 0.6, "bounds": [0.05, 1.0]}}, method={"starts": 3, "seed": 2}
    )
    result = run_fit(spec)
    assert len(result.starts) == 3 and result.starts[0]["start"] == [0.6]
    assert all(s["converged"] for s in result.starts)
    assert result.chi_square == pytest.approx(min(s["chi_square"] for s in result.starts), rel=1e-12)
    assert len({round(s["value"][0], 6) for s in result.starts}) == 1  # eps1 enters linearly: one optimum
    assert not any("different optima" in w for w in result.warnings)
