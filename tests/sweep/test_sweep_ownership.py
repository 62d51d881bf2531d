"""A sweep's point directories are the sweep's: a run into one is refused while the sweep runs,
and what the sweep gathers (sweep.csv, sweep.nc) is only ever its own points' runs.

``shearband run case.toml --out S/p000_chi-0.08 --force --set initial.chi=0.3`` between two points
of a running sweep used to be accepted (the point's own lock is free then): the sweep exited 0
with the chi = 0.3 profile in sweep.nc under initial.chi = 0.08.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import BASE, point_dir, table, wait_for, write

import shearband
from shearband.cli import main
from shearband.errors import InputError
from shearband.io.layout import FIELDS_NC, SUMMARY, SWEEP_DATASET
from shearband.io.netcdf import read_fields
from shearband.sweep.execute import run_sweep_file
from shearband.sweep.result import SweepReporter

xr = pytest.importorskip("xarray")

ROOT = Path(__file__).resolve().parents[2]
CASE = BASE.replace("chi = 0.1", "chi = 0.08")
SWEEP = CASE + '[sweep]\n"initial.chi" = [0.08, 0.09]\n[sweep.extract]\nstrains = [0.002, 0.004]\n'
FIRST = "initial.chi=0.08"


class AfterFirstPoint(SweepReporter):
    """Calls ``act(directory)`` once, when the first point has ended (the sweep still runs)."""

    def __init__(self, act):
        self.act, self.done = act, False

    def point(self, outcome):
        if not self.done:
            self.done = True
            self.act(outcome.directory)


def chi_profiles(out: Path) -> np.ndarray:
    """sweep.nc's chi profiles: (point, extract strain, y)."""
    with xr.open_dataset(out / SWEEP_DATASET) as ds:
        return ds["chi"].values.copy()


def own_profiles(directory: Path) -> np.ndarray:
    """The point's fields.nc chi at the extract strains 0.002 and 0.004."""
    fields = read_fields(directory / FIELDS_NC)
    return np.array([fields["chi"][np.flatnonzero(np.isclose(fields["strain"], e))[-1]] for e in (0.002, 0.004)])


def test_a_run_into_a_point_of_a_running_sweep_is_refused(tmp_path: Path, capsys) -> None:
    case = write(tmp_path, CASE, "case.toml")
    tried: list[int] = []

    def intrude(directory: Path) -> None:
        argv = ["run", str(case), "--out", str(directory), "--force", "--set", "initial.chi=0.3", "--quiet"]
        tried.append(main(argv))
        with pytest.raises(InputError, match="is a point of the sweep in"):
            shearband.run_case(str(case), out=directory, force=True, overrides=["initial.chi=0.3"])

    out = tmp_path / "out"
    result = run_sweep_file(write(tmp_path, SWEEP), out, reporter=AfterFirstPoint(intrude))
    err = capsys.readouterr().err
    assert tried == [2], err
    assert err.count("\n") == 1 and f"is a point of the sweep in {out}, which is running (pid " in err, err
    assert result.exit_code == 0 and [r["status"] for r in table(out)] == ["finished"] * 4
    first = point_dir(out, FIRST)
    np.testing.assert_array_equal(chi_profiles(out)[0], own_profiles(first))
    assert own_profiles(first)[0].min() < 0.2  # the chi = 0.08 layer's, not a chi = 0.3 one
    # once the sweep has ended, its point directories are the user's again
    assert main(["run", str(case), "--out", str(first), "--force", "--set", "initial.chi=0.3", "--quiet"]) == 0


def test_a_point_whose_files_were_replaced_fails_and_is_not_gathered(tmp_path: Path, capsys) -> None:
    """Another case's run copied into a point's directory (which no lock can stop) after the point
    ended: the sweep fails the point by name (exit 3), and gathers none of that run's numbers."""
    other = tmp_path / "other"
    assert main(["run", str(write(tmp_path, CASE, "case.toml")), "--out", str(other), "--set", "initial.chi=0.3"]) == 0
    capsys.readouterr()

    def replace(directory: Path) -> None:
        for name in (FIELDS_NC, SUMMARY, "history.csv"):
            shutil.copyfile(other / name, directory / name)

    out = tmp_path / "out"
    result = run_sweep_file(write(tmp_path, SWEEP), out, reporter=AfterFirstPoint(replace))
    assert result.exit_code == 3
    failed = [p for p in result.points if p.status == "failed"]
    assert [p.label for p in failed] == [FIRST]
    assert "holds a run of another case (its summary.json and fields.nc): not gathered" in failed[0].reason
    rows = table(out)
    assert [r["status"] for r in rows] == ["failed", "failed", "finished", "finished"]
    assert rows[0]["stress"] == "" and rows[0]["band_width"] == ""  # none of the other run's numbers
    profiles = chi_profiles(out)
    assert np.isnan(profiles[0]).all() and np.isfinite(profiles[1]).all()
    with xr.open_dataset(out / SWEEP_DATASET) as ds:
        assert str(ds["status"].values[0]) == "failed"
    points = json.loads((out / "points.json").read_text())["points"]
    assert all(len(p["fingerprint"]) == 64 for p in points)


@pytest.mark.system
def test_the_command_line_run_between_points_is_refused(tmp_path: Path) -> None:
    """The attack itself: a sweep in one process, the run in another between its points."""
    slow = CASE.replace("strain = 0.004", "strain = 0.5")
    # (the second point runs far longer than the intruder takes to start; SIGTERM ends it)
    path = write(tmp_path, slow + '[sweep]\n"loading.strain" = [0.5, 30.0]\n', "sweep.toml")
    out = tmp_path / "out"
    command = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(out), "--quiet"]
    sweep = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        first = out / "p000_strain-0.5"
        assert wait_for(lambda: (first / SUMMARY).is_file() or sweep.poll() is not None, 120)
        assert sweep.poll() is None, "the sweep ended before the run could be tried"
        case = write(tmp_path, slow, "case.toml")
        run = [sys.executable, "-m", "shearband", "run", str(case), "--out", str(first), "--force"]
        sets = ["--set", "initial.chi=0.3", "--set", "loading.strain=0.004", "--set", "output.every=0.002"]
        intruder = subprocess.run([*run, *sets], cwd=ROOT, capture_output=True, text=True)
        running = sweep.poll() is None
    finally:
        sweep.send_signal(signal.SIGTERM)
        _, err = sweep.communicate(timeout=120)
    assert intruder.returncode == 2, intruder.stderr
    assert "is a point of the sweep in" in intruder.stderr and intruder.stderr.count("\n") == 1
    assert running, "the sweep ended while the run was tried"
    assert json.loads((first / SUMMARY).read_text())["case"]["initial"]["chi"] == 0.08
    assert sweep.returncode == 128 + signal.SIGTERM, err
