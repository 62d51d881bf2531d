"""Robustness of ``shearband run``: kills, signals, solver failures, resumes.

* SIGKILL at an arbitrary moment, then ``--resume``: the result equals an
  uninterrupted run to 1e-12 and the frame list has no gaps or duplicates
  (with checkpoints at frames, and with wall-clock checkpoints between frames).
* SIGINT / SIGTERM / SIGHUP / SIGUSR1: a clean end (status "interrupted",
  exit 128 + the signal, a checkpoint, consistent files, no lock, no
  temporary file) that resumes exactly.
* A run that cannot succeed stops with exit 3 and a named reason, keeping its
  frames and last good state, with no NaN in any file.
* A crash in the middle of any file write (simulated in-process) leaves a
  resumable directory.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import meshio
import numpy as np
import pytest
from run_helpers import SMALL, cli, frame_times, history_rows, pvd_entries, tree, write_case

from shearband.cli import main
from shearband.io import atomic
from shearband.io.checkpoint import read_checkpoint
from shearband.io.history import read_history
from shearband.model.layer import LayerModel
from shearband.physics.observables import MISSING_COLUMNS
from shearband.run import simulation
from shearband.run.frames import frame_strains
from shearband.run.trackers import signal_name, stop_signals

#: ~40 frames of a localizing layer of 200 cells (a second or two in a subprocess).
BIG = """\
[layer]
width = 100.0
cells = 200

[loading]
q = 1e-3
strain = 0.2

[initial]
chi = 0.1
perturbation = 0.1
center = 50.0

[output]
every = 0.005
"""
BIG_FRAMES = len(frame_strains(0.2, 0.005))  # 41

SMALL_FRAMES = len(frame_strains(0.02, 0.002))  # 11
#: A checkpoint after every accepted step (checkpoint_wall must be > 0).
WALL = "checkpoint_wall = 1e-9\ncheckpoint_every = 1.0\n"


class Killed(BaseException):
    """Stands for the process dying: nothing in shearband catches it."""


# --- helpers -----------------------------------------------------------------------
@contextlib.contextmanager
def spawn(case: Path, out: Path) -> Iterator[subprocess.Popen]:
    """``shearband run CASE --out OUT`` in the background; killed if the test leaves it running."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.communicate()


def rows_written(out: Path) -> int:
    try:
        return max(0, len((out / "history.csv").read_text().splitlines()) - 1)
    except OSError:
        return 0


