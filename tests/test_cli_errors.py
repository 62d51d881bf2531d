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


@pytest.mark.parametrize(
    "override, key",
    [
        ("layer.cells=1000000000000000000", "layer.cells"),
        ("loading.strain=1e6", "loading.strain"),
        ("output.every=1e-7", "output.every"),
        ("loading.s_initial=1e300", "loading.s_initial"),
    ],
)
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


@pytest.mark.parametrize(
    "args",
    [
        ["run", str(CASE), *SHORT, "--set", "loading.s_initial=1e300", "--out", "{out}"],
        ["homogeneous", "--q", "5e-324"],
    ],
)
def test_no_warning_reaches_stderr(tmp_path: Path, args: list[str]) -> None:
    result = cli(*[a.format(out=tmp_path / "out") for a in args])
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "Warning" not in result.stderr, result.stderr


def test_max_wall_must_be_positive(tmp_path: Path, capsys) -> None:
    assert main(["run", str(CASE), "--out", str(tmp_path / "o"), "--max-wall", "-1"]) == 2
    assert "--max-wall: must be a positive finite number of seconds" in one_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv, expected",
    [
        (["frob"], "shearband: error: argument COMMAND: invalid choice"),
        (["run", "x.toml", "--out", "y", "--bogus"], "shearband: error: unrecognized arguments: --bogus"),
        (["run", "--out", "x"], "shearband: error: shearband run: the following arguments are required: CASE"),
    ],
)
def test_usage_errors_name_the_command_once(capsys, argv: list[str], expected: str) -> None:
    assert main(argv) == 2
    assert one_line(capsys).startswith(expected)


# --- input that must be refused before any work ------------------------------------------
def test_a_case_file_over_the_size_limit_is_refused_before_parsing(tmp_path: Path, capsys) -> None:
    """A 93 MB case of 5 million keys took minutes to parse before its error; past 1 MB nothing is parsed."""
    import time

    from shearband.case.schema import MAX_CASE_BYTES

    big = tmp_path / "big.toml"
    line = "[loading]\nq = 1e-3\nstrain = 0.02\n" + "# padding\n" * (MAX_CASE_BYTES // 10)
    big.write_text(line)
    start = time.perf_counter()
    assert main(["check", str(big)]) == 2
    assert time.perf_counter() - start < 2.0
    err = one_line(capsys)
    assert f"{big}: cannot read case file: larger than 1 MB" in err, err
    big.write_text(line[:MAX_CASE_BYTES])  # at the limit: read
    assert main(["check", str(big)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
def test_an_endless_device_as_case_file_ends_at_once(device: str) -> None:
    """``check /dev/zero`` read forever with growing memory; now at most the limit + 1 bytes are read."""
    if not Path(device).exists():
        pytest.skip(f"no {device}")
    out = cli("check", device)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert f"{device}: cannot read case file: larger than 1 MB" in out.stderr


def test_a_byte_order_mark_is_accepted(tmp_path: Path, capsys) -> None:
    """A UTF-8 BOM (written by some editors) was 'Invalid statement (line 1, column 1)'."""
    case = tmp_path / "bom.toml"
    case.write_bytes(b"\xef\xbb\xbf" + SMALL.encode())
    assert main(["check", str(case)]) == 0
    capsys.readouterr()
    case.write_bytes(b"\xef\xbb\xbf" + b"[loading\n")  # an error after a BOM keeps its position
    assert main(["check", str(case)]) == 2
    assert "line 1" in one_line(capsys)


def test_a_fixed_step_implying_too_many_steps_is_refused(capsys) -> None:
    """``numerics.dt = 1e-300`` warned 'about 5e+301 steps' and ran; now check refuses it, naming the key
    and the most steps a run may take."""
    from shearband.case.schema import MAX_STEPS

    assert main(["check", str(CASE), "--set", "numerics.stepper=bdf2", "--set", "numerics.dt=1e-300"]) == 2
    err = one_line(capsys)
    assert "--set: numerics.dt: " in err and f"{MAX_STEPS:.0e}" in err, err
    # 1000 tau in steps of 1e-4: 1e7 steps, at the bound: accepted
    assert main(["check", str(CASE), "--set", "numerics.stepper=bdf2", "--set", "numerics.dt=1e-4"]) == 0
    capsys.readouterr()


@pytest.mark.parametrize(
    "override",
    ["layer.width=1e300", "initial.width=1e300", "initial.width=1e-300", "layer.width=1e-300", "transport.ell=1e300"],
)
def test_lengths_whose_grid_or_seed_overflow_are_refused_with_the_key(capsys, override: str) -> None:
    """These gave exit 3 'numerical failure' with no key; the accepted range is stated."""
    key = override.partition("=")[0]
    assert main(["check", str(CASE), "--set", override]) == 2
    err = one_line(capsys)
    assert f"--set: {key}: must be" in err and "1e+06 grain diameters" in err, err


def test_lengths_at_the_bounds_run(tmp_path: Path) -> None:
    """The extremes of the accepted lengths run to the end (no overflow in the grid or the seed)."""
    for n, sets in enumerate(
        (
            ["layer.width=1e6", "initial.width=1e6", "initial.center=0", "transport.ell=1e6"],
            ["layer.width=1e-6", "initial.width=1e-6", "initial.center=0"],
            ["layer.width=1e6", "initial.width=1e-6", "initial.center=5e5"],
        )
    ):
        out = tmp_path / f"run{n}"
        args = [a for s in sets for a in ("--set", s)]
        result = cli("run", write_case(tmp_path), "--out", out, "--quiet", *args)
        assert result.returncode == 0, result.stderr
        assert (out / "summary.json").is_file()


def test_a_cross_key_error_names_the_key_it_is_about(capsys) -> None:
    """``--set loading.strain=1e-12`` said 'loading.strain: must be <= loading.strain'; the rule is about
    output.every (from the file), and the line says so."""
    assert main(["check", str(CASE), "--set", "loading.strain=1e-12"]) == 2
    err = one_line(capsys)
    assert f"--set: loading.strain: output.every (from {CASE}): must be <= loading.strain = 1e-12" in err, err


def test_a_set_section_name_with_a_newline_is_blamed_on_set(capsys) -> None:
    """A non-printable section name given by --set was blamed on the case file."""
    assert main(["check", str(CASE), "--set", "load\ning.q=1e-3"]) == 2
    err = one_line(capsys)
    assert err.startswith("shearband: error: --set: load\\ning: unknown section"), err
