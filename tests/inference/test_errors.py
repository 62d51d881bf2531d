"""Bad input: one line naming the file and the key (or row and column), exit 2, nothing written."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from fit_helpers import OMEGA, tapping_sets, write_fit

from shearband.cli import main
from shearband.errors import InputError
from shearband.inference.spec import load_fit

XI0 = {"material.xi0": {"start": 1.2, "bounds": [0.2, 5.0]}}


def data_file(path, text):
    path.write_text(text)
    return path


def refused(capsys, fit, tmp_path) -> str:
    out = tmp_path / "out"
    code = main(["fit", str(fit), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert not out.exists()  # nothing written
    assert err.count("\n") == 1 and err.startswith("shearband: error: ")
    return err.strip().removeprefix("shearband: error: ")


ROWS = "omega [rad/s],thickness_change [mm],sigma [mm]\n0.01,0.0,0.001\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (ROWS + "0.1,nan,0.001\n", "row 2 (line 3), column thickness_change: must be finite, got nan"),
        (ROWS + "0.1,0.01,0\n", "row 2 (line 3), column sigma: must be > 0, got 0.0"),
        (ROWS + "0.1,0.01,-0.5\n", "row 2 (line 3), column sigma: must be > 0, got -0.5"),
        (ROWS + "-1,0.01,0.001\n", "row 2 (line 3), column omega: must be > 0, got -1.0"),
        (ROWS + "0.1,abc,0.001\n", "row 2 (line 3), column thickness_change: not a number: 'abc'"),
        (
            "omega [rad/s],thickness [mm],sigma [mm]\n0.1,0.0,0.001\n",
            "column 'thickness': unknown column (known: omega, q, thickness_change, v_over_v0, chi, "
            "s_over_p, band_width, sigma); did you mean 'thickness_change'?",
        ),
        (
            "omega [rad/s],thickness_change [furlong],sigma [furlong]\n0.1,0.0,0.001\n",
            "column thickness_change: unknown unit 'furlong' (known: mm, um, m, a)",
        ),
        (
            "omega,thickness_change,sigma\n0.1,0.0,0.001\n",
            "column thickness_change: give its unit (mm, um, m, a), as 'thickness_change [mm]' in the header "
            "or in the fit file's units",
        ),
        (
            "omega [rad/s],thickness_change [mm],sigma [um]\n0.1,0.0,0.001\n",
            "column sigma: unit 'um', but thickness_change is in 'mm' (give both in one unit)",
        ),
        (
            ROWS + "1e6,0.01,0.001\n",
            "row 2 (line 3), column omega: gives q = tau*cell_radius*omega/band_height = 1590 (tau = 0.0001673 s), "
            "which must be < q0 = 2",
        ),
    ],
    ids=[
        "nan",
        "zero-sigma",
        "negative-sigma",
        "negative-omega",
        "text",
        "column",
        "unit",
        "no-unit",
        "sigma-unit",
        "fast",
    ],
)
def test_bad_data_is_one_line_naming_file_row_and_column(tmp_path, capsys, text, message):
    data_file(tmp_path / "off.csv", text)
    fit = write_fit(tmp_path, [{"file": "off.csv"}], XI0)
    line = refused(capsys, fit, tmp_path)
    assert line.startswith(f"{tmp_path / 'off.csv'}: {message}"), line


@pytest.mark.parametrize(
    "parameters, message",
    [
        (
            {"material.xi0": {"start": 1.2, "bounds": [0.2, 2000.0]}},
            'parameters."material.xi0".bounds: 2000.0 is outside what material.xi0 accepts: must lie in [0, 1000]',
        ),
        (
            {"tapping.theta": {"start": 0.2, "bounds": [0.1, 0.35]}},
            'parameters."tapping.theta".bounds: 0.35 is outside what tapping.theta accepts: must satisfy 0 <= theta '
            "< chihat0",
        ),
        (
            {"material.xi0": {"start": 9.0, "bounds": [0.2, 5.0]}},
            'parameters."material.xi0".start: must lie within bounds [0.2, 5.0], got 9.0',
        ),
        (
            {"transport.ell": {"start": 1.0, "bounds": [0.5, 2.0]}},
            'parameters."transport.ell": does not enter the homogeneous model',
        ),
        ({"loading.omega": {"start": 1.0, "bounds": [0.5, 2.0]}}, 'parameters."loading.omega": is the data\'s control'),
        (
            {"material.xyz": {"start": 1.0, "bounds": [0.5, 2.0]}},
            'parameters."material.xyz": is not a numeric case key',
        ),
        (
            {"material.xi0": {"start": 1.0, "bound": [0.5, 2.0]}},
            'parameters."material.xi0".bound: unknown key (known: start, bounds, scale, prior, data); '
            "did you mean 'bounds'?",
        ),
    ],
    ids=["out-of-range", "cross-rule", "start", "not-homogeneous", "control", "unknown-key", "misspelt"],
)
def test_bad_parameters_name_the_fit_file_and_key(tmp_path, capsys, parameters, message):
    fit = write_fit(tmp_path, [{"file": "off.csv", "relative_to": "lowest"}], parameters)
    line = refused(capsys, fit, tmp_path)
    assert line.startswith(f"{fit}: {message}"), line


def test_fewer_points_than_parameters(tmp_path, capsys):
    two = {"file": "off.csv", "x": OMEGA[:3], "relative_to": "lowest"}
    parameters = {
        "material.xi0": {"start": 1.2, "bounds": [0.2, 5.0]},
        "material.eps_a": {"start": 0.1, "bounds": [0.01, 0.3]},
        "material.eps1": {"start": 0.3, "bounds": [0.05, 1.0]},
    }
    line = refused(capsys, write_fit(tmp_path, [two], parameters), tmp_path)
    assert line.startswith(f"{tmp_path / 'fit.toml'}: data: 2 data points enter the fit ("), line
    assert "for 3 free parameters: give at least as many points as parameters" in line


def test_unknown_section_and_band_width_of_the_homogeneous_model(tmp_path, capsys):
    fit = write_fit(tmp_path, [{"file": "off.csv"}], XI0)
    fit.write_text(fit.read_text() + "\n[methods]\nname = 'mcmc'\n")
    assert refused(capsys, fit, tmp_path) == (
        f"{fit}: methods: unknown section (known: model, data, parameters, method); did you mean 'method'?"
    )
    fit = write_fit(tmp_path / "w", [{"file": "w.csv", "observable": "band_width", "unit": "a"}], XI0)
    assert refused(capsys, fit, tmp_path) == (
        f"{fit}: data[0].observable: band_width is predicted by the layer model only "
        "(the homogeneous theory has no band)"
    )


def test_mcmc_without_emcee_names_the_extra(tmp_path, monkeypatch):
    fit = write_fit(tmp_path, tapping_sets("sand")[:1], XI0, method={"name": "mcmc"})
    monkeypatch.setitem(sys.modules, "emcee", None)
    with pytest.raises(InputError) as info:
        load_fit(fit)
    assert str(info.value) == (f"{fit}: method.name: mcmc needs emcee, the [fit] extra: pip install 'shearband[fit]'")


def test_netcdf_data_and_its_row_errors(tmp_path):
    netCDF4 = pytest.importorskip("netCDF4")
    path = tmp_path / "off.nc"
    with netCDF4.Dataset(path, "w") as ds:
        ds.createDimension("row", 3)
        for name, unit, values in (
            ("omega", "rad/s", [0.01, 0.1, 1.0]),
            ("s_over_p", "1", [0.4, 0.41, 0.42]),
            ("sigma", "1", [0.001, -0.001, 0.001]),
        ):
            var = ds.createVariable(name, "f8", ("row",))
            var.units = unit
            var[:] = np.array(values)
    fit = write_fit(tmp_path, [{"file": "off.nc"}], XI0)
    with pytest.raises(InputError) as info:
        load_fit(fit)
    assert str(info.value) == f"{path}: row 2, column sigma: must be > 0, got -0.001"
