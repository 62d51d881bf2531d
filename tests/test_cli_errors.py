"""Hostile but valid-looking input: one line on stderr, the right exit code, never a traceback."""
from __future__ import annotations

from pathlib import Path

import pytest
from run_helpers import SMALL, cli, write_case

from shearband.cli import main

CASE = Path(__file__).resolve().parents[1] / "cases" / "sand_localizing.toml"
SHORT = ["--set", "loading.strain=0.02", "--set", "output.every=0.01"]


def one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_deep_nesting_in_a_file_is_refused(tmp_path: Path, capsys) -> None:
    arrays = tmp_path / "arrays.toml"
    arrays.write_text("a = " + "[" * 500 + "]" * 500 + "\n")
    tables = tmp_path / "tables.toml"
    tables.write_text("[" + ".".join(["t"] * 500) + "]\nx = 1\n")
    for path in (arrays, tables):
        assert main(["check", str(path)]) == 2
        assert str(path) in one_line(capsys)


@pytest.mark.parametrize("depth", [40, 500])
def test_deep_nesting_through_set_is_refused(capsys, depth: int) -> None:
    assert main(["check", str(CASE), "--set", "output.strains=" + "[" * depth + "]" * depth]) == 2
    assert "--set" in (err := one_line(capsys)) and "nest deeper than" in err


def test_cross_key_error_is_attributed_to_the_override(capsys) -> None:
    assert main(["check", str(CASE), "--set", "initial.chi=0.9"]) == 2
    err = one_line(capsys)
    assert err.startswith("shearband: error: --set: initial.chi:"), err
    # and to the file when the file alone breaks the rule
    assert main(["check", str(CASE), "--set", "loading.strain=0.02"]) == 0
    capsys.readouterr()


def test_cross_key_error_in_the_file_names_the_file(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path, SMALL.replace("chi = 0.1", "chi = 0.95"))
    assert main(["check", str(case), "--set", "numerics.rtol=1e-5"]) == 2
    assert f"{case}: initial.perturbation" in one_line(capsys)


@pytest.mark.parametrize("override, key", [
    ("layer.cells=1000000000000000000", "layer.cells"),
    ("loading.strain=1e6", "loading.strain"),
    ("output.every=1e-7", "output.every"),
    ("loading.s_initial=1e300", "loading.s_initial"),
])
def test_work_that_cannot_fit_is_refused_by_check(capsys, override: str, key: str) -> None:
    assert main(["check", str(CASE), "--set", override]) == 2
    assert key in one_line(capsys)


def test_frames_times_cells_bound(capsys) -> None:
    assert main(["check", str(CASE), "--set", "layer.cells=1000000", "--set", "output.every=1e-4"]) == 2
    assert "--set: layer.cells: layer.cells x frames" in one_line(capsys)


def test_q_range_too_long_is_refused(capsys) -> None:
    assert main(["homogeneous", "--q-range", "1e-3", "1e-1", "1000000"]) == 2
    assert "--q-range" in one_line(capsys)


def test_homogeneous_streams_its_rows(tmp_path: Path, capsys) -> None:
    out = tmp_path / "h.csv"
    assert main(["homogeneous", "--q-range", "1e-4", "1e-2", "300", "--out", str(out)]) == 0
    rows = out.read_text().splitlines()
    assert rows[0] == "q,chi_ss,s_over_p,gamma,v_over_v0" and len(rows) == 301
    assert main(["homogeneous", "--q-range", "1e-4", "1e-2", "300"]) == 0
    assert capsys.readouterr().out.splitlines() == rows


@pytest.mark.parametrize("args", [
    ["run", str(CASE), *SHORT, "--set", "loading.s_initial=1e300", "--out", "{out}"],
    ["homogeneous", "--q", "5e-324"],
])
def test_no_warning_reaches_stderr(tmp_path: Path, args: list[str]) -> None:
    result = cli(*[a.format(out=tmp_path / "out") for a in args])
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Warning" not in result.stderr, result.stderr


def test_max_wall_must_be_positive(tmp_path: Path, capsys) -> None:
    assert main(["run", str(CASE), "--out", str(tmp_path / "o"), "--max-wall", "-1"]) == 2
    assert "--max-wall: must be a positive finite number of seconds" in one_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, expected", [
    (["frob"], "shearband: error: argument command: invalid choice"),
    (["run", "x.toml", "--out", "y", "--bogus"], "shearband: error: unrecognized arguments: --bogus"),
    (["run", "--out", "x"], "shearband: error: shearband run: the following arguments are required: case"),
])
def test_usage_errors_name_the_command_once(capsys, argv: list[str], expected: str) -> None:
    assert main(argv) == 2
    assert one_line(capsys).startswith(expected)
