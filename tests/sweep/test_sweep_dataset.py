"""``sweep.nc``: xarray opens it; the swept keys are its dimensions (CF names, the dotted key an
attribute); its numbers are sweep.csv's (a point's own once, a frame's per extract strain) and
the points' fields.nc profiles; what a point does not have is NaN."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import BASE, point_dir, table, write

from shearband.io.layout import FIELDS_NC, SWEEP_DATASET
from shearband.io.netcdf import read_fields
from shearband.sweep.dataset import POINT_COLUMNS, TEXT_COLUMNS, dimension_name, write_sweep_dataset
from shearband.sweep.execute import run_sweep_file
from shearband.sweep.table import BAND_KEYS, THEORY_COLUMNS, TRAILER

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


KEYS = ("loading_q", "tapping_preset")


def test_xarray_opens_sweep_nc_with_the_keys_as_dimensions(swept: Path) -> None:
    ds = open_sweep(swept)
    assert dict(ds.sizes) == {"loading_q": 2, "tapping_preset": 2, "strain": 2, "y": 40}
    assert ds["loading_q"].values.tolist() == [1e-3, 2e-3]
    assert ds["tapping_preset"].values.tolist() == ["off", "on"]  # (a char array, read as text)
    assert (
        ds["loading_q"].attrs["case_key"] == "loading.q" and ds["tapping_preset"].attrs["case_key"] == "tapping.preset"
    )
    assert [dimension_name(k) for k in ("loading.q", "tapping.preset")] == list(KEYS)
    assert ds["strain"].values.tolist() == [0.002, 0.004]
    assert ds["band_width"].dims == (*KEYS, "strain")
    assert ds["chi"].dims == (*KEYS, "strain", "y")
    assert ds["status"].dims == KEYS and ds["status"].values.tolist() == [["finished"] * 2] * 2
    assert ds.attrs["Conventions"] == "CF-1.10" and ds.attrs["grid"] == "product"
    assert ds.attrs["history"] and "Phys. Rev. E" in ds.attrs["references"]
    assert ds["loading_q"].attrs["units"] == "1" and ds["loading_q"].attrs["model_units"] == "1/tau"
    assert ds["band_width"].attrs["model_units"] == "grain_diameter" and ds["wall_time"].attrs["units"] == "s"
    assert ds["chi"].attrs["long_name"] and ds["stress"].attrs["long_name"]
    assert ds.sel(tapping_preset="on", loading_q=2e-3)["band_width"].dims == ("strain",)


def test_a_point_s_own_values_are_not_repeated_along_the_strain(swept: Path) -> None:
    """wall_time, peak_stress, the band's start and end and the theory at q_b are the point's
    (summary.json): held once per point, the frames' observables once per extract strain."""
    ds = open_sweep(swept)
    assert set(POINT_COLUMNS) == {*BAND_KEYS, *(c for c in THEORY_COLUMNS if c.endswith("_qb")), "wall_time"}
    assert set(POINT_COLUMNS) <= set(TRAILER) | set(BAND_KEYS) | set(THEORY_COLUMNS)
    for name in POINT_COLUMNS:
        assert ds[name].dims == KEYS, name
    assert np.all(ds["wall_time"].values > 0.0)
    assert ds["stress"].dims == ds["band"].dims == (*KEYS, "strain")
    assert "final_strain" not in ds  # (every point has the extract strains)


def test_band_is_a_flag_with_a_fill_value(swept: Path, tmp_path: Path) -> None:
    """band is an int8 flag (0 false, 1 true) whose missing value is its _FillValue (-1): xarray
    reads 0/1 and NaN where a point has no row; the netCDF library the flag itself."""
    import netCDF4

    with netCDF4.Dataset(swept / SWEEP_DATASET) as raw:
        band = raw["band"]
        assert band.dtype == np.int8 and band._FillValue == -1
        assert band.flag_values.tolist() == [0, 1] and band.flag_meanings == "false true"
        assert set(np.asarray(band[:]).ravel().tolist()) <= {0, 1}
    ds = open_sweep(swept)
    rows = table(swept)
    for row in rows:
        at = ds.sel(
            loading_q=float(row["loading.q"]), tapping_preset=row["tapping.preset"], strain=float(row["strain"])
        )
        assert float(at["band"]) == {"true": 1.0, "false": 0.0}[row["band"]]


