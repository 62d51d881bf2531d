"""Every case file in ``cases/`` is a tested example, run in a short mode.

Each case is run in memory as the file says, to its final strain, and
checked against something independent of its own digits: the same case refined in space and time
(twice the cells, a tenth of the step tolerance).  At every frame the band
width, the stress and the mean compactivity of the case's own numerics must
lie within 1 % of the refined run's: the accuracy the case files promise."""

from __future__ import annotations

from pathlib import Path

import pytest

from shearband.case.validation import load_case
from shearband.cli import main
from shearband.run.simulation import Simulation

CASES_DIR = Path(__file__).resolve().parent.parent / "cases"
CASE_FILES = sorted(CASES_DIR.glob("*.toml"))


#: The observables compared with the refined run, and the relative tolerance.
COMPARED = ("band_width", "stress", "mean_chi")
TOLERANCE = 0.01


def refined(case):
    """The case on twice the cells with a tenth of the step tolerance."""
    return case.updated({"layer.cells": 2 * case.layer.cells, "numerics.rtol": case.numerics.rtol / 10})


def assert_close_to_refined(case):
    frames = Simulation(case).run_in_memory()
    reference = Simulation(refined(case)).run_in_memory()
    assert [f.strain for f in frames] == pytest.approx([f.strain for f in reference], abs=1e-12)
    for f, r in zip(frames, reference):
        for name in COMPARED:
            a, b = f.observables.get(name, f.stress), r.observables.get(name, r.stress)
            assert a == pytest.approx(b, rel=TOLERANCE, abs=1e-12, nan_ok=True), (f.strain, name, a, b)
    return frames


def test_cases_are_found():
    """The glob sees the case directory (a wrong path would test nothing)."""
    names = {p.stem for p in CASE_FILES}
    assert "sand_localizing" in names and "sand_steady_band" in names  # the README's examples
    assert len(names) >= 6


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_case_passes_check(path, capsys):
    """``shearband check CASE`` accepts every shipped case (exit code 0)."""
    assert main(["check", str(path)]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_case_matches_its_refined_run(path):
    """Over the case's whole strain, every frame within 1 % of the refined run."""
    case = load_case(path)
    frames = assert_close_to_refined(case)
    assert frames[-1].strain == pytest.approx(case.loading.strain, rel=1e-12)
    assert len(frames) == len(Simulation(case).times)
