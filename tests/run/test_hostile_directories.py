"""A run directory that lies: links where the run's files go, foreign bookkeeping names,
outputs that do not match the checkpoint, hand-edited manifests and checkpoints, odd --out paths.

Each case ends in one line on stderr and exit 2, nothing outside the directory touched.
"""

from __future__ import annotations

import errno
import io
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, cli, history_rows, tree, write_case

from shearband.cli import main
from shearband.io import vtk
from shearband.io.layout import CHECKPOINT, FIELDS_NC, FRAMES_DIR, HISTORY, LOCK, MANIFEST, PVD, SUMMARY
from shearband.run import simulation
from shearband.run.frames import frame_strains

FRAMES = len(frame_strains(0.02, 0.002))  # 11
BDF2 = SMALL.replace("[output]", '[numerics]\nstepper = "bdf2"\n\n[output]')


def run(case: Path, out: Path, *extra: str) -> int:
    return main(["run", str(case), "--out", str(out), "--quiet", *extra])


def one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("finished")
    out = base / "run"
    assert run(write_case(base), out) == 0
    return out


def copy_of(finished: Path, tmp_path: Path, name: str = "run") -> Path:
    out = tmp_path / name
    shutil.copytree(finished, out, symlinks=True)
    return out


# --- links and names the tool does not own ---------------------------------------------------
def test_a_lock_that_is_a_link_is_refused_and_its_target_untouched(tmp_path: Path, capsys) -> None:
    victim = tmp_path / "v"
    victim.write_text("precious\n")
    out = tmp_path / "d"
    out.mkdir()
    (out / LOCK).symlink_to("../v")
    assert run(write_case(tmp_path), out) == 2
    one_line(capsys, LOCK, "symbolic link")
    assert victim.read_text() == "precious\n" and os.listdir(out) == [LOCK]


def test_a_manifest_that_is_a_link_makes_the_directory_not_empty(tmp_path: Path, capsys) -> None:
    victim = tmp_path / "m.txt"
    victim.write_text("my notes\n")
    out = tmp_path / "d2"
    out.mkdir()
    (out / MANIFEST).symlink_to("../m.txt")
    for extra in ((), ("--force",)):
        assert run(write_case(tmp_path), out, *extra) == 2
        one_line(capsys, MANIFEST)
    assert victim.read_text() == "my notes\n" and os.listdir(out) == [MANIFEST]


@pytest.mark.parametrize("name", [LOCK, MANIFEST])
def test_foreign_bookkeeping_names_make_the_directory_not_empty(tmp_path: Path, name: str, capsys) -> None:
    out = tmp_path / "d"
    out.mkdir()
    (out / name).write_text("a user's file, not shearband's\n")
    assert run(write_case(tmp_path), out) == 2
    one_line(capsys, "not empty")
    assert (out / name).read_text() == "a user's file, not shearband's\n"


def test_frames_linked_to_another_run_are_refused_and_that_run_keeps_its_frames(
    finished: Path, tmp_path: Path, capsys
) -> None:
    run_a, run_b = copy_of(finished, tmp_path, "runA"), copy_of(finished, tmp_path, "runB")
    before = tree(run_a)
    shutil.rmtree(run_b / FRAMES_DIR)
    (run_b / FRAMES_DIR).symlink_to(run_a / FRAMES_DIR)
    for extra in (("--force",), ("--resume",)):
        assert run(write_case(tmp_path), run_b, *extra) == 2
        one_line(capsys, FRAMES_DIR, "symbolic link")
    assert tree(run_a) == before and len(os.listdir(run_a / FRAMES_DIR)) == FRAMES


