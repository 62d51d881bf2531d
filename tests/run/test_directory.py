"""Run directories: what --force may delete, the lock, I/O errors, numerical failures, wall-time limit."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, cli, history_rows, pvd_entries, reference_run, tree, write_case
from run_helpers import run_quiet as run

from shearband.io import atomic, vtk
from shearband.io.checkpoint import read_checkpoint
from shearband.io.layout import FIELDS_NC, LOCK, MANIFEST
from shearband.model.layer import LayerModel
from shearband.run.frames import frame_strains
from shearband.run.lock import RunLock

FRAMES = len(frame_strains(0.02, 0.002))  # 11
#: SMALL with a step cap: some 20 000 steps, long enough for a second process to meet it.
SLOW = SMALL.replace("[output]", "[numerics]\ndt_max = 0.001\n\n[output]")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return reference_run(tmp_path_factory.mktemp("ref"))


# --- --force -----------------------------------------------------------------------
def test_force_deletes_only_what_the_manifest_lists(tmp_path: Path, reference: Path) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "run"
    assert run(case, out) == 0
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["frames"] == FRAMES and "history.csv" in manifest["files"]
    (out / "analysis").mkdir()
    (out / "analysis" / "fit.py").write_text("print(1)\n")
    (out / "frames" / "notes.txt").write_text("mine\n")
    assert run(case, out, "--force") == 0
    assert (out / "analysis" / "fit.py").read_text() == "print(1)\n"
    assert (out / "frames" / "notes.txt").read_text() == "mine\n"
    assert history_rows(out) == history_rows(reference)


@pytest.mark.parametrize("name", ["checkpoint.npz", "summary.json", "fields.pvd", "history.csv"])
def test_force_refuses_a_directory_without_a_manifest(tmp_path: Path, name: str, capsys) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / name).write_text("a user's file\n")
    (out / "thesis.tex").write_text("precious\n")
    before = tree(out)
    assert run(write_case(tmp_path), out, "--force") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and MANIFEST in err
    assert tree(out) == before and sorted(os.listdir(out)) == sorted([name, "thesis.tex"])


@pytest.mark.parametrize("where", [".", ".."])
def test_force_never_deletes_the_current_directory_or_above(tmp_path: Path, where: str, monkeypatch) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "a" / "run"
    assert run(case, out) == 0
    (out / "keep.txt").write_text("x")
    monkeypatch.chdir(out if where == "." else out / "frames")
    before = tree(out)
    assert run(case, Path(where), "--force") == 2
    assert tree(out) == before


@pytest.mark.system
def test_empty_out_is_refused(tmp_path: Path, monkeypatch) -> None:
    case = write_case(tmp_path)
    work = tmp_path / "cwd"
    work.mkdir()
    (work / "file.txt").write_text("x")
    monkeypatch.chdir(work)
    for command in (["run", str(case), "--out", "", "--force"], ["homogeneous", "--q", "1e-3", "--out", ""]):
        result = cli(*command)
        assert result.returncode == 2 and result.stderr.count("\n") == 1 and "--out" in result.stderr
    assert os.listdir(work) == ["file.txt"]


# --- the lock ----------------------------------------------------------------------
def _spawn(case: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out), "--quiet", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_frames(out: Path, proc: subprocess.Popen, count: int = 2) -> None:
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if len(pvd_entries(out)) >= count:
                return
        except (OSError, SyntaxError, AttributeError):  # not written yet, or mid-replace
            pass
        time.sleep(0.05)
    raise AssertionError(f"the first run made no frames (exit {proc.poll()})")


@pytest.mark.system
def test_a_second_writer_is_refused_while_a_run_is_live(tmp_path: Path) -> None:
    case = write_case(tmp_path, SLOW)
    out = tmp_path / "run"
    first = _spawn(case, out)
    try:
        _wait_for_frames(out, first)
        for mode in ("--force", "--resume"):
            second = cli("run", case, "--out", out, "--quiet", mode)
            assert second.returncode == 2, second.stderr
            assert second.stderr.count("\n") == 1
            assert f"is being written by another shearband process (pid {first.pid})" in second.stderr
        assert first.poll() is None
    finally:
        if first.poll() is None:
            first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    assert first.returncode == 128 + signal.SIGTERM, err
    for _, name in pvd_entries(out):  # the first run's files are whole: every listed frame exists
        assert (out / name).is_file()
    assert len(history_rows(out)) - 1 == len(pvd_entries(out)) >= read_checkpoint(out).n_frames
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"


@pytest.mark.system
def test_a_held_lock_refuses_a_run_in_another_process(tmp_path: Path, reference: Path) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    before = tree(out)
    with RunLock(out):
        result = cli("run", write_case(tmp_path), "--out", out, "--resume")
    assert result.returncode == 2 and f"(pid {os.getpid()})" in result.stderr
    assert tree(out) == before


# --- I/O errors --------------------------------------------------------------------
@pytest.fixture(scope="module")
def write_count(tmp_path_factory) -> int:
    """How many atomic writes a run of SMALL makes."""
    base = tmp_path_factory.mktemp("count")
    calls = []
    original = atomic.write_and_replace

    def counting(tmp, data, target):
        calls.append(target)
        original(tmp, data, target)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(atomic, "write_and_replace", counting)
        assert run(write_case(base), base / "run") == 0
    return len(calls)


def _disk_full(monkeypatch, at: int, persistent: bool) -> None:
    original = atomic.write_and_replace
    count = [0]

    def full(tmp, data, target):
        count[0] += 1
        if count[0] == at or (persistent and count[0] > at):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        original(tmp, data, target)

    monkeypatch.setattr(atomic, "write_and_replace", full)


@pytest.mark.parametrize(
    "at, persistent",
    [(1, False), (2, False), (5, False), (12, False), (-2, False), (-1, False), (2, True), (7, True), (-1, True)],
)
def test_disk_full_at_any_write_stops_cleanly_and_resumes(
    tmp_path: Path, reference: Path, write_count: int, monkeypatch, capsys, at: int, persistent: bool
) -> None:
    """ENOSPC at the ``at``-th atomic write (negative: from the last), once or from then on."""
    case = write_case(tmp_path)
    at = at if at > 0 else write_count + 1 + at
    out = tmp_path / "run"
    _disk_full(monkeypatch, at, persistent)
    capsys.readouterr()
    code = run(case, out)
    err = capsys.readouterr().err
    monkeypatch.undo()
    assert code == 4
    lines = err.splitlines()
    assert len(lines) == 1 and "No space left on device" in err and ".tmp" not in err, err
    assert "Traceback" not in err
    if not out.exists():  # failed before anything was computed: nothing left behind
        assert at <= 5  # checkpoint, manifest, fields.nc, history.csv, fields.pvd
        assert run(case, out) == 0
    else:
        summary = out / "summary.json"
        if summary.exists() and code == 4:
            data = json.loads(summary.read_text())
            assert data["status"] == "stopped" and data["reason"] == "I/O error" and data["resumable"]
        elif code == 4:
            assert "summary.json not written" in err
        assert run(case, out, "--resume") == 0
    assert history_rows(out) == history_rows(reference)
    assert pvd_entries(out) == pvd_entries(reference)
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()
    assert tree(out / "frames") == tree(reference / "frames")


def test_frames_removed_mid_run_names_the_directory(tmp_path: Path, monkeypatch, capsys) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "run"
    original = vtk.FieldWriter.append

    def vanishing(self, record):
        if record.index == 4:
            shutil.rmtree(out / "frames")
        original(self, record)

    monkeypatch.setattr(vtk.FieldWriter, "append", vanishing)
    capsys.readouterr()
    assert run(case, out) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{out / 'frames'}:" in err and ".tmp" not in err
    assert json.loads((out / "summary.json").read_text())["reason"] == "I/O error"


# --- numerical failures -------------------------------------------------------------
@pytest.mark.parametrize(
    "error",
    [
        np.linalg.LinAlgError("Singular matrix"),
        OverflowError(34, "Result too large"),
        ZeroDivisionError("float division by zero"),
        FloatingPointError("overflow"),
        RuntimeWarning("overflow encountered in exp"),
    ],
)
def test_numerical_errors_in_the_solver_are_step_failures(
    tmp_path: Path, monkeypatch, capsys, error: Exception
) -> None:
    case = write_case(tmp_path, SMALL.replace("[output]", '[numerics]\nstepper = "bdf2"\n\n[output]'))
    out = tmp_path / "run"
    original = LayerModel.rate_and_jacobian
    calls = [0]

    def breaking(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] > 30:
            raise error
        return original(self, *args, **kwargs)

    monkeypatch.setattr(LayerModel, "rate_and_jacobian", breaking)
    capsys.readouterr()
    assert run(case, out) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and type(error).__name__ in err and "Traceback" not in err
    data = json.loads((out / "summary.json").read_text())
    assert data["status"] == "stopped" and data["resumable"] is False


@pytest.mark.system
@pytest.mark.parametrize("stepper", ["bdf2", "crank_nicolson", "rodas4p"])
def test_tiny_rate_is_a_named_stop_not_a_traceback(tmp_path: Path, stepper: str) -> None:
    """q = 1e-300 (steps of 1e292 overflowed the predictor of bdf2) is refused before anything runs:
    below the slowest rate (1e-12) the clock does not resolve the steps."""
    result = cli(
        "run",
        write_case(tmp_path),
        "--out",
        tmp_path / "run",
        "--quiet",
        "--set",
        "loading.q=1e-300",
        "--set",
        f"numerics.stepper={stepper}",
        "--max-wall",
        "20",
    )
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "loading.q: must be >=" in result.stderr


# --- wall-time limit ---------------------------------------------------------------
def test_wall_time_limit_stops_resumably_and_the_resume_is_exact(tmp_path: Path, reference: Path, capsys) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "run"
    capsys.readouterr()
    assert run(case, out, "--max-wall", "1e-9") == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "wall-time limit" in err and "--resume" in err
    data = json.loads((out / "summary.json").read_text())
    assert (data["status"], data["reason"], data["resumable"]) == ("stopped", "wall-time limit", True)
    assert read_checkpoint(out).n_frames < FRAMES
    # the limit is not part of the case: a case file that sets one resumes the same run
    assert run(case, out, "--resume", "--max-wall", "1e-9") == 3
    assert run(case, out, "--resume") == 0
    assert history_rows(out) == history_rows(reference)
    assert pvd_entries(out) == pvd_entries(reference)
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()


@pytest.mark.system
def test_case_key_max_wall_and_the_absurd_step_warning(tmp_path: Path) -> None:
    text = SMALL.replace("[output]", "[numerics]\ndt_max = 1e-5\nmax_wall = 0.5\n\n[output]")
    result = cli("run", write_case(tmp_path, text), "--out", tmp_path / "run", "--quiet")
    assert result.returncode == 3
    lines = result.stderr.splitlines()
    assert len(lines) == 2 and "warning" in lines[0] and "steps" in lines[0] and "wall-time limit" in lines[1]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["resumable"] is True
    check = cli("check", write_case(tmp_path, text, "c.toml"))
    assert check.returncode == 0 and check.stderr.count("warning") == 1
    assert not (tmp_path / "run" / LOCK).exists()  # held while running only


def test_resume_where_q_b_t_and_the_strain_grid_differ_in_the_last_digit(tmp_path: Path, monkeypatch) -> None:
    """fields.pvd lists each frame at q_b t (as the frame has it), which for q_b = 3e-3 is not the
    strain grid's value at frame 7: a resume after it checks the index against the former."""
    case = write_case(tmp_path)
    ref, out = tmp_path / "ref", tmp_path / "run"
    flags = ("--set", "loading.q=3e-3")
    assert run(case, ref, *flags) == 0
    original = vtk.FieldWriter.append

    def full_at_nine(self, record):
        if record.index == 9:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        original(self, record)

    monkeypatch.setattr(vtk.FieldWriter, "append", full_at_nine)
    assert run(case, out, *flags) == 4
    monkeypatch.undo()
    assert read_checkpoint(out).n_frames == 9
    assert run(case, out, "--resume") == 0
    assert pvd_entries(out) == pvd_entries(ref)
    assert (out / FIELDS_NC).read_bytes() == (ref / FIELDS_NC).read_bytes()
    assert tree(out).keys() == tree(ref).keys()
    for name in ("history.csv", "fields.pvd", "kymograph.vtr", *(f"frames/frame_{k:05d}.vtu" for k in range(FRAMES))):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
