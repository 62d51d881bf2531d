"""A sweep directory: its manifest and lock, files it did not write, links, and the result object."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from sweep_helpers import BASE, point_dir, table
from sweep_helpers import write as write_case

from shearband.cli import main
from shearband.errors import InputError
from shearband.io.layout import LOCK, SUMMARY, SWEEP_MANIFEST, SWEEP_POINTS, SWEEP_TABLE
from shearband.run.lock import RunLock
from shearband.sweep.execute import run_sweep_file
from shearband.sweep.result import SweepResult


def write(tmp_path: Path, axis: str = '"loading.q" = [1e-3, 2e-3]', name: str = "sweep.toml") -> Path:
    return write_case(tmp_path, BASE + "[sweep]\n" + axis + "\n", name)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_users_sweep_files_are_not_replaced(tmp_path: Path, capsys) -> None:
    """A directory holding a user's sweep.csv and points.json: refused, with --force too (no manifest)."""
    out = tmp_path / "h8"
    out.mkdir()
    (out / SWEEP_TABLE).write_text("mine\n")
    (out / SWEEP_POINTS).write_text('{"mine": true}\n')
    path = write(tmp_path)
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert "not empty" in one_error_line(capsys)
    assert main(["sweep", str(path), "--out", str(out), "--force"]) == 2
    assert SWEEP_MANIFEST in one_error_line(capsys)
    assert (out / SWEEP_TABLE).read_text() == "mine\n"
    assert (out / SWEEP_POINTS).read_text() == '{"mine": true}\n'
    assert sorted(p.name for p in out.iterdir()) == [SWEEP_POINTS, SWEEP_TABLE]


def test_another_sweeps_directory_needs_force(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path)), "--out", str(out)]) == 0
    manifest = json.loads((out / SWEEP_MANIFEST).read_text())
    assert manifest["written_by"] == "shearband" and SWEEP_TABLE in manifest["files"]
    assert not (out / LOCK).exists()  # released at the end
    before = (out / SWEEP_POINTS).read_bytes()
    other = write(tmp_path, '"initial.chi" = [0.1, 0.2]', "other.toml")
    assert main(["sweep", str(other), "--out", str(out)]) == 2
    assert "--force" in one_error_line(capsys)
    assert (out / SWEEP_POINTS).read_bytes() == before
    (out / "notes.txt").write_text("kept")
    assert main(["sweep", str(other), "--out", str(out), "--force"]) == 0
    assert [p["label"] for p in json.loads((out / SWEEP_POINTS).read_text())["points"]] == [
        "initial.chi=0.1",
        "initial.chi=0.2",
    ]
    assert (out / "notes.txt").read_text() == "kept"


@pytest.mark.parametrize("name", [SWEEP_TABLE, SWEEP_POINTS, SWEEP_MANIFEST, LOCK])
def test_no_link_is_followed(tmp_path: Path, capsys, name: str) -> None:
    out = tmp_path / "out"
    path = write(tmp_path)
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    precious = tmp_path / "precious"
    precious.write_text("precious\n")
    (out / name).unlink(missing_ok=True)
    (out / name).symlink_to(os.path.relpath(precious, out))
    for mode in ("--resume", "--force"):
        assert main(["sweep", str(path), "--out", str(out), mode]) == 2
        assert "symbolic link" in one_error_line(capsys)
    assert precious.read_text() == "precious\n"


def test_a_point_directory_that_is_a_link_is_refused(tmp_path: Path, capsys) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    path = write(tmp_path)
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    point = point_dir(out, "loading.q=0.001")
    for entry in sorted(point.rglob("*"), reverse=True):
        entry.rmdir() if entry.is_dir() else entry.unlink()
    point.rmdir()
    point.symlink_to(elsewhere)
    for mode in ("--resume", "--force"):
        assert main(["sweep", str(path), "--out", str(out), mode]) == 2
        assert "symbolic link" in one_error_line(capsys)
    assert list(elsewhere.iterdir()) == []


@pytest.mark.parametrize("content", ["{not json", '{"written_by": "someone"}', "[]"])
def test_a_corrupt_manifest_is_named_not_taken_for_missing(tmp_path: Path, capsys, content: str) -> None:
    out = tmp_path / "out"
    path = write(tmp_path)
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    (out / SWEEP_MANIFEST).write_text(content)
    before = (out / SWEEP_TABLE).read_bytes()
    for mode in ("--resume", "--force"):
        assert main(["sweep", str(path), "--out", str(out), mode]) == 2
        assert "not a sweep's manifest" in one_error_line(capsys)
    assert (out / SWEEP_TABLE).read_bytes() == before


def test_a_dangling_link_or_an_overlong_name_is_bad_input(tmp_path: Path, capsys) -> None:
    """Both used to be exit 4 ("File exists", "File name too long") after the points were planned."""
    dangling = tmp_path / "dangling"
    dangling.symlink_to("nowhere")
    assert main(["sweep", str(write(tmp_path)), "--out", str(dangling)]) == 2
    assert "does not exist" in one_error_line(capsys)
    assert main(["sweep", str(write(tmp_path)), "--out", str(tmp_path / ("x" * 300))]) == 2
    assert "longer than" in one_error_line(capsys)


def test_a_second_sweep_is_refused_at_once(tmp_path: Path, capsys) -> None:
    """While one process holds the sweep's lock, another sweep on it is one line, exit 2, and
    changes nothing (it used to run the points too and mark the other's as failed)."""
    out = tmp_path / "out"
    path = write(tmp_path)
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    (point_dir(out, "loading.q=0.001") / SUMMARY).unlink()  # a point left to do
    before = (out / SWEEP_TABLE).read_bytes()
    with RunLock(out):
        assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 2
        assert "another shearband process" in one_error_line(capsys)
    assert (out / SWEEP_TABLE).read_bytes() == before
    assert not (point_dir(out, "loading.q=0.001") / SUMMARY).exists()


def test_run_sweep_returns_a_result_and_prints_nothing(tmp_path: Path, capsys) -> None:
    """A point stopped by numerics.max_wall is resumable and 'stopped'; the CLI names it so."""
    path = write(tmp_path, '"numerics.max_wall" = [1e-9, 1000.0]')
    out = tmp_path / "out"
    result = run_sweep_file(path, out)
    assert capsys.readouterr() == ("", "")
    assert isinstance(result, SweepResult) and result.exit_code == 3 and result.signal is None
    assert result.table == out / SWEEP_TABLE and result.done == 2
    stopped, finished = result.points
    assert (stopped.status, stopped.resumable, stopped.code) == ("stopped", True, 3)
    assert "wall" in stopped.reason and stopped.directory == point_dir(out, "numerics.max_wall=1e-09")
    assert (finished.status, finished.reason, finished.code) == ("finished", "", 0)
    assert [r["status"] for r in table(out)] == ["stopped", "finished"]
    assert main(["sweep", str(path), "--out", str(out), "--force"]) == 3
    line = one_error_line(capsys)
    assert line.startswith("shearband: error: sweep point numerics.max_wall=1e-09 stopped (resumable): ")
    assert "failed" not in line


def test_bad_arguments_raise_input_errors(tmp_path: Path) -> None:
    path = write(tmp_path)
    with pytest.raises(InputError, match="--workers"):
        run_sweep_file(path, tmp_path / "out", workers=0)
    with pytest.raises(InputError, match="exclude each other"):
        run_sweep_file(path, tmp_path / "out", force=True, resume=True)
    assert not (tmp_path / "out").exists()