@pytest.mark.parametrize("name", [SUMMARY, HISTORY, PVD, CHECKPOINT])
def test_a_run_file_that_is_a_link_is_refused(finished: Path, tmp_path: Path, name: str, capsys) -> None:
    out = copy_of(finished, tmp_path)
    elsewhere = tmp_path / "elsewhere"
    shutil.move(out / name, elsewhere)
    (out / name).symlink_to(elsewhere)
    before = elsewhere.read_bytes()
    for extra in (("--force",), ("--resume",)):
        assert run(write_case(tmp_path), out, *extra) == 2
        one_line(capsys, name, "symbolic link")
    assert elsewhere.read_bytes() == before


@pytest.mark.parametrize(
    "name, kind", [(HISTORY, "directory"), (CHECKPOINT, "fifo"), (SUMMARY, "directory"), (FRAMES_DIR, "file")]
)
def test_a_run_name_of_another_kind_is_refused_before_anything_is_deleted(
    finished: Path, tmp_path: Path, name: str, kind: str, capsys
) -> None:
    """A directory where history.csv goes (or a file where frames/ goes): one line, nothing deleted."""
    out = copy_of(finished, tmp_path)
    path = out / name
    shutil.rmtree(path) if path.is_dir() else path.unlink()
    if kind == "directory":
        path.mkdir()
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        path.write_text("mine\n")
    before = tree(out)
    for extra in (("--force",), ("--resume",)):
        assert run(write_case(tmp_path), out, *extra) == 2
        one_line(capsys, name, "move it away")
        assert tree(out) == before


def test_a_user_s_temporary_looking_files_survive(finished: Path, tmp_path: Path, capsys) -> None:
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / ".notes.tmp").write_text("mine\n")
    assert run(write_case(tmp_path), fresh) == 2  # not an empty directory
    one_line(capsys, "not empty")
    out = copy_of(finished, tmp_path)
    for name in (".mine.tmp", ".summary.json.tmp", ".history.csv.abcdefgh.tmp"):
        (out / name).write_text("mine\n")
    (out / FRAMES_DIR / ".frame_00003.x.tmp.vtu").write_text("mine\n")
    assert run(write_case(tmp_path), out, "--force") == 0
    assert run(write_case(tmp_path), out, "--resume") == 0
    for path in (
        fresh / ".notes.tmp",
        out / ".mine.tmp",
        out / ".summary.json.tmp",
        out / ".history.csv.abcdefgh.tmp",
        out / FRAMES_DIR / ".frame_00003.x.tmp.vtu",
    ):
        assert path.read_text() == "mine\n"


def test_force_deletes_only_the_frames_the_run_wrote(finished: Path, tmp_path: Path) -> None:
    """A frame-named file past the run's frames is not the run's: --force and --resume keep it."""
    out = copy_of(finished, tmp_path)
    mine = out / FRAMES_DIR / f"frame_{FRAMES + 5:05d}.vtu"
    mine.write_text("mine\n")
    assert run(write_case(tmp_path), out, "--force") == 0
    assert mine.read_text() == "mine\n"
    (out / SUMMARY).unlink()  # as if killed at the very end
    assert run(write_case(tmp_path), out, "--resume") == 0
    assert mine.read_text() == "mine\n"
    assert sorted(os.listdir(out / FRAMES_DIR)) == [f"frame_{k:05d}.vtu" for k in range(FRAMES)] + [mine.name]


def test_force_does_not_write_over_a_frame_the_run_did_not_write(finished: Path, tmp_path: Path, capsys) -> None:
    """A longer run would write over a user's frame-named file: refused before anything is deleted."""
    out = copy_of(finished, tmp_path)
    mine = out / FRAMES_DIR / f"frame_{FRAMES + 4:05d}.vtu"
    mine.write_text("mine\n")
    before = tree(out)
    assert run(write_case(tmp_path), out, "--force", "--set", "output.every=0.001") == 2
    one_line(capsys, f"{FRAMES_DIR}/{mine.name}", "not written by the run")
    assert tree(out) == before


