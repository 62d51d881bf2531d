"""CF-1.10: the IOOS compliance checker (``compliance-checker --test=cf:1.10``) finds no error in a
real run's ``fields.nc`` and a real sweep's ``sweep.nc``, and does find one in a file made wrong."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import SMALL, write_case

from shearband.cli import main
from shearband.io.layout import FIELDS_NC, SWEEP_DATASET
from shearband.sweep.execute import run_sweep_file

pytestmark = pytest.mark.system  # (the checker runs as a process, as a user runs it)
pytest.importorskip("compliance_checker")

#: Two rates and two tapping states (a number and a text key), two extract strains.
SWEEP = SMALL + '[sweep]\n"loading.q" = [1e-3, 2e-3]\n"tapping.preset" = ["off", "on"]\n'
SWEEP += "[sweep.extract]\nstrains = [0.01, 0.02]\n"


def check(path: Path) -> dict[str, list[str]]:
    """What ``compliance-checker --test=cf:1.10`` says of ``path``: its errors (high priority)
    and warnings (medium), each ``"section: message"``."""
    done = subprocess.run(
        _command(path),
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode in (0, 1), done.stderr[-2000:]  # (1: some check failed)
    report = json.loads(done.stdout[done.stdout.index("{") :])["cf:1.10"]
    return {
        level: [f"{item['name']}: {msg}" for item in report[f"{level}_priorities"] for msg in item["msgs"]]
        for level in ("high", "medium")
    }


def _command(path: Path) -> list[str]:
    checker = shutil.which("compliance-checker", path=str(Path(sys.executable).parent))
    assert checker, "compliance-checker is not installed beside this Python"
    return [checker, "--test=cf:1.10", "--format=json", "--output=-", str(path)]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("cf-run")
    assert main(["run", str(write_case(base)), "--out", str(base / "run"), "--quiet"]) == 0
    return base / "run"


def test_fields_nc_has_no_cf_error(run_dir: Path) -> None:
    said = check(run_dir / FIELDS_NC)
    assert said["high"] == [], said
    assert said["medium"] == [], said


def test_sweep_nc_has_no_cf_error(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert run_sweep_file(write_case(tmp_path, SWEEP, "sweep.toml"), out).exit_code == 0
    said = check(out / SWEEP_DATASET)
    assert said["high"] == [], said
    assert said["medium"] == [], said


def test_the_checker_finds_what_is_wrong(run_dir: Path, tmp_path: Path) -> None:
    """The check can fail: a unit UDUNITS does not know (as fields.nc had: grain_diameter) and a
    strain with axis = T but no time units are errors."""
    netCDF4 = pytest.importorskip("netCDF4")
    wrong = tmp_path / FIELDS_NC
    shutil.copyfile(run_dir / FIELDS_NC, wrong)
    with netCDF4.Dataset(wrong, "a") as ds:
        ds["y"].units = "grain_diameter"
        ds["strain"].axis = "T"
    said = check(wrong)
    assert any("grain_diameter" in line and "UDUNITS" in line for line in said["high"]), said
    assert any("strain" in line and "time units" in line for line in said["high"]), said
