"""The case files shipped with the package: ``shearband cases`` lists them, and ``run``, ``check``
and ``sweep`` take a shipped file's name for its path."""

from __future__ import annotations

from pathlib import Path

import pytest

from shearband.case import shipped
from shearband.cli import main
from shearband.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"


def first_line(path: Path) -> str:
    return path.read_text().splitlines()[0].removeprefix("#").strip()


def test_the_shipped_files_are_the_repository_s_cases_and_sweeps() -> None:
    found = shipped.shipped_cases()
    assert shipped.directory().resolve() == CASES.resolve()
    cases = sorted(p.stem for p in CASES.glob("*.toml"))
    sweeps = sorted(p.stem for p in (CASES / "sweeps").glob("*.toml"))
    assert [c.name for c in found if c.kind == "case"] == cases and "sand_localizing" in cases
    assert [c.name for c in found if c.kind == "sweep"] == sweeps and "rheometer" in sweeps
    for case in found:
        assert case.description and case.description == first_line(case.path), case.name


def test_shearband_cases_lists_each_file_with_its_description(capsys) -> None:
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    assert str(shipped.directory()) in out.splitlines()[0]
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    for case in shipped.shipped_cases():
        assert lines[case.name].split(None, 1)[1] == case.description
    assert out.index("case files") < out.index("sand_localizing") < out.index("sweep files") < out.index("rheometer")


@pytest.mark.parametrize("text", ["sand_localizing", "sand_localizing.toml"])
def test_a_case_is_found_by_its_name_with_or_without_the_suffix(text: str) -> None:
    assert Path(shipped.find_case(text, ("case",))) == CASES / "sand_localizing.toml"


def test_a_sweep_is_found_among_the_sweeps_and_a_case_among_the_cases() -> None:
    assert Path(shipped.find_case("rheometer", ("sweep",))) == CASES / "sweeps" / "rheometer.toml"
    assert Path(shipped.find_case("rheometer", ("case", "sweep"))) == CASES / "sweeps" / "rheometer.toml"
    with pytest.raises(InputError, match="no shipped case file of that name"):
        shipped.find_case("rheometer", ("case",))
    with pytest.raises(InputError, match="no shipped sweep file of that name"):
        shipped.find_case("sand_localizing", ("sweep",))


def test_an_existing_path_is_itself_and_a_missing_path_is_left_to_the_reader(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sand_localizing").write_text("")  # a file of that name here: the file, not the shipped one
    assert shipped.find_case("sand_localizing") == "sand_localizing"
    assert shipped.find_case("elsewhere/sand_localizing.toml") == "elsewhere/sand_localizing.toml"


@pytest.mark.parametrize("command", [["run", "no_such_case", "--out", "x"], ["check", "no_such_case"]])
def test_a_name_that_is_no_file_nor_shipped_case_is_one_line_exit_2(command, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(command) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.splitlines()
    assert line.startswith("shearband: error: no_such_case: no such file") and "shearband cases" in line
    assert captured.out == "" and not (tmp_path / "x").exists()


def test_check_and_sweep_take_a_shipped_name(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["check", "sand_localizing"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{CASES / 'sand_localizing.toml'}: ok") and "q_b = 0.001" in out
    assert main(["sweep", "sand_localizing", "--out", "s"]) == 2
    assert "no shipped sweep file" in capsys.readouterr().err and not (tmp_path / "s").exists()
