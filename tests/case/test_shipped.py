"""The case files shipped with the package: ``shearband cases`` lists them, and ``run``, ``check``
and ``sweep`` take a shipped file's name for its path; the README's default case holds a band."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from shearband.case import shipped
from shearband.case.validation import load_case
from shearband.cli import main
from shearband.errors import InputError
from shearband.run.simulation import Simulation

ROOT = Path(__file__).resolve().parents[2]
CASES = ROOT / "cases"
#: The README's first command: install, then run the default case.
FIRST = re.search(r"```sh\n(.*?)\n```", (ROOT / "README.md").read_text(), re.S)


def first_line(path: Path) -> str:
    return path.read_text().splitlines()[0].removeprefix("#").strip()


def test_the_shipped_files_are_the_repository_s_cases_and_sweeps() -> None:
    found = shipped.shipped_cases()
    assert shipped.directory().resolve() == CASES.resolve()
    cases = sorted(p.stem for p in CASES.glob("*.toml"))
    sweeps = sorted(p.stem for p in (CASES / "sweeps").glob("*.toml"))
    assert [c.name for c in found if c.kind == "case"] == cases and "sand_steady_band" in cases
    assert [c.name for c in found if c.kind == "sweep"] == sweeps and "rheometer" in sweeps
    for case in found:
        assert case.description and case.description == first_line(case.path), case.name
        assert case.description.endswith((".", ")")), f"{case.name}: not a whole sentence: {case.description!r}"


def test_shearband_cases_lists_each_file_with_its_description(capsys) -> None:
    assert main(["cases"]) == 0
    out = capsys.readouterr().out
    assert str(shipped.directory()) in out.splitlines()[0]
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    for case in shipped.shipped_cases():
        assert lines[case.name].split(None, 1)[1] == case.description
    assert out.index("case files") < out.index("sand_steady_band") < out.index("sweep files") < out.index("rheometer")


@pytest.mark.parametrize("text", ["sand_steady_band", "sand_steady_band.toml"])
def test_a_case_is_found_by_its_name_with_or_without_the_suffix(text: str) -> None:
    assert Path(shipped.find_case(text, ("case",))) == CASES / "sand_steady_band.toml"


def test_a_sweep_is_found_among_the_sweeps_and_a_case_among_the_cases() -> None:
    assert Path(shipped.find_case("rheometer", ("sweep",))) == CASES / "sweeps" / "rheometer.toml"
    assert Path(shipped.find_case("rheometer", ("case", "sweep"))) == CASES / "sweeps" / "rheometer.toml"
    with pytest.raises(InputError, match="no shipped case file of that name"):
        shipped.find_case("rheometer", ("case",))
    with pytest.raises(InputError, match="no shipped sweep file of that name"):
        shipped.find_case("sand_localizing", ("sweep",))


def test_an_existing_path_is_itself_and_a_missing_path_is_left_to_the_reader(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sand_steady_band").write_text("")  # a file of that name here: the file, not the shipped one
    assert shipped.find_case("sand_steady_band") == "sand_steady_band"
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
    assert main(["check", "sand_steady_band"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{CASES / 'sand_steady_band.toml'}: ok") and "overburden G = 0.023544" in out
    assert main(["sweep", "sand_steady_band", "--out", "s"]) == 2
    assert "no shipped sweep file" in capsys.readouterr().err and not (tmp_path / "s").exists()


def test_the_readme_s_first_command_runs_a_shipped_case() -> None:
    assert FIRST, "the README has no shell block"
    (name,) = re.findall(r"shearband run (\S+) --out", FIRST.group(1))
    assert Path(shipped.find_case(name, ("case",))) == CASES / "sand_steady_band.toml"


def test_the_default_case_forms_a_band_that_stays_against_the_moving_wall() -> None:
    """The README's case: a band at all frames but the first, at the moving wall (y = L), its
    width a few grains and steady over the last quarter of the run, the stress settled."""
    case = load_case(CASES / "sand_steady_band.toml")
    frames = Simulation(case).run_in_memory()
    width = [f.observables["band_width"] for f in frames]
    banded = [w for w in width if w is not None and math.isfinite(w)]
    assert len(frames) > 100 and len(banded) >= 0.95 * len(frames)
    length = case.layer.width
    assert all(f.observables["band_center"] > 0.9 * length for f in frames[1:])
    last = width[3 * len(width) // 4 :]
    assert 2.0 < min(last) and max(last) < 10.0 and (max(last) - min(last)) < 0.01 * max(last)
    stress = [f.stress for f in frames[3 * len(frames) // 4 :]]
    assert max(stress) - min(stress) < 1e-4 * max(stress)