def test_values_equal_sweep_csv(swept: Path) -> None:
    ds = open_sweep(swept)
    rows = table(swept)
    assert len(rows) == 8
    checked = 0
    for row in rows:
        at = ds.sel(loading_q=float(row["loading.q"]), tapping_preset=row["tapping.preset"])
        for c in TEXT_COLUMNS:
            assert str(at[c].values) == row[c], c
        here = at.sel(strain=float(row["strain"]))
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
    at = ds.sel(loading_q=2e-3, tapping_preset="on")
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
    lost = ds["chi"].sel(loading_q=1e-3, tapping_preset="on").values
    kept = ds["chi"].sel(loading_q=1e-3, tapping_preset="off").values
    assert np.isnan(lost).all() and np.isfinite(kept).all()


def test_a_stopped_point_has_nan_where_it_has_no_value(tmp_path: Path) -> None:
    text = BASE + '[sweep]\n"numerics.max_wall" = [1e-9, 1000.0]\n'
    out = tmp_path / "out"
    result = run_sweep_file(write(tmp_path, text), out)
    assert result.exit_code == 3
    ds = open_sweep(out)
    assert ds["status"].values.tolist() == ["stopped", "finished"]
    stopped, finished = (ds.isel(numerics_max_wall=k) for k in (0, 1))
    assert np.isnan(stopped["band_width"].values).all() and np.isfinite(finished["stress"].values).all()
    assert ds["strain"].values.tolist() == [0.004]  # the final strain without [sweep.extract]
    assert ds["reason"].values.tolist()[1] == "" and "wall" in ds["reason"].values.tolist()[0]


def test_points_ending_at_different_strains_have_no_strain_coordinate(tmp_path: Path) -> None:
    """A sweep of loading.strain without [sweep.extract]: no common strain (a NaN coordinate is
    not CF), so each point's own is final_strain (keys...)."""
    text = BASE + '[sweep]\n"loading.strain" = [0.002, 0.004]\n'
    out = tmp_path / "out"
    assert run_sweep_file(write(tmp_path, text), out).exit_code == 0
    ds = open_sweep(out)
    assert ds.sizes["strain"] == 1 and "strain" not in ds.coords
    assert ds["final_strain"].dims == ("loading_strain",)
    assert ds["final_strain"].values.tolist() == ds["loading_strain"].values.tolist() == [0.002, 0.004]
    assert np.isfinite(ds["stress"].values).all()


def test_points_that_are_no_product_share_one_dimension(tmp_path: Path) -> None:
    """Points that are not every combination of the keys' values: one dimension ``point``, each
    key an auxiliary coordinate along it (numbers as numbers, text as text)."""
    import json

    points = [
        {"index": 0, "directory": "p0", "label": "a", "values": {"loading.q": 1e-3, "tapping.preset": "off"}},
        {"index": 1, "directory": "p1", "label": "b", "values": {"loading.q": 2e-3, "tapping.preset": "on"}},
    ]
    data = {"source": "s.toml", "keys": ["loading.q", "tapping.preset"], "extract_strains": [0.1], "points": points}
    (tmp_path / "points.json").write_text(json.dumps(data))
    (tmp_path / "sweep.csv").write_text(
        "loading.q,tapping.preset,strain,band,stress,status,wall_time,reason,directory\n"
        "0.001,off,0.1,true,0.5,finished,1.5,,p0\n0.002,on,0.1,,,pending,,,p1\n"
    )
    ds = xr.open_dataset(write_sweep_dataset(tmp_path)).load()
    assert ds.attrs["grid"] == "points" and dict(ds.sizes) == {"point": 2, "strain": 1}
    assert ds["loading_q"].dims == ("point",) and ds["loading_q"].values.tolist() == [1e-3, 2e-3]
    assert ds["tapping_preset"].values.tolist() == ["off", "on"] and "tapping_preset" in ds.coords
    assert ds["stress"].values[:, 0].tolist()[0] == 0.5 and math.isnan(ds["stress"].values[1, 0])
    assert ds["band"].values[:, 0].tolist()[0] == 1.0 and math.isnan(ds["band"].values[1, 0])
    assert ds["wall_time"].values[0] == 1.5 and ds["status"].values.tolist() == ["finished", "pending"]
