"""Tests of ``shearband homogeneous`` (shearband.cli): CSV output and input errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shearband.cli import main
from shearband.physics.homogeneous import steady_state, steady_states
from shearband.physics.params import make_parameters

HEADER = "q,chi_ss,s_over_p,gamma,v_over_v0"


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["homogeneous", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def parse(text: str) -> tuple[str, np.ndarray]:
    lines = text.splitlines()
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    return lines[0], rows


def api_rows(qs, material: str, tapping: str, **overrides: float) -> np.ndarray:
    """The rows the Python API gives for the same rates (``steady_states`` on the whole list,
    most dilated stable state)."""
    p = make_parameters(material, tapping, overrides)
    out = []
    for states in steady_states([float(q) for q in qs], p):
        st = [s for s in states if s.stable][-1]
        out.append([st.q, st.chi_ss, st.s_over_p, st.gamma, st.v_over_v0])
    return np.array(out)


def api_row(q: float, material: str, tapping: str, **overrides: float) -> list[float]:
    """One rate through ``steady_state``."""
    st = steady_state(q, make_parameters(material, tapping, overrides))
    return [st.q, st.chi_ss, st.s_over_p, st.gamma, st.v_over_v0]


@pytest.mark.parametrize("material", ["sand", "glass"])
@pytest.mark.parametrize("tapping", ["off", "on"])
def test_q_list_matches_api(capsys, material, tapping):
    """--q prints the exact header and one row per rate, equal to the digit to the Python API
    (``steady_states`` over the same rates; ``steady_state`` one rate at a time agrees to 1e-11,
    the root refinement stopping at a slightly different iterate)."""
    qs = ["1e-6", "3.5e-3", "0.2"]
    code, out, err = run(capsys, "--material", material, "--tapping", tapping, "--q", *qs)
    assert code == 0 and err == ""
    header, rows = parse(out)
    assert header == HEADER
    assert rows.shape == (3, 5)
    np.testing.assert_array_equal(rows, api_rows(qs, material, tapping))
    for row, q in zip(rows, qs):
        np.testing.assert_allclose(row, api_row(float(q), material, tapping), rtol=1e-11)


def test_q_range_rows(capsys):
    """--q-range QMIN QMAX N gives N log-spaced rows from QMIN to QMAX."""
    code, out, err = run(capsys, "--material", "glass", "--tapping", "on", "--q-range", "1e-5", "1e-1", "7")
    assert code == 0 and err == ""
    header, rows = parse(out)
    assert header == HEADER and rows.shape == (7, 5)
    np.testing.assert_allclose(rows[:, 0], np.geomspace(1e-5, 1e-1, 7), rtol=1e-15)
    np.testing.assert_array_equal(rows, api_rows(np.geomspace(1e-5, 1e-1, 7), "glass", "on"))
    assert np.all(np.diff(rows[:, 1]) > 0.0)


def test_single_rate_range(capsys):
    """--q-range with N = 1 gives one row at QMIN."""
    code, out, _ = run(capsys, "--q-range", "0.01", "0.01", "1")
    assert code == 0
    _, rows = parse(out)
    assert rows.shape == (1, 5) and rows[0, 0] == 0.01


def test_set_overrides(capsys):
    """--set NAME=VALUE changes the parameters the rows are computed with."""
    code, out, _ = run(capsys, "--q", "1e-3", "--set", "xi0=0.6", "--set", "beta=10")
    assert code == 0
    _, rows = parse(out)
    np.testing.assert_array_equal(rows, api_rows([1e-3], "sand", "off", xi0=0.6, beta=10.0))
    assert abs(rows[0, 1] - api_row(1e-3, "sand", "off")[1]) > 1e-3


def test_out_writes_file(capsys, tmp_path: Path):
    """--out writes the same CSV to the file and nothing to stdout."""
    target = tmp_path / "curve.csv"
    code, out, err = run(capsys, "--material", "sand", "--tapping", "on", "--q", "1e-4", "0.05", "--out", str(target))
    assert code == 0 and out == "" and err == ""
    text = target.read_text()
    assert text.endswith("\n")
    code, out2, _ = run(capsys, "--material", "sand", "--tapping", "on", "--q", "1e-4", "0.05")
    assert text == out2
    assert parse(text)[0] == HEADER


@pytest.mark.parametrize(
    "argv",
    [
        ["--material", "rock"],
        ["--tapping", "maybe"],
        ["--q", "0"],
        ["--q", "-1e-3"],
        ["--q", "-0.001"],
        ["--q", "2"],
        ["--q", "5"],
        ["--q", "1e-3", "nan"],
        ["--q", "abc"],
        ["--set", "theta"],
        ["--set", "=0.1"],
        ["--set", "temperature=0.1"],
        ["--set", "theta=abc"],
        ["--set", "theta=0.35"],
        ["--set", "q0=1", "--q", "1.5"],
        ["--q-range", "1e-3", "1e-1", "0"],
        ["--q-range", "1e-3", "1e-1", "-3"],
        ["--q-range", "1e-3", "1e-1", "2.5"],
        ["--q-range", "0", "1e-1", "3"],
        ["--q-range", "1e-1", "1e-3", "3"],
        ["--q-range", "1e-3", "3", "3"],
        ["--q-range", "1e-3", "inf", "3"],
        ["--q-range", "-inf", "1e-3", "3"],
        ["--q-range", "nan", "1e-3", "3"],
        ["--q-range", "1e-3", "nan", "3"],
        ["--q-range", "1e-320", "1e-3", "3"],
        ["--q-range", "1e-3", "1e-1", "1e9"],
        ["--q", "inf"],
        ["--q", "1e-301"],
        ["--q", "1e-3", "--set", "q0=1e-4"],
        ["--q", "1e-3", "--q-range", "1e-3", "1e-1", "3"],
        ["--bogus"],
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv):
    """Bad input: exit code 2, exactly one line on stderr (no traceback), no CSV on stdout."""
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert err.startswith("shearband: error: ")


def test_rate_error_shows_plain_number(capsys):
    """A rate out of range from --q-range is quoted as a plain number (as typed), not as
    ``np.float64(3.0)``."""
    code, _, err = run(capsys, "--q-range", "1e-3", "3", "3")
    assert code == 2
    assert "np.float64" not in err and "3.0" in err


def test_no_steady_state_is_one_line_error(capsys):
    """A rate the layer cannot carry at any chi <= chihat(q) (here eps0 = 0.01 makes the
    saturated rate 2 eps0 C0 Lambda smaller than q = 0.01) has no homogeneous steady state:
    the CLI says so on one stderr line with exit code 2, not with a traceback."""
    assert steady_states(0.01, make_parameters("sand", "off", eps0=0.01)) == [[]]
    code, out, err = run(capsys, "--set", "eps0=0.01", "--q", "1e-4", "0.01")
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "0.01" in err


def test_bad_set_names_the_parameter(capsys):
    """A --set error names the offending parameter."""
    for argv, name in (
        (["--set", "temperature=0.1"], "temperature"),
        (["--set", "theta=abc"], "theta"),
        (["--set", "eps0=-1"], "eps0"),
    ):
        code, _, err = run(capsys, *argv)
        assert code == 2 and name in err and "--set" in err


@pytest.mark.system
def test_console_script(tmp_path: Path):
    """The installed console script runs, writes the CSV, and fails with exit 2 and one line."""
    script = Path(sys.executable).with_name("shearband")
    assert script.exists()
    target = tmp_path / "glass.csv"
    done = subprocess.run(
        [str(script), "homogeneous", "--material", "glass", "--q", "1e-3", "--out", str(target)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert target.read_text().splitlines()[0] == HEADER
    np.testing.assert_array_equal(parse(target.read_text())[1], api_rows([1e-3], "glass", "off"))
    bad = subprocess.run([str(script), "homogeneous", "--q", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr


@pytest.mark.parametrize(
    "argv, option, value",
    [
        (["--q-range", "1e-3", "inf", "3"], "--q-range", "QMAX = inf"),
        (["--q-range", "1e-320", "1e-3", "3"], "--q-range", "QMIN = 1e-320"),
        (["--q-range", "nan", "1e-3", "3"], "--q-range", "QMIN = nan"),
        (["--q-range", "1e-3", "1e-1", "2.5"], "--q-range", "'2.5'"),
        (["--q", "1e-3", "inf"], "--q", "q = inf"),
        (["--q", "1e-301"], "--q", "q = 1e-301"),
    ],
)
def test_rate_error_names_the_option_and_value(capsys, argv, option, value):
    """A non-finite, negative or out-of-range rate is refused (exit 2, one line) naming the
    option it came from and the offending value, with the accepted range."""
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert err.count("\n") == 1
    assert err.startswith(f"shearband: error: {option}: ")
    assert value in err


@pytest.mark.parametrize(
    "material, qs", [("sand", ["1e-20", "3.16e-20", "1e-19"]), ("glass", ["1e-41", "1e-40", "1e-39"])]
)
def test_tiny_rates_give_one_exact_state(capsys, material, qs):
    """At tiny rates (where the solver used to list 15-36 spurious states and print noise)
    each rate has one steady state (nothing on stderr), chi_ss rises with q above chihat0,
    Gamma > 0, and the rows equal steady_state's, which tests/physics checks against a
    60-digit reference."""
    code, out, err = run(capsys, "--material", material, "--q", *qs)
    assert code == 0 and err == ""
    _, rows = parse(out)
    assert np.all(np.diff(rows[:, 1]) > 0.0) and np.all(rows[:, 1] > 0.3)
    assert np.all(rows[:, 3] > 0.0)
    np.testing.assert_array_equal(rows, [api_row(float(q), material, "off") for q in qs])


def test_range_down_to_the_smallest_rate(capsys):
    """--q-range from the smallest accepted rate to just below q0 runs in every scene."""
    for material in ("sand", "glass"):
        for tapping in ("off", "on"):
            code, out, err = run(
                capsys, "--material", material, "--tapping", tapping, "--q-range", "1e-300", "1.999", "5"
            )
            assert code == 0 and err == "", err
            _, rows = parse(out)
            assert rows[0, 0] == 1e-300 and rows[-1, 0] == 1.999
            assert np.all(np.isfinite(rows))


def test_help_defines_every_column_and_default(capsys):
    """homogeneous --help shows the presets' defaults and defines each CSV column (gamma too)."""
    with pytest.raises(SystemExit) as done:
        main(["homogeneous", "--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "(default: sand)" in text and "(default: off)" in text
    for column in HEADER.split(","):
        assert f"\n  {column} " in text, column
    assert "mechanical noise" in text


def test_cli_rate_bound_is_the_solvers():
    """The CLI's smallest rate is the one the steady state is solved (and tested) down to."""
    from shearband import cli
    from shearband.physics.homogeneous import SLOWEST_RATE

    assert cli.MIN_RATE == SLOWEST_RATE
    with pytest.raises(ValueError):
        steady_states(0.5 * SLOWEST_RATE, make_parameters("sand", "off"))


@pytest.mark.parametrize(
    "out, said",
    [
        ("afile/x", "afile/x: cannot write the CSV: 'afile' is not a directory"),
        ("afile/x/y.csv", "afile/x/y.csv: cannot write the CSV: 'afile/x' is not a directory"),
        ("nodir/x.csv", "nodir/x.csv: cannot write the CSV: the directory 'nodir' does not exist"),
        ("x" * 300 + ".csv", "--out: the path component"),
    ],
)
def test_out_in_no_directory_is_refused_up_front(capsys, tmp_path: Path, monkeypatch, out, said):
    """``--out afile/x`` beside a regular file ``afile`` was exit 4 "I/O error" after the solve;
    like ``run --out afile/sub`` it is now one line and exit 2, before anything is computed."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("hi\n")
    solved = []
    monkeypatch.setattr(
        "shearband.physics.homogeneous.steady_states", lambda *a, **k: solved.append(a) or steady_states(*a, **k)
    )
    code, stdout, err = run(capsys, "--q", "1e-3", "--out", out)
    assert (code, stdout) == (2, "") and err.count("\n") == 1 and said in err, err
    assert not solved and (tmp_path / "afile").read_text() == "hi\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]