# --- resume checks the store against the checkpoint, and rebuilds the exports from it ------------
def same_summary(out: Path, finished: Path) -> None:
    ours, theirs = (json.loads((d / SUMMARY).read_text()) for d in (out, finished))
    for data in (ours, theirs):
        data["run"].pop("wall_time_s")
        data.pop("case_file")
    assert ours == theirs


def test_a_partial_directory_of_a_finished_run_is_rebuilt(finished: Path, tmp_path: Path, capsys) -> None:
    """Frames deleted, history.csv cut and no summary: the resume writes them again from fields.nc,
    byte for byte, and says what it rebuilt; the summary is the run's own."""
    out = copy_of(finished, tmp_path, "partial")
    for k in range(5, FRAMES):
        (out / FRAMES_DIR / f"frame_{k:05d}.vtu").unlink()
    rows = history_rows(out)
    (out / HISTORY).write_text("\n".join(",".join(r) for r in rows[:6]) + "\n")
    (out / SUMMARY).unlink()
    capsys.readouterr()
    assert run(write_case(tmp_path), out, "--resume") == 0
    one_line(capsys, "already finished", f"rebuilt from {FIELDS_NC}", HISTORY, f"{FRAMES - 5} frames")
    assert {k: v for k, v in tree(out).items() if k != SUMMARY} == {
        k: v for k, v in tree(finished).items() if k != SUMMARY
    }
    same_summary(out, finished)


@pytest.mark.parametrize(
    "what", ["last row", "appended row", "edited row 1", "edited header", "last frame", "torn frame", "pvd", "pvd+"]
)
def test_exports_that_differ_from_the_store_are_rebuilt(finished: Path, tmp_path: Path, what: str, capsys) -> None:
    """An export edited, cut, swapped or extended: the resume names it and writes it again from the
    store; every file is then the finished run's (the summary untouched)."""
    out = copy_of(finished, tmp_path)
    rows = history_rows(out)
    last = f"{FRAMES_DIR}/frame_{FRAMES - 1:05d}.vtu"
    if what == "last row":
        rows[-1][-1] = str(int(rows[-1][-1]) + 1)
    elif what == "appended row":
        rows.append([str(FRAMES), *rows[-1][1:]])
    elif what == "edited row 1":
        stress = rows[0].index("stress")
        rows[1][stress] = repr(float(rows[1][stress]) + 0.125)
    elif what == "edited header":
        rows[0][-1] = rows[0][-1] + " "
    elif what == "last frame":
        shutil.copy(out / FRAMES_DIR / "frame_00000.vtu", out / last)
    elif what == "torn frame":
        (out / last).write_bytes((out / last).read_bytes()[:-100])
    else:
        text = (out / PVD).read_text()
        if what == "pvd":
            text = text.replace('file="frames/frame_00003.vtu"', 'file="frames/frame_00004.vtu"')
        else:
            text += "<!-- mine -->\n"
        (out / PVD).write_text(text)
    if what.endswith(("row", "row 1", "header")):
        (out / HISTORY).write_text("\n".join(",".join(r) for r in rows) + "\n")
    needle = HISTORY if "row" in what or "header" in what else (PVD if "pvd" in what else "1 frame")
    capsys.readouterr()
    assert run(write_case(tmp_path), out, "--resume") == 0
    one_line(capsys, "already finished", "rebuilt", needle)
    assert tree(out) == tree(finished)


