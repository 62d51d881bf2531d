"""The command line in a pipe, a notebook or a batch job: a final line, no bar, a closed reader."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from run_helpers import SMALL, cli, write_case

pytestmark = pytest.mark.system

SWEEP = SMALL.replace("strain = 0.02", "strain = 0.004") + '\n[sweep]\n"loading.q" = [1e-3, 2e-3]\n'


def test_a_sweep_in_a_pipe_ends_with_one_line_naming_its_directory(tmp_path: Path) -> None:
    sweep, out = write_case(tmp_path, SWEEP, "sweep.toml"), tmp_path / "sweep"
    result = cli("sweep", sweep, "--out", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert result.stdout.splitlines() == [f"shearband: {out}: sweep of 2 points: 2 finished; table {out / 'sweep.csv'}"]
    quiet = cli("sweep", sweep, "--out", out, "--resume", "--quiet")
    assert quiet.returncode == 0 and quiet.stdout == "" and quiet.stderr == ""


def test_a_reader_that_has_gone_costs_the_line_not_the_run(tmp_path: Path) -> None:
    """``shearband run ... | head -0``: exit 0, the run complete, nothing on stderr."""
    case, out = write_case(tmp_path), tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before the run ends
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, stderr
    assert stderr == ""
    assert (out / "summary.json").is_file() and not (out / ".shearband.lock").exists()


# --- check validates a sweep file and every point, running nothing -----------------------------
def test_check_validates_a_sweep_and_lists_every_point(tmp_path: Path) -> None:
    sweep = write_case(tmp_path, SWEEP.replace("[1e-3, 2e-3]", "[1e-3, 2e-3, 4e-3]"), "sweep.toml")
    result = cli("check", sweep)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == f"{sweep}: ok (sweep of 3 points over loading.q)"
    assert [line.split(":")[0].strip() for line in lines[1:]] == [f"loading.q={q}" for q in ("0.001", "0.002", "0.004")]
    assert all("ok (q_b = " in line for line in lines[1:]) and result.stderr == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep.toml"]  # nothing ran


def test_check_names_the_sweep_point_a_value_breaks(tmp_path: Path) -> None:
    sweep = write_case(tmp_path, SWEEP.replace("[1e-3, 2e-3]", "[1e-3, 5.0]"), "sweep.toml")
    result = cli("check", sweep)
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "sweep.loading.q" in result.stderr and str(sweep) in result.stderr
    overridden = cli("check", sweep, "--set", "sweep.loading.q=[1e-3]")
    assert overridden.returncode == 0 and "sweep of 1 point over" in overridden.stdout


def test_homogeneous_into_head_ends_quietly_as_sigpipe_would() -> None:
    """``shearband homogeneous ... | head -1``: no "I/O error", exit 128 + SIGPIPE."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "shearband", "homogeneous", "--q-range", "1e-6", "1e-2", "20000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    assert proc.stdout.readline().startswith(b"q,chi_ss")
    proc.stdout.close()
    stderr = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 128 + signal.SIGPIPE and stderr == "", stderr


def test_check_of_a_case_made_a_sweep_by_set(tmp_path: Path) -> None:
    """``--set sweep.KEY=[...]`` makes a sweep of a plain case, as ``shearband sweep`` takes it."""
    case = write_case(tmp_path, SMALL)
    result = cli("check", case, "--set", "sweep.loading.q=[1e-3, 2e-3]")
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines()[0] == f"{case}: ok (sweep of 2 points over loading.q)"


def test_a_full_disk_under_stdout(tmp_path: Path) -> None:
    """``> /dev/full``: a run's result stands (exit 0, a warning); check's is its output (exit 4, named)."""
    case, out = write_case(tmp_path), tmp_path / "out"
    with open("/dev/full", "w") as full:
        run = subprocess.run(
            [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out)],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
        check = subprocess.run(
            [sys.executable, "-m", "shearband", "check", str(case)],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert run.returncode == 0 and run.stderr.count("\n") == 1 and "final line" in run.stderr
    assert (out / "summary.json").is_file()
    assert check.returncode == 4 and check.stderr == "shearband: error: I/O error: stdout: No space left on device\n"