def wait_for_rows(proc: subprocess.Popen, out: Path, rows: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while rows_written(out) < rows:
        assert proc.poll() is None, f"run ended before {rows} frames: {proc.communicate()}"
        assert time.monotonic() < deadline, "run too slow"
        time.sleep(0.005)


def assert_consistent(out: Path, n_frames: int | None = None) -> int:
    """The pvd lists frames 0..n-1, each complete and finite; history has whole rows."""
    entries = pvd_entries(out)
    names = [f"frames/frame_{k:05d}.vtu" for k in range(len(entries))]
    assert [name for _, name in entries] == names  # no gaps, no duplicates
    for strain, name in entries:
        mesh = meshio.read(out / name)  # complete (a partial file does not parse)
        assert float(mesh.field_data["strain"][0]) == strain  # the series' time value is the strain
        q = mesh.cell_data["q"][0]
        for name, array in mesh.cell_data.items():  # (log10_q is NaN where q = 0: no rate to take the log of)
            assert np.all(np.isfinite(array[0]) | ((name == "log10_q") & (q == 0.0))), name
    text = (out / "history.csv").read_text()
    assert text.endswith("\n")
    rows = history_rows(out)
    assert all(len(row) == len(rows[0]) for row in rows)
    header = rows[0]
    for row in rows[1:]:  # finite; empty only where a value may be missing, the band true/false
        for column, v in zip(header, row):
            if column == "band":
                assert v in ("true", "false")
            elif v == "":
                assert column in MISSING_COLUMNS, column
            else:
                assert np.isfinite(float(v)), (column, v)
    assert [int(row[0]) for row in rows[1:]] == list(range(len(rows) - 1))
    if n_frames is not None:
        assert len(entries) == n_frames == len(rows) - 1
    return len(entries)


def assert_same_run(out: Path, ref: Path) -> None:
    """``out`` ended like the uninterrupted ``ref``: to 1e-12, same frames and steps."""
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"
    assert pvd_entries(out) == pvd_entries(ref)
    assert sorted(os.listdir(out / "frames")) == sorted(os.listdir(ref / "frames"))
    assert_consistent(out)
    a, b = history_rows(out), history_rows(ref)
    assert a[0] == b[0] and len(a) == len(b)
    ca_, cb_ = read_history(out / "history.csv"), read_history(ref / "history.csv")  # missing cells as NaN
    ha, hb = np.column_stack(list(ca_.values())), np.column_stack(list(cb_.values()))
    np.testing.assert_allclose(ha, hb, rtol=1e-12, atol=1e-12)  # NaN where NaN (no band), alike
    assert np.array_equal(ha[:, [0, -1]], hb[:, [0, -1]])  # frame numbers and step counts
    last = pvd_entries(ref)[-1][1]
    ma, mb = meshio.read(out / last), meshio.read(ref / last)
    for name, arrays in mb.cell_data.items():
        np.testing.assert_allclose(ma.cell_data[name][0], arrays[0], rtol=1e-12, atol=1e-12)
    ca, cb = read_checkpoint(out), read_checkpoint(ref)
    assert ca.n_frames == cb.n_frames and ca.state.steps == cb.state.steps
    assert abs(ca.state.t - cb.state.t) <= 1e-12 * cb.state.t
    np.testing.assert_allclose(ca.state.u, cb.state.u, rtol=1e-12, atol=1e-12)
    # stronger than required: the continuation is bit for bit (a perturbed step size
    # or stepper history would change the results by less than 1e-12)
    assert ca.state.dt == cb.state.dt and np.array_equal(ca.state.u, cb.state.u)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (out, ref))
    for key, value in sb["final"].items():
        if value is None:  # a missing value (no band at the end) is missing in both
            assert sa["final"][key] is None, key
        else:
            assert sa["final"][key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    for key in ("steps", "rejected_steps", "newton_iterations", "rate_evaluations", "frames"):
        assert sa["run"][key] == sb["run"][key], key


def assert_no_nan_anywhere(out: Path) -> None:
    for path in out.rglob("*"):
        if path.is_file() and path.suffix in (".csv", ".json", ".pvd"):
            assert "nan" not in path.read_text().lower() and "inf" not in path.read_text().lower()
    assert_consistent(out)
    assert np.all(np.isfinite(read_checkpoint(out).state.u))


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    """In-process runs skip fsync (durability, not atomicity): it dominates their time."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def _reference(base: Path, text: str) -> Path:
    out = base / "ref"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        assert main(["run", str(write_case(base, text)), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def big_ref(tmp_path_factory) -> Path:
    """The uninterrupted run of BIG."""
    return _reference(tmp_path_factory.mktemp("big"), BIG)


@pytest.fixture(scope="module")
def small_ref(tmp_path_factory) -> Path:
    """The uninterrupted run of SMALL."""
    return _reference(tmp_path_factory.mktemp("small"), SMALL)


# --- SIGKILL and resume --------------------------------------------------------------
@pytest.mark.system
def test_sigkill_then_resume_equals_uninterrupted_run(tmp_path: Path, big_ref: Path) -> None:
    case, out = write_case(tmp_path, BIG), tmp_path / "out"
    with spawn(case, out) as proc:
        wait_for_rows(proc, out, 6)
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()
    assert read_checkpoint(out).n_frames < BIG_FRAMES  # killed partway
    assert_consistent(out)

    result = cli("run", case, "--out", out, "--resume")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert_same_run(out, big_ref)


@pytest.mark.system
def test_sigkill_after_a_checkpoint_between_frames_resumes_exactly(tmp_path: Path, big_ref: Path) -> None:
    """Freeze the run (SIGSTOP) until its checkpoint lies between two frames, then SIGKILL."""
    case, out = write_case(tmp_path, BIG + WALL), tmp_path / "out"
    at_frames = set(frame_times(big_ref))
    with spawn(case, out) as proc:
        wait_for_rows(proc, out, 4)
        for _ in range(200):
            os.kill(proc.pid, signal.SIGSTOP)
            checkpoint = read_checkpoint(out)
            if checkpoint.state.t not in at_frames:
                break
            os.kill(proc.pid, signal.SIGCONT)
            assert proc.poll() is None, "run ended before a checkpoint between frames was seen"
            time.sleep(0.002)
        else:
            pytest.fail("never saw a checkpoint between frames")
        os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    assert 0 < checkpoint.n_frames < BIG_FRAMES
    assert frame_times(big_ref)[checkpoint.n_frames - 1] < checkpoint.state.t
    assert checkpoint.state.t < frame_times(big_ref)[checkpoint.n_frames]

    assert main(["run", str(case), "--out", str(out), "--resume", "--quiet"]) == 0
    assert_same_run(out, big_ref)


@pytest.mark.parametrize("evaluations", [23, 61, 99])
def test_crash_mid_step_with_wall_checkpoints_resumes_exactly(
    tmp_path: Path, small_ref: Path, monkeypatch, evaluations: int
) -> None:
    """Die inside the k-th evaluation of the model (rate or Jacobian), mid-step:
    the checkpoint of the last accepted step resumes exactly."""
    case, out = write_case(tmp_path, SMALL + WALL), tmp_path / "out"
    originals = {name: getattr(LayerModel, name) for name in ("rate", "rate_and_jacobian")}
    calls = {"n": 0}

    def dying(method):
        def wrapped(self, u, t):
            calls["n"] += 1
            if calls["n"] == evaluations:
                raise Killed
            return method(self, u, t)

        return wrapped

    for name, method in originals.items():
        monkeypatch.setattr(LayerModel, name, dying(method))
    with pytest.raises(Killed):
        main(["run", str(case), "--out", str(out), "--quiet"])
    for name, method in originals.items():
        monkeypatch.setattr(LayerModel, name, method)
    checkpoint = read_checkpoint(out)
    assert checkpoint.state.t not in set(frame_times(small_ref))  # between frames
    assert_consistent(out)
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    assert_same_run(out, small_ref)


# --- SIGINT, SIGTERM, SIGHUP, SIGUSR1, and the other signals that would end the process -------
_SIGNALS = [
    signal.SIGINT,
    signal.SIGTERM,
    signal.SIGHUP,
    signal.SIGUSR1,
    signal.SIGUSR2,
    signal.SIGALRM,
    signal.SIGXCPU,
    signal.SIGPROF,
    signal.SIGRTMIN + 2,
]


@pytest.mark.system
@pytest.mark.parametrize("signum, code", [(s, 128 + s) for s in _SIGNALS], ids=[signal_name(s) for s in _SIGNALS])
def test_signal_ends_the_run_cleanly_and_it_resumes(tmp_path: Path, big_ref: Path, signum, code) -> None:
    case, out = write_case(tmp_path, BIG), tmp_path / "out"
    with spawn(case, out) as proc:
        wait_for_rows(proc, out, 6)
        os.kill(proc.pid, signum)
        _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == code, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "interrupted" in lines[0] and "Traceback" not in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["reason"] == signal_name(signum)
    assert not (out / ".shearband.lock").exists()
    checkpoint = read_checkpoint(out)
    assert 0 < checkpoint.n_frames < BIG_FRAMES
    assert assert_consistent(out, checkpoint.n_frames) == summary["run"]["frames"]
    assert not [p for p in out.rglob(".*") if p.is_file() and p.name != ".shearband-run.json"]  # no temp files

    assert main(["run", str(case), "--out", str(out), "--resume", "--quiet"]) == 0
    assert_same_run(out, big_ref)


def test_a_signal_the_process_handles_itself_is_left_to_it() -> None:
    """A timer's SIGALRM handler (or an ignored SIGPROF) is kept; SIGTERM is always taken."""
    previous = signal.signal(signal.SIGALRM, lambda *_: None), signal.signal(signal.SIGPROF, signal.SIG_IGN)
    try:
        taken = stop_signals()
        assert signal.SIGALRM not in taken and signal.SIGPROF not in taken and signal.SIGTERM in taken
    finally:
        signal.signal(signal.SIGALRM, previous[0])
        signal.signal(signal.SIGPROF, previous[1])
    assert {signal.SIGALRM, signal.SIGUSR2, signal.SIGXCPU} <= set(stop_signals())
    assert signal.SIGPIPE not in stop_signals() and signal.SIGQUIT not in stop_signals()


@pytest.mark.system
@pytest.mark.parametrize("stepper", ["bdf2", "scipy_bdf"])
def test_signal_in_process_between_frames_resumes_exactly(tmp_path: Path, monkeypatch, stepper: str) -> None:
    """SIGINT in the middle of a step.  bdf2 keeps the last accepted step; scipy_bdf,
    which cannot restart between frames, keeps the last frame."""
    text = SMALL + f'\n[numerics]\nstepper = "{stepper}"\n'
    (tmp_path / "ref").mkdir()
    ref = _reference(tmp_path / "ref", text)
    halfway = json.loads((ref / "summary.json").read_text())["run"]["rate_evaluations"] // 2
    case, out = write_case(tmp_path, text), tmp_path / "out"
    calls = {"n": 0}

    def signalling(method):
        def wrapper(self, u, t):
            calls["n"] += 1
            if calls["n"] == halfway:
                os.kill(os.getpid(), signal.SIGINT)
            return method(self, u, t)

        return wrapper

    originals = {name: getattr(LayerModel, name) for name in ("rate", "rate_and_jacobian")}
    for name, method in originals.items():
        monkeypatch.setattr(LayerModel, name, signalling(method))
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 130
    for name, method in originals.items():
        monkeypatch.setattr(LayerModel, name, method)
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    checkpoint = read_checkpoint(out)
    assert 0 < checkpoint.n_frames < SMALL_FRAMES
    at_frame = checkpoint.state.t == frame_times(out)[-1]
    assert at_frame == (stepper == "scipy_bdf")
    assert_consistent(out, checkpoint.n_frames)
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    assert_same_run(out, ref)


# --- runs that cannot succeed ------------------------------------------------------------
@pytest.mark.system
def test_unstable_explicit_run_stops_with_named_reason(tmp_path: Path) -> None:
    """Forward Euler with a fixed step far above the diffusion limit blows up."""
    case = write_case(tmp_path, BIG + '\n[numerics]\nstepper = "forward_euler"\ndt = 0.5\n')
    out = tmp_path / "out"
    result = cli("run", case, "--out", out)
    assert result.returncode == 3
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert "stopped" in lines[0] and ("non-finite" in lines[0] or "unstable" in lines[0])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped"
    assert summary["reason"] == "step failed"
    assert "non-finite" in summary["detail"] or "unstable" in summary["detail"]
    checkpoint = read_checkpoint(out)
    n = summary["run"]["frames"]
    assert 1 < n < BIG_FRAMES
    assert checkpoint.n_frames == n == assert_consistent(out, n)
    assert checkpoint.state.t >= frame_times(out)[-1]  # the last good state
    assert summary["final"]["time"] == checkpoint.state.t
    assert_no_nan_anywhere(out)

    # unchanged case: the resume runs (and stops the same way)
    before = pvd_entries(out)
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 3
    assert pvd_entries(out) == before
    assert json.loads((out / "summary.json").read_text())["reason"] == "step failed"
    assert_no_nan_anywhere(out)


@pytest.mark.parametrize(
    "loading, numerics, reason",
    [
        ("", "dt_min = 2.0\n", "step size below dt_min"),
        ("s_initial = 1.0\n", 'stepper = "bdf2"\nmax_newton = 1\ndt = 1.0\n', "step failed"),
    ],
    ids=["dt_floor", "newton"],
)
def test_stop_in_the_first_step_keeps_frame_zero(
    tmp_path: Path, capsys, loading: str, numerics: str, reason: str
) -> None:
    text = SMALL.replace("strain = 0.02\n", "strain = 0.02\n" + loading) + "\n[numerics]\n" + numerics
    case, out = write_case(tmp_path, text), tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"] == reason
    assert summary["run"]["frames"] == 1 and summary["final"]["time"] == 0.0
    checkpoint = read_checkpoint(out)
    assert checkpoint.n_frames == 1 and checkpoint.state.t == 0.0
    assert_no_nan_anywhere(out)
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 3


def test_non_finite_fields_stop_the_run_and_keep_the_last_good_frame(tmp_path: Path, monkeypatch, capsys) -> None:
    """A state the model accepts whose fields are not finite: no frame, no NaN written."""
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    original = simulation.cell_fields

    def fields(model, u):
        result = original(model, u)
        if fields.calls >= 5:
            result["q"] = np.full_like(result["q"], np.nan)
        fields.calls += 1
        return result

    fields.calls = 0
    monkeypatch.setattr(simulation, "cell_fields", fields)
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 3
    assert "non-finite" in capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"] == "non-finite values"
    n = summary["run"]["frames"]
    assert read_checkpoint(out).n_frames == n
    assert read_checkpoint(out).state.t == frame_times(out)[-1]
    assert_no_nan_anywhere(out)


# --- refused resumes ---------------------------------------------------------------
@pytest.mark.system
def test_resume_with_changed_case_file_is_refused(tmp_path: Path) -> None:
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    (out / "summary.json").unlink()  # as if killed at the very end
    before = tree(out)
    case.write_text(SMALL.replace("chi = 0.1", "chi = 0.12"))
    result = cli("run", case, "--out", out, "--resume")
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr
    assert str(case) in lines[0] and "case differs" in lines[0]
    assert tree(out) == before


def test_resume_with_changed_override_is_refused(tmp_path: Path, capsys) -> None:
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    before = tree(out)
    assert main(["run", str(case), "--out", str(out), "--resume", "--set", "numerics.rtol=1e-5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "case differs" in err[0]
    assert tree(out) == before


def test_resume_without_checkpoint_is_refused(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path, SMALL)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["run", str(case), "--out", str(empty), "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    missing = tmp_path / "missing"
    assert main(["run", str(case), "--out", str(missing), "--resume"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not missing.exists() and os.listdir(empty) == []


def test_unreadable_checkpoint_is_refused(tmp_path: Path, capsys) -> None:
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    (out / "checkpoint.npz").write_bytes(b"not a checkpoint")
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "checkpoint.npz" in err[0]


# --- a crash inside a file write ---------------------------------------------------------
@pytest.mark.parametrize("at", [1, 2, 5, 12, 21])
def test_kill_inside_an_in_place_update_leaves_a_resumable_directory(
    tmp_path: Path, small_ref: Path, monkeypatch, at: int
) -> None:
    """The ``at``-th in-place update (a history row or the index's new entry) is torn halfway
    by a kill: the resume cuts both files to its checkpoint and continues exactly."""
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    original = atomic.write_at
    calls = {"n": 0}

    def tearing(target, data, offset):
        calls["n"] += 1
        if calls["n"] == at:
            original(target, data[: len(data) // 2], offset)
            raise Killed
        return original(target, data, offset)

    monkeypatch.setattr(atomic, "write_at", tearing)
    with pytest.raises(Killed):
        main(["run", str(case), "--out", str(out), "--quiet"])
    monkeypatch.setattr(atomic, "write_at", original)
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    assert_same_run(out, small_ref)


def _count_writes(case: Path, out: Path, monkeypatch) -> int:
    original = atomic.write_and_replace
    calls = {"n": 0}

    def counting(tmp, data, target):
        calls["n"] += 1
        return original(tmp, data, target)

    monkeypatch.setattr(atomic, "write_and_replace", counting)
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    monkeypatch.setattr(atomic, "write_and_replace", original)
    return calls["n"]


@pytest.mark.parametrize("at", [*range(1, 11), 17, 24, -2, -1])
def test_crash_inside_any_write_leaves_a_resumable_directory(
    tmp_path: Path, small_ref: Path, monkeypatch, at: int
) -> None:
    """The ``at``-th atomic write dies halfway: a partial temporary file (of a process that
    died) stays behind, the target keeps its old content.  Negative: counted from the last write."""
    case, out = write_case(tmp_path, SMALL), tmp_path / "out"
    if at < 0:
        at += _count_writes(case, tmp_path / "count", monkeypatch) + 1
    original = atomic.write_and_replace
    calls = {"n": 0}

    def dying(tmp, data, target):
        calls["n"] += 1
        if calls["n"] == at:
            leftover = tmp.with_name(tmp.name.replace(f".sb{os.getpid()}-", ".sb1-", 1))  # a dead process's
            leftover.write_bytes(data[: len(data) // 2])
            raise Killed
        return original(tmp, data, target)

    monkeypatch.setattr(atomic, "write_and_replace", dying)
    with pytest.raises(Killed):
        main(["run", str(case), "--out", str(out), "--quiet"])
    monkeypatch.setattr(atomic, "write_and_replace", original)

    if at == 1:  # died writing the first checkpoint: nothing to resume, but no --force needed
        assert main(["run", str(case), "--out", str(out), "--resume"]) == 2
        assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    else:
        if (out / "fields.pvd").exists() and (out / "history.csv").exists():
            assert_consistent(out)
        assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    assert_same_run(out, small_ref)
    leftovers = [p for p in out.rglob(".*") if p.is_file() and p.name != ".shearband-run.json"]
    assert leftovers == []
