"""Every case file in ``cases/`` is a tested example, run in a short mode.

Each case is run in memory up to a nominal strain of 0.01 (frames every
0.005) with everything else as in the file, and one scalar of its last frame
is pinned against the value measured with that command (see ``PINNED``).

Tolerance: the solver is deterministic (same operations in the same order,
no random numbers unless a case asks for seeded noise), so a rerun on the
same platform reproduces the numbers bit for bit; across numpy builds and
CPUs the libm round-off differs at the 1e-15 level.  ``rel = 1e-6`` leaves
room for that and still catches any real change: tightening the step
tolerance (``numerics.rtol`` 1e-4 -> 1e-5) moves the pinned band widths by
2.0e-5 (rigid loading) to 1.3e-3 (glass) relative and the uniform case's chi
by 1.2e-3, i.e. 20 to 1300 times the tolerance.

A new case file fails ``test_case_pins_one_scalar`` until its value is
measured and added to ``PINNED``.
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

#: case name -> (observable of the last frame, value measured in the short mode).
#: Band widths are participation widths W in grain diameters (L = 100).
PINNED: dict[str, tuple[str, float]] = {
    "experiment_units": ("band_width", 6.398117667192023),
    "glass_localizing": ("band_width", 3.9918520725325135),
    "sand_localizing": ("band_width", 6.401702605398138),
    "sand_rigid": ("band_width", 6.8257873552389485),
    "sand_tapping": ("band_width", 6.035857949333753),
    "sand_uniform": ("mean_chi", 0.13910572683976113),
    "sand_wall_band": ("band_width", 3.3690121862221774),
}

RTOL = 1e-6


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
def test_case_pins_one_scalar(path):
    """The short run finishes all its frames and reproduces the pinned scalar."""
    assert path.stem in PINNED, f"measure a scalar of {path.name} in the short mode and add it to PINNED"
    name, expected = PINNED[path.stem]
    case = load_case(path, SHORT)
    frames = Simulation(case).run_in_memory()
    assert [f.strain for f in frames] == pytest.approx([0.0, 0.005, 0.01], abs=1e-12)
    assert frames[-1].observables[name] == pytest.approx(expected, rel=RTOL)