def test_a_store_unlike_the_checkpoint_is_refused_and_nothing_written(finished: Path, tmp_path: Path, capsys) -> None:
    """fields.nc is the run: a counted record edited (or the file cut) is a refused resume (one
    line naming it, exit 2), and no file is written, the exports included."""
    for damage in ("edit", "cut", "missing"):
        out = copy_of(finished, tmp_path, damage)
        data = (out / FIELDS_NC).read_bytes()
        if damage == "edit":
            (out / FIELDS_NC).write_bytes(data[:-40] + bytes([data[-40] ^ 1]) + data[-39:])
        elif damage == "cut":
            (out / FIELDS_NC).write_bytes(data[: len(data) // 2])
        else:
            (out / FIELDS_NC).unlink()
        (out / HISTORY).unlink()  # an export that would be rebuilt: it is not
        before = tree(out)
        capsys.readouterr()
        assert run(write_case(tmp_path), out, "--resume") == 2
        one_line(capsys, FIELDS_NC, "cannot resume", "--force")
        assert tree(out) == before


def test_a_resume_of_a_whole_directory_still_says_finished(finished: Path, tmp_path: Path, capsys) -> None:
    out = copy_of(finished, tmp_path)
    before = tree(out)
    assert run(write_case(tmp_path), out, "--resume") == 0
    one_line(capsys, "already finished", "nothing to do")
    assert tree(out) == before


def _edit_checkpoint(out: Path, **changes) -> None:
    with np.load(out / CHECKPOINT) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    (out / CHECKPOINT).write_bytes(buffer.getvalue())


@pytest.mark.parametrize("change", ["shape", "negative dt", "dtype"])
def test_every_checkpoint_array_is_validated(tmp_path: Path, change: str, capsys) -> None:
    case = write_case(tmp_path, BDF2)
    out = tmp_path / "run"
    assert run(case, out) == 0  # (its last checkpoint carries the stepper's history)
    with np.load(out / CHECKPOINT) as data:
        u_prev, dt_prev = data["history_u_prev"], data["history_dt_prev"]
    edit = {
        "shape": {"history_u_prev": u_prev[:-3]},
        "negative dt": {"history_dt_prev": -dt_prev},
        "dtype": {"history_u_prev": u_prev.astype(np.int64)},
    }[change]
    _edit_checkpoint(out, **edit)
    capsys.readouterr()
    assert main(["run", str(case), "--out", str(out), "--quiet", "--resume"]) == 2
    one_line(capsys, CHECKPOINT, "stepper history")


# --- hand-edited manifests, odd --out paths ----------------------------------------------------
#: File-system calls a --force run may make before it counts as walking a manifest's frame count.
FS_BUDGET = 200_000


def _count_fs_calls(monkeypatch) -> dict[str, int]:
    """Count ``os.stat``, ``os.lstat``, ``os.unlink`` and ``os.listdir``; past :data:`FS_BUDGET`
    calls each raises (a walk over a bogus frame count fails the test instead of hanging it)."""
    calls = {"n": 0}

    def counting(real):
        def counted(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] > FS_BUDGET:
                raise AssertionError("--force walks the manifest's frame count")
            return real(*args, **kwargs)

        return counted

    for name in ("stat", "lstat", "unlink", "listdir"):
        monkeypatch.setattr(os, name, counting(getattr(os, name)))
    return calls


def test_a_huge_frame_count_in_the_manifest_does_not_hang_force(finished: Path, tmp_path: Path, monkeypatch) -> None:
    """--force looks at the frames on disk, not at every index below the manifest's count: a
    count of 1e11 costs the file-system calls that the true count costs (counted, not timed)."""
    honest, out = copy_of(finished, tmp_path, "honest"), copy_of(finished, tmp_path)
    manifest = json.loads((out / MANIFEST).read_text())
    (out / MANIFEST).write_text(json.dumps({**manifest, "frames": 100000000000}))
    case = write_case(tmp_path)
    with monkeypatch.context() as patch:
        calls = _count_fs_calls(patch)
        assert run(case, honest, "--force") == 0
        base = calls["n"]
        assert run(case, out, "--force") == 0
        bogus = calls["n"] - base
    assert bogus <= 2 * base + 100, (bogus, base)
    assert len(os.listdir(out / FRAMES_DIR)) == FRAMES


def test_a_corrupt_manifest_is_called_corrupt(finished: Path, tmp_path: Path, capsys) -> None:
    out = copy_of(finished, tmp_path)
    (out / MANIFEST).write_text('{"written_by": "shearband", "fi')
    before = tree(out)
    assert run(write_case(tmp_path), out, "--force") == 2
    err = one_line(capsys, MANIFEST, "corrupt")
    assert "no " + MANIFEST not in err
    assert tree(out) == before


@pytest.mark.system
def test_a_dangling_link_out_is_one_clear_line(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.symlink_to(tmp_path / "nowhere")
    result = cli("run", write_case(tmp_path), "--out", out)
    assert result.returncode == 2 and result.stderr.count("\n") == 1
    assert "symbolic link" in result.stderr and "File exists" not in result.stderr
    assert not (tmp_path / "nowhere").exists()


@pytest.mark.system
def test_an_over_long_path_component_is_exit_2_before_anything_runs(tmp_path: Path) -> None:
    out = tmp_path / ("x" * 300) / "run"
    result = cli("run", write_case(tmp_path), "--out", out)
    assert result.returncode == 2 and result.stderr.count("\n") == 1 and "--out" in result.stderr
    assert sorted(os.listdir(tmp_path)) == ["case.toml"]


def test_a_full_disk_while_writing_a_frame_names_the_frame(tmp_path: Path, monkeypatch, capsys) -> None:
    real = vtk.meshio.write
    calls = []

    def full(path, *args, **kwargs):
        calls.append(path)
        if len(calls) == 4:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # (a write error names no file)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(vtk.meshio, "write", full)
    out = tmp_path / "run"
    assert run(write_case(tmp_path), out) == 4
    one_line(capsys, str(out / FRAMES_DIR / "frame_00003.vtu"), "No space left on device")
    monkeypatch.undo()
    assert run(write_case(tmp_path), out, "--resume") == 0


# --- a stop always writes summary.json -------------------------------------------------------------
def test_a_numerical_failure_in_the_observables_still_writes_the_summary(tmp_path: Path, monkeypatch, capsys) -> None:
    real = simulation.frame_observables
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) > 4:
            raise FloatingPointError("invalid value encountered in scalar divide")
        return real(*args, **kwargs)

    monkeypatch.setattr(simulation, "frame_observables", failing)
    out = tmp_path / "run"
    assert run(write_case(tmp_path), out) == 3
    one_line(capsys, "numerical failure")
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "stopped" and summary["reason"] == "numerical failure"
    assert summary["run"]["frames"] >= 1 and summary["final"]["time"] > 0


# --- a current directory that was deleted -------------------------------------------------------
@pytest.fixture
def in_a_deleted_directory(tmp_path: Path, monkeypatch) -> Path:
    """The process's current directory, deleted while it is in it (as a shell left in a removed
    directory); the test's own paths are absolute."""
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    return gone


def test_force_from_a_deleted_current_directory_runs(finished: Path, tmp_path: Path, in_a_deleted_directory) -> None:
    """--force of a run directory given by an absolute path: the deleted current directory is
    inside no directory, so nothing forbids the deletion; the run is the uninterrupted one."""
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    case = write_case(tmp_path)
    assert main(["run", str(case), "--out", str(out), "--force", "--quiet"]) == 0
    assert history_rows(out) == history_rows(finished)
    assert main(["run", str(case), "--out", str(out), "--resume", "--quiet"]) == 0


@pytest.mark.parametrize("out", ["run", "../run", "sub/run"])
@pytest.mark.parametrize("extra", [(), ("--force",), ("--resume",)])
def test_a_relative_out_from_a_deleted_current_directory_is_one_line(
    tmp_path: Path, in_a_deleted_directory, capsys, out: str, extra: tuple[str, ...]
) -> None:
    case = write_case(tmp_path)
    capsys.readouterr()
    assert main(["run", str(case), "--out", out, *extra]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "current directory, which no longer exists" in lines[0], lines
    assert "absolute path" in lines[0] and "Traceback" not in lines[0]
