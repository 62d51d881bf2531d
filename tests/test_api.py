"""The Python interface (shearband.api): the examples of docs/api.md run, and the results hold what they say."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import shearband
from shearband.api import ArgumentError
from shearband.errors import InputError

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "api.md"
SHORT = ["loading.strain=0.05", "output.every=0.01", "layer.cells=60"]


def code_blocks(text: str) -> list[str]:
    """The ```python blocks of a markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M)


def test_the_page_has_examples():
    assert len(code_blocks(DOC.read_text(encoding="utf-8"))) >= 5


def test_the_examples_of_docs_api_run(tmp_path, monkeypatch, capsys):
    shutil.copytree(ROOT / "cases", tmp_path / "cases")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    for block in code_blocks(DOC.read_text(encoding="utf-8")):
        exec(compile(block, str(DOC), "exec"), namespace)
    printed = capsys.readouterr().out
    assert "--set: loading.q:" in printed
    assert (tmp_path / "runs" / "sand_short" / "fields.pvd").is_file()
    assert (tmp_path / "runs" / "band_life_short" / "sweep.csv").is_file()


@pytest.mark.system
def test_import_is_light():
    """``import shearband`` alone does not import the solver (the interface loads on first use)."""
    import subprocess
    import sys

    code = "import sys, shearband; print('numpy' in sys.modules, 'shearband.api' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]
    assert "run_case" in dir(shearband)
    with pytest.raises(AttributeError):
        shearband.no_such_name  # noqa: B018


def test_memory_and_directory_runs_agree(tmp_path):
    case = shearband.load_case(ROOT / "cases" / "sand_localizing.toml", SHORT)
    memory = shearband.run_case(case)
    disk = shearband.run_case(case, out=tmp_path / "run")
    assert memory.finished and disk.finished
    assert memory.out_dir is None and disk.out_dir == tmp_path / "run"
    assert set(memory.history) == set(disk.history)
    assert len(memory.strain) == 6
    for column in memory.history:
        np.testing.assert_array_equal(memory.history[column], disk.history[column], err_msg=column)
    np.testing.assert_allclose(memory.field("chi"), disk.field("chi"), rtol=1e-12)
    assert memory.field("chi").shape == (6, 60) and memory.y.shape == (60,)
    assert memory.band == disk.band
    with pytest.raises(KeyError, match="no field 'nope'"):
        memory.field("nope")


def test_to_xarray_is_fields_nc_for_a_run_in_memory_too(tmp_path):
    """Run.to_xarray(): the Dataset of the run's fields.nc; a run in memory gives the same one
    (values, coordinates, attributes: identical) as the same run into a directory."""
    xr = pytest.importorskip("xarray")
    case = shearband.load_case(ROOT / "cases" / "sand_localizing.toml", SHORT)
    memory, disk = shearband.run_case(case), shearband.run_case(case, out=tmp_path / "run")
    ds = memory.to_xarray()
    assert ds.identical(disk.to_xarray())
    assert ds.identical(xr.open_dataset(tmp_path / "run" / "fields.nc", decode_times=False).load())
    np.testing.assert_array_equal(ds["chi"].values, memory.field("chi"))
    np.testing.assert_array_equal(ds["strain"].values, memory.strain)
    for name, column in memory.history.items():
        np.testing.assert_array_equal(ds[name].values.astype(float), column.astype(float), err_msg=name)
    assert ds.attrs["Conventions"] == "CF-1.10" and ds["y"].attrs["model_units"] == "grain_diameter"


def test_sweep_result_to_xarray_and_to_dataframe(tmp_path):
    """SweepResult.to_xarray() is sweep.nc; to_dataframe() its table of observables, one row per
    point and extract strain, band a nullable boolean, text as strings (an empty reason too)."""
    pytest.importorskip("xarray")
    swept = shearband.run_sweep(
        ROOT / "cases" / "sweeps" / "band_life.toml",
        tmp_path / "sweep",
        overrides=["loading.strain=0.004", "output.every=0.002", "layer.cells=30"],
    )
    assert swept.exit_code == 0
    ds = swept.to_xarray()
    assert ds["tapping_preset"].values.tolist() == ["off", "on"] and ds.sizes["strain"] == 1
    table = swept.to_dataframe()
    assert list(table.index.names) == ["tapping_preset", "strain"] and len(table) == 2
    assert str(table["band"].dtype) == "boolean" and str(table["band_count"].dtype) == "Int64"
    assert table["reason"].tolist() == ["", ""] and table["status"].tolist() == ["finished"] * 2
    assert "chi" not in table.columns and "y" not in table.index.names
    np.testing.assert_array_equal(table["stress"].values, ds["stress"].values.ravel())


@pytest.mark.parametrize("call", ["run", "sweep_xarray", "sweep_dataframe", "outcome"])
def test_without_xarray_one_import_error_names_the_extra(tmp_path, monkeypatch, call):
    import sys

    from shearband.run.outcome import RunOutcome
    from shearband.sweep.result import SweepResult

    monkeypatch.setitem(sys.modules, "xarray", None)  # (import xarray raises ImportError)
    sweep = SweepResult(tmp_path, tmp_path / "sweep.csv", ())
    calls = {
        "run": lambda: shearband.run_case(shearband.load_case(ROOT / "cases" / "sand_localizing.toml", SHORT)),
        "sweep_xarray": sweep.to_xarray,
        "sweep_dataframe": sweep.to_dataframe,
        "outcome": lambda: RunOutcome("finished", 0, tmp_path, 0, None, 0.0).to_xarray(),  # type: ignore[arg-type]
    }
    target = calls[call]() if call == "run" else None
    with pytest.raises(ImportError, match=r"shearband\[data\]") as caught:
        target.to_xarray() if target is not None else calls[call]()
    assert "\n" not in str(caught.value)


def test_a_stopped_run_returns_what_it_computed():
    """A run that cannot go on (forward Euler far above its limit) is a result, not an exception."""
    case = shearband.load_case(
        ROOT / "cases" / "sand_localizing.toml",
        [
            "loading.strain=0.2",
            "output.every=0.01",
            "layer.cells=200",
            'numerics.stepper="forward_euler"',
            "numerics.dt=0.5",
        ],
    )
    result = shearband.run_case(case)
    assert result.status == "stopped" and result.reason == "step failed"
    assert len(result.strain) >= 1 and np.isfinite(result.history["stress"]).all()


def test_a_resume_applies_the_overrides_the_run_was_started_with(tmp_path):
    """As ``shearband run --resume``: a run started with overrides and stopped by its wall-time
    limit resumes from the case file alone (no overrides given), to the uninterrupted run's end."""
    path, out = ROOT / "cases" / "sand_localizing.toml", tmp_path / "run"
    stopped = shearband.run_case(path, out, overrides=SHORT, max_wall=1e-9)
    assert stopped.status == "stopped"
    resumed = shearband.run_case(path, out, resume=True)
    whole = shearband.run_case(path, tmp_path / "whole", overrides=SHORT)
    assert resumed.status == whole.status == "finished"
    np.testing.assert_array_equal(resumed.history["stress"], whole.history["stress"])


def test_bad_input_raises_one_line():
    with pytest.raises(InputError) as caught:
        shearband.load_case(ROOT / "cases" / "sand_localizing.toml", ["loading.q=-1"])
    assert "loading.q" in str(caught.value) and "\n" not in str(caught.value)
    with pytest.raises(TypeError):
        shearband.run_case(shearband.load_case(ROOT / "cases" / "sand_localizing.toml"), force=True)


def test_steady_state_is_the_command_lines(capsys):
    from shearband.cli import main

    q = [1e-5, 1e-3, 2e-2]
    theory = shearband.steady_state("sand", "on", q)
    assert main(["homogeneous", "--material", "sand", "--tapping", "on", "--q", *map(str, q)]) == 0
    rows = [line.split(",") for line in capsys.readouterr().out.strip().splitlines()[1:]]
    np.testing.assert_array_equal(theory.chi_ss, [float(r[1]) for r in rows])
    np.testing.assert_array_equal(theory.v_over_v0, [float(r[4]) for r in rows])


SAND = ROOT / "cases" / "sand_localizing.toml"
SWEEP = ROOT / "cases" / "sweeps" / "sand_rate_sweep.toml"


@pytest.mark.parametrize(
    "call, names",
    [
        (lambda: shearband.load_case(123), "path: must be a file name"),
        (lambda: shearband.load_case(None), "path: must be a file name (str or pathlib.Path), got None"),
        (lambda: shearband.load_case(SAND, "loading.q=1e-3"), "overrides: must be a list of 'section.key=VALUE'"),
        (lambda: shearband.load_case(SAND, [1]), "overrides: must be a list"),
        (lambda: shearband.run_case(5), "case: must be a Case, a case file's name or a dict"),
        (lambda: shearband.run_case(SAND, out=123), "out: must be a file name"),
        (lambda: shearband.run_case(SAND, out=b"run"), "out: must be a file name"),
        (lambda: shearband.run_case(SAND, out="run", max_wall="10"), "max_wall: must be a number of seconds"),
        (lambda: shearband.run_case(SAND, out="run", force="no"), "force: must be True or False"),
        (lambda: shearband.load_sweep(5), "path: must be a sweep file's name"),
        (lambda: shearband.run_sweep(5, "out"), "plan: must be a sweep file's name"),
        (lambda: shearband.run_sweep(SWEEP, None), "out: must be a file name"),
        (lambda: shearband.run_sweep(SWEEP, "out", workers="2"), "workers: must be an integer"),
        (lambda: shearband.run_sweep(SWEEP, "out", workers=2.5), "workers: must be an integer"),
        (lambda: shearband.run_sweep(SWEEP, "out", workers=True), "workers: must be an integer"),
        (lambda: shearband.run_sweep(SWEEP, "out", scheduler=5), "scheduler: must be a Dask scheduler's address"),
    ],
)
def test_a_wrong_type_is_one_line_naming_the_argument(tmp_path, monkeypatch, call, names):
    """A wrong type is an InputError (and a TypeError) of one line naming the argument, never a
    TypeError from deep inside (``overrides="a=b"`` used to be read letter by letter, a bytes
    ``out`` to fail in pathlib); nothing is created."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ArgumentError) as caught:
        call()
    text = str(caught.value)
    assert isinstance(caught.value, InputError) and isinstance(caught.value, TypeError)
    assert text.startswith(names) and "\n" not in text, text
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "call, names",
    [
        (lambda: shearband.load_case(""), "path: is empty"),
        (lambda: shearband.run_case(SAND, out=""), "out: is empty"),  # used to write into the current directory
        (lambda: shearband.run_sweep(SWEEP, ""), "out: is empty"),
        (lambda: shearband.run_case(SAND, out="run", max_wall=-1), "max_wall: must be a positive finite number"),
        (lambda: shearband.run_case(SAND, out="run", max_wall=float("nan")), "max_wall: must be a positive"),
        (lambda: shearband.run_case(SAND, out="run", force=True, resume=True), "force and resume exclude"),
        (lambda: shearband.run_sweep(SWEEP, "out", force=True, resume=True), "force and resume exclude"),
    ],
)
def test_a_bad_value_is_refused_as_the_command_line_refuses_it(tmp_path, monkeypatch, call, names):
    """A negative or NaN max_wall used to run (stopped at once, or with no limit at all)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.txt").write_text("a user's file\n")
    with pytest.raises(InputError) as caught:
        call()
    assert str(caught.value).startswith(names) and "\n" not in str(caught.value), str(caught.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_a_case_given_as_a_dict_runs(tmp_path):
    data = {"layer": {"cells": 20}, "loading": {"q": 1e-3, "strain": 0.004}, "output": {"every": 0.002}}
    assert shearband.run_case(data).finished
    with pytest.raises(TypeError, match="overrides"):
        shearband.run_case(data, overrides=["loading.q=1e-4"])
