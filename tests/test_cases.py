"""Every case file in ``cases/`` is a tested example, run in a short mode.

Each case is run in memory up to a nominal strain of 0.01 (frames every
0.005) with everything else as in the file, and checked against something
independent of its own digits: the same case refined in space and time
(twice the cells, a tenth of the step tolerance).  At every frame the band
width, the stress and the mean compactivity of the case's own numerics must
lie within 1 % of the refined run's: the accuracy the case files promise.
``-m slow`` runs the same comparison over each case's whole strain.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from shearband.cli import main
from shearband.io.case import load_case
from shearband.run.simulation import Simulation

CASES_DIR = Path(__file__).resolve().parent.parent / "cases"
CASE_FILES = sorted(CASES_DIR.glob("*.toml"))

#: The short mode: strain 0.01 (10 tau at q_b = 1e-3), frames every 0.005.
SHORT = ["loading.strain=0.01", "output.every=0.005"]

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
            assert a == pytest.approx(b, rel=TOLERANCE, abs=1e-12), (f.strain, name, a, b)
    return frames


def test_cases_are_found():
    """The glob sees the case directory (a wrong path would test nothing)."""
    names = {p.stem for p in CASE_FILES}
    assert "sand_localizing" in names  # the README's default case
    assert len(names) >= 6


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_case_passes_check(path, capsys):
    """``shearband check CASE`` accepts every shipped case (exit code 0)."""
    assert main(["check", str(path)]) == 0
    assert "ok" in capsys.readouterr().out


@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_case_matches_its_refined_run(path):
    """The short run finishes all its frames, each within 1 % of the refined run."""
    case = load_case(path, SHORT)
    frames = assert_close_to_refined(case)
    assert [f.strain for f in frames] == pytest.approx([0.0, 0.005, 0.01], abs=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("path", CASE_FILES, ids=[p.stem for p in CASE_FILES])
def test_whole_case_matches_its_refined_run(path):
    """Over the case's whole strain, every frame within 1 % of the refined run."""
    assert_close_to_refined(load_case(path))
