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


@pytest.mark.system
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


@pytest.mark.system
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


@pytest.mark.system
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


COMMANDS = ("homogeneous", "run", "check", "keys", "schema", "sweep", "view")


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_s_help_has_a_description_and_its_exit_codes(command: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    out = capsys.readouterr().out
    assert stop.value.code == 0
    usage, description = out.split("\n\n")[:2]
    assert usage.startswith(f"usage: shearband {command}") and len(description.strip()) > 20
    assert "exit codes:" in out and "  0    done" in out
    if command in ("run", "check", "sweep", "schema"):
        assert "shearband keys" in out


def test_the_positionals_are_named_for_what_they_take_and_the_options_say_their_defaults(capsys) -> None:
    helps = {}
    for command in ("run", "check", "sweep"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        helps[command] = capsys.readouterr().out
    assert "CASE_OR_SWEEP" in helps["check"] and "sweep file" in helps["check"]
    assert "\n  SWEEP " in helps["sweep"] and "[sweep] table" in helps["sweep"]
    assert "\n  CASE " in helps["run"]
    for command in ("run", "sweep"):
        assert "no final line on stdout" in " ".join(helps[command].split())
    assert "(default: 1)" in " ".join(helps["sweep"].split())


def test_a_stopped_run_s_line_has_the_error_prefix(tmp_path: Path, capsys) -> None:
    """Every line of a command that fails starts ``shearband: error:`` (a run stopped by its wall time too)."""
    out = tmp_path / "out"
    code = main(["run", str(write_case(tmp_path)), "--out", str(out), "--max-wall", "1e-9", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3 and err and all(line.startswith("shearband: error: ") for line in err), err


def test_a_ctrl_c_before_the_command_starts_is_one_line(monkeypatch, capsys) -> None:
    """A Ctrl-C while the command line is still being set up (imports, the parser) is exit 130 and
    one line, never a traceback."""
    import shearband.cli as cli

    def interrupted() -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    try:
        code = main(["keys"])
    except KeyboardInterrupt:
        pytest.fail("the KeyboardInterrupt escaped main()")
    assert code == 130 and capsys.readouterr().err == "shearband: error: interrupted\n"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_while_the_command_line_is_set_up_is_one_line(monkeypatch, capsys, signum) -> None:
    """SIGTERM or SIGHUP while the command line imports its modules (here: while it builds its
    parser) is held until the imports end, then ends the command: exit 128 + N, one line."""
    import shearband.cli as cli

    built = cli.build_parser

    def signalled():
        os.kill(os.getpid(), signum)
        return built()

    monkeypatch.setattr(cli, "build_parser", signalled)
    assert main(["keys"]) == 128 + signum
    assert capsys.readouterr().err == f"shearband: error: interrupted by {signal.Signals(signum).name}\n"
    assert signal.getsignal(signum) is signal.SIG_DFL


def test_a_stop_signal_a_callback_swallowed_still_ends_homogeneous(tmp_path, monkeypatch, capsys) -> None:
    """A stop signal whose exception is swallowed where it was raised (inside a C callback:
    numba's compiler calling back into Python) still ends ``homogeneous --out`` before its file
    is installed: exit 128 + N, one line, no file and no temporary file."""
    from shearband.cli.console import Signalled
    from shearband.physics import homogeneous

    solve = homogeneous.steady_states

    def swallowing(*args, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGUSR1)
            time.sleep(0.05)
        except Signalled:
            pass  # (what ctypes does with an exception raised in a callback)
        return solve(*args, **kwargs)

    monkeypatch.setattr(homogeneous, "steady_states", swallowing)
    target = tmp_path / "theory.csv"
    assert main(["homogeneous", "--q-range", "1e-4", "1e-2", "5", "--out", str(target)]) == 128 + signal.SIGUSR1
    assert capsys.readouterr().err == "shearband: error: interrupted by SIGUSR1\n"
    assert os.listdir(tmp_path) == []


def _closed(stream: str, *args: str) -> subprocess.CompletedProcess:
    """``shearband ARGS`` started with its stdout (``>&-``) or stderr (``2>&-``) closed."""
    redirect = ">&-" if stream == "stdout" else "2>&-"
    command = " ".join([sys.executable, "-m", "shearband", *args]) + f" {redirect}"
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=120)


CASE_FILE = str(Path(__file__).resolve().parent.parent / "cases" / "sand_localizing.toml")


@pytest.mark.system
@pytest.mark.parametrize("args", [("check", CASE_FILE), ("homogeneous", "--q", "1e-3"), ("keys",)])
def test_a_closed_stdout_is_an_io_error_of_one_line(args) -> None:
    done = _closed("stdout", *args)
    assert done.returncode == 4, done.stderr
    assert done.stderr.startswith("shearband: error: I/O error: stdout") and done.stderr.count("\n") == 1


@pytest.mark.system
@pytest.mark.parametrize(
    "args, code",
    [(("check", CASE_FILE), 0), (("homogeneous", "--q", "1e-3"), 0), (("check", "/no/such/case.toml"), 2)],
)
def test_a_closed_stderr_costs_no_traceback_and_no_stdout(args, code) -> None:
    done = _closed("stderr", *args)
    assert done.returncode == code
    assert "Traceback" not in done.stdout and "error" not in done.stdout
    assert bool(done.stdout) == (code == 0)


@pytest.mark.system
@pytest.mark.parametrize("delay", [0.3, 0.45, 0.6])
def test_a_ctrl_c_at_the_start_is_one_line(delay: float) -> None:
    """SIGINT 0.3 to 0.6 s after start (the imports, numpy's among them, or the check itself): one
    line, exit 130 (or done before it arrived)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "shearband", "check", CASE_FILE],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert "Traceback" not in err, err
    # (130, or killed by SIGINT as Python ends some interrupted runs: the shell sees 130 either way)
    interrupted = proc.returncode in (130, -signal.SIGINT) and err == "shearband: error: interrupted\n"
    assert interrupted or (proc.returncode, err) == (0, ""), (proc.returncode, err)
