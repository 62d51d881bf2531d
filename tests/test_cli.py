"""The command line as a whole: its version, and what ``run`` shows on a terminal."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path

import pytest
from run_helpers import on_a_terminal, write_case

import shearband
from shearband.cli import main


def test_version_is_the_installed_distribution_s(capsys):
    """``shearband --version`` prints the package version, the one pip installed."""
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"shearband {shearband.__version__}"
    assert shearband.__version__ == version("shearband")


@pytest.mark.parametrize("quiet", [False, True])
def test_run_on_a_terminal_shows_progress_and_the_band_s_life_unless_quiet(tmp_path: Path, quiet: bool) -> None:
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "shearband", "run", str(write_case(tmp_path)), "--out", str(out)]
    code, seen = on_a_terminal(argv + (["--quiet"] if quiet else []))
    assert code == 0, seen
    life = f"shearband: {out}: "
    assert (life in seen) != quiet and ("strain" in seen) != quiet, seen
    if not quiet:
        assert "band" in seen.split(life, 1)[1]


@pytest.mark.parametrize("signum", [signal.SIGUSR1, signal.SIGHUP, signal.SIGTERM])
def test_a_signal_during_homogeneous_out_leaves_no_temporary_file(tmp_path: Path, signum: int) -> None:
    """``homogeneous --out`` streams into a temporary file: a signal ends it (128 + N) and removes it."""
    target = tmp_path / "theory.csv"
    proc = subprocess.Popen(
        [sys.executable, "-m", "shearband", "homogeneous", "--q-range", "1e-7", "0.5", "100000", "--out", str(target)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not os.listdir(tmp_path) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, proc.communicate()
        os.kill(proc.pid, signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signum, err
    assert err.count("\n") == 1 and signal.Signals(signum).name in err
    assert os.listdir(tmp_path) == []


def test_view_is_a_command_with_its_help(capsys):
    """``shearband view`` is listed by ``--help`` and says what it writes and its options."""
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0 and "view" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        main(["view", "--help"])
    out = capsys.readouterr().out
    assert stop.value.code == 0
    for word in ("paraview_view.py", "--screenshot", "--strain", "--no-open", "pvbatch", "pyvista"):
        assert word in out
