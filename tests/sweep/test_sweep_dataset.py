"""``sweep.nc``: xarray opens it; the swept keys are its dimensions; its numbers are sweep.csv's
and the points' fields.nc profiles; what a point does not have is NaN."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import BASE, point_dir, table, write

from shearband.io.layout import FIELDS_NC, SWEEP_DATASET
from shearband.io.netcdf import read_fields
from shearband.sweep.dataset import TEXT_COLUMNS, write_sweep_dataset
from shearband.sweep.execute import run_sweep_file

xr = pytest.importorskip("xarray")

SWEEP = (
    BASE
    + """\
[sweep]
"loading.q" = [1e-3, 2e-3]
"tapping.preset" = ["off", "on"]
[sweep.extract]
strains = [0.002, 0.004]
"""
)


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("sweep")
    out = base / "out"
    result = run_sweep_file(write(base, SWEEP), out)
    assert result.exit_code == 0
    return out


def open_sweep(out: Path):
    return xr.open_dataset(out / SWEEP_DATASET).load()


def test_xarray_opens_sweep_nc_with_the_keys_as_dimensions(swept: Path) -> None:
    ds = open_sweep(swept)
    assert dict(ds.sizes) == {"loading.q": 2, "tapping.preset": 2, "extract_strain": 2, "y": 40}
    assert ds["loading.q"].values.tolist() == [1e-3, 2e-3]
    assert ds["tapping.preset"].values.tolist() == ["off", "on"]
    assert ds["extract_strain"].values.tolist() == [0.002, 0.004]
    assert ds["band_width"].dims == ("loading.q", "tapping.preset", "extract_strain")
    assert ds["chi"].dims == ("loading.q", "tapping.preset", "extract_strain", "y")
    assert ds["status"].dims == ("loading.q", "tapping.preset")
    assert ds.attrs["Conventions"].startswith("CF-") and ds.attrs["grid"] == "product"
    assert ds["loading.q"].attrs["units"] == "1/tau" and ds["band_width"].attrs["units"] == "grain_diameter"
    assert ds["chi"].attrs["long_name"] and ds["stress"].attrs["long_name"]


def test_values_equal_sweep_csv(swept: Path) -> None:
    ds = open_sweep(swept)
    rows = table(swept)
    assert len(rows) == 8
    checked = 0
    for row in rows:
        at = ds.sel({"loading.q": float(row["loading.q"]), "tapping.preset": row["tapping.preset"]})
        for c in TEXT_COLUMNS:
            assert str(at[c].values) == row[c], c
        here = at.sel(extract_strain=float(row["strain"]))
        for name, text in row.items():
            if name in ("loading.q", "tapping.preset", *TEXT_COLUMNS):
                continue
            value = float(here[name].values)
            expected = math.nan if text == "" else float({"true": 1, "false": 0}.get(text, text))
            assert value == expected or (math.isnan(value) and math.isnan(expected)), (name, value, text)
            checked += 1
    assert checked > 8 * 10


def test_profiles_are_the_points_fields_at_the_extract_strains(swept: Path) -> None:
    ds = open_sweep(swept)
    label = "loading.q=0.002,tapping.preset=on"
    fields = read_fields(point_dir(swept, label) / FIELDS_NC)
    at = ds.sel({"loading.q": 2e-3, "tapping.preset": "on"})
    np.testing.assert_array_equal(ds["y"].values, fields["y"])
    for j, strain in enumerate([0.002, 0.004]):
        k = int(np.flatnonzero(np.isclose(fields["strain"], strain, rtol=1e-9, atol=0))[0])
        for name in ("chi", "log10_q"):
            np.testing.assert_array_equal(at[name].values[j], fields[name][k])
    assert not np.array_equal(ds["chi"].values[0, 0, 1], ds["chi"].values[1, 1, 1])


def test_a_point_without_files_is_nan(swept: Path, tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(swept, out)
    gone = point_dir(out, "loading.q=0.001,tapping.preset=on")
    (gone / FIELDS_NC).unlink()
    assert write_sweep_dataset(out) == out / SWEEP_DATASET
    ds = open_sweep(out)
    lost = ds["chi"].sel({"loading.q": 1e-3, "tapping.preset": "on"}).values
    kept = ds["chi"].sel({"loading.q": 1e-3, "tapping.preset": "off"}).values
    assert np.isnan(lost).all() and np.isfinite(kept).all()


def test_a_stopped_point_has_nan_where_it_has_no_value(tmp_path: Path) -> None:
    text = BASE + '[sweep]\n"numerics.max_wall" = [1e-9, 1000.0]\n'
    out = tmp_path / "out"
    result = run_sweep_file(write(tmp_path, text), out)
    assert result.exit_code == 3
    ds = open_sweep(out)
    assert ds["status"].values.tolist() == ["stopped", "finished"]
    stopped, finished = (ds.isel({"numerics.max_wall": k}) for k in (0, 1))
    assert np.isnan(stopped["band_width"].values).all() and np.isfinite(finished["stress"].values).all()
    assert ds["extract_strain"].values.tolist() == [0.004]  # the final strain without [sweep.extract]
