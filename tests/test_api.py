"""The Python interface (shearband.api): the examples of docs/api.md run, and the results hold what they say."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

import shearband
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
