"""Damage in a run directory: a byte changed in any record of fields.nc is refused on resume
(the checkpoint's digest), a damaged export of any frame is rebuilt from the store, and no
path through the library exits the process (meshio's reader would, on a damaged VTU file)."""

from __future__ import annotations

import ast
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from run_helpers import reference_run, tree, write_case
from run_helpers import run_quiet as run

import shearband
from shearband.case.validation import load_case
from shearband.io.checkpoint import read_checkpoint
from shearband.io.layout import FIELDS_NC, HISTORY, KYMOGRAPH, PVD, frame_path
from shearband.run import trackers
from shearband.run.directory import run_case


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return reference_run(tmp_path_factory.mktemp("ref"))


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> Path:
    """SMALL interrupted (as by SIGTERM) after frame 6: 7 frames, a checkpoint, a kymograph."""
    base = tmp_path_factory.mktemp("stopped")
    out = base / "run"
    with pytest.MonkeyPatch.context() as patch:
        original = trackers.InterruptFlag.frame

        def on_frame(self, fr, sample):
            if fr.index == 6:
                raise trackers.Interrupted(signal.SIGTERM)
            return original(self, fr, sample)

        patch.setattr(trackers.InterruptFlag, "frame", on_frame)
        assert run(write_case(base), out) == 128 + signal.SIGTERM
    assert read_checkpoint(out).n_frames == 7 and (out / KYMOGRAPH).exists()
    return out


def damage(path: Path, how: str, elsewhere: Path) -> None:
    """Damage ``path``: one byte flipped in the middle, cut in half, its middle made garbage
    (the file's end intact), or replaced by a link to a copy of it (in ``elsewhere``)."""
    data = bytearray(path.read_bytes())
    middle = len(data) // 2
    if how == "flip":
        data[middle] ^= 0x01
    elif how == "truncate":
        data = data[:middle]
    elif how == "garbage":
        data[middle : middle + 64] = b"<<not xml>>" * 5 + b"<<<<<<<<<"
    elif how == "link":
        copy = elsewhere / f"copy-of-{path.name}"
        copy.write_bytes(bytes(data))
        path.unlink()
        path.symlink_to(copy)
        return
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("how", ["flip", "truncate", "garbage", "link"])
def test_a_damaged_middle_frame_and_kymograph_are_rebuilt_on_resume(
    tmp_path: Path, reference: Path, stopped: Path, how: str
) -> None:
    """Frame 2 of 7 (not the last) and the kymograph damaged: the resume, through the library's
    run_case, neither exits the process nor keeps the damage; every frame and the kymograph
    are the uninterrupted run's, byte for byte (a link replaced, its target left alone)."""
    out = tmp_path / "run"
    shutil.copytree(stopped, out, symlinks=True)
    damage(frame_path(out, 2), how, tmp_path)
    damage(out / KYMOGRAPH, "garbage", tmp_path)
    try:
        outcome = run_case(load_case(write_case(tmp_path)), out, resume=True)
    except SystemExit as exc:  # pragma: no cover - what the test is for
        pytest.fail(f"a library path exited the process ({exc!r})")
    assert outcome.status == "finished" and outcome.exit_code == 0
    assert not frame_path(out, 2).is_symlink()
    assert tree(out / "frames") == tree(reference / "frames")
    for name in (KYMOGRAPH, HISTORY, PVD, FIELDS_NC):
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    if how == "link":
        assert any("frames/frame_00002.vtu was a link (not followed" in w for w in outcome.warnings), outcome.warnings
        assert (tmp_path / "copy-of-frame_00002.vtu").read_bytes() == frame_path(stopped, 2).read_bytes()


@pytest.mark.parametrize("name", ["frames/frame_00004.vtu", HISTORY, PVD, KYMOGRAPH])
def test_a_byte_flipped_in_any_export_of_a_finished_run_is_rebuilt(
    tmp_path: Path, reference: Path, capsys, name: str
) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    damage(out / name, "flip", tmp_path)
    capsys.readouterr()
    assert run(write_case(tmp_path), out, "--resume") == 0
    err = capsys.readouterr().err
    shown = "1 frame" if name.startswith("frames/") else name
    assert f"rebuilt from {FIELDS_NC}: {shown}" in err, err
    assert tree(out) == tree(reference)


@pytest.mark.parametrize("record", [0, 3, 6])
def test_a_byte_changed_in_any_record_of_fields_nc_is_refused(
    tmp_path: Path, stopped: Path, capsys, record: int
) -> None:
    """One byte of record ``record`` (of the 7 the checkpoint counts) changed: the resume is
    refused in one line naming fields.nc, exit 2, nothing written."""
    out = tmp_path / "run"
    shutil.copytree(stopped, out)
    begin, size = (int(x) for x in read_checkpoint(out).trackers["netcdf.digest"][1:3])
    path = out / FIELDS_NC
    data = bytearray(path.read_bytes())
    data[begin + record * size + size // 2] ^= 0x10
    path.write_bytes(bytes(data))
    before = tree(out)
    capsys.readouterr()
    assert run(write_case(tmp_path), out, "--resume") == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and FIELDS_NC in lines[0] and "not the ones the run wrote" in lines[0], lines
    assert tree(out) == before


def test_a_damaged_frame_read_through_the_library_is_a_value_error(tmp_path: Path, reference: Path) -> None:
    """The readers of frame files (io's read_frame, the Python API's Run.field) say what is wrong
    with a damaged frame as a ValueError naming it; none exits the process."""
    from shearband import api
    from shearband.io.kymograph import read_frame

    out = tmp_path / "run"
    shutil.copytree(reference, out)
    case = write_case(tmp_path)
    whole = api.run_case(case, out, resume=True).field("chi")
    assert whole.shape == (11, 40) and np.all(whole > 0.0)
    damage(frame_path(out, 3), "truncate", tmp_path)
    for read in (lambda: read_frame(frame_path(out, 3)), lambda: api.Run(**_run_fields(api, case, out)).field("chi")):
        try:
            with pytest.raises(ValueError, match="frame_00003.vtu"):
                read()
        except SystemExit as exc:  # pragma: no cover - what the test is for
            pytest.fail(f"a library path exited the process ({exc!r})")
    frame_path(out, 5).unlink()
    with pytest.raises(ValueError, match="frame_00005.vtu is missing"):
        read_frame(frame_path(out, 5))


def _run_fields(api, case: Path, out: Path) -> dict:
    """The fields of an :class:`api.Run` of the run directory ``out`` (as run_case makes it)."""
    from shearband.io.history import read_history
    from shearband.model.grid import Grid

    loaded = load_case(case)
    y = Grid(loaded.layer.width, loaded.layer.cells).centres
    return {
        "case": loaded,
        "status": "finished",
        "history": read_history(out / HISTORY),
        "band": None,
        "y": y,
        "reason": None,
        "out_dir": out,
    }


def test_no_library_code_exits_the_process() -> None:
    """No module of shearband but the command line's calls ``sys.exit``, ``exit`` or raises
    ``SystemExit``, none calls ``meshio.read`` (which exits on a damaged file), and only a
    sweep's worker process (sweep/point.py: a worker whose sweep is gone) calls ``os._exit``."""
    package = Path(shearband.__file__).parent
    allowed = {package / "__main__.py", package / "cli" / "__init__.py"}
    workers = {package / "sweep" / "point.py"}
    found = []
    for path in sorted(package.rglob("*.py")):
        tree_ = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree_):
            name = None
            if isinstance(node, ast.Call):
                f = node.func
                if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                    name = f"{f.value.id}.{f.attr}"
                elif isinstance(f, ast.Name):
                    name = f.id
            elif isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                name = "raise SystemExit" if isinstance(exc, ast.Name) and exc.id == "SystemExit" else None
            exits = name in ("sys.exit", "exit", "quit", "raise SystemExit") and path not in allowed
            if name == "meshio.read" or exits or (name == "os._exit" and path not in workers):
                found.append(f"{path.relative_to(package)}:{node.lineno} {name}")
    assert found == []


def test_a_resume_an_unexpected_error_ends_leaves_a_summary_of_how_far_it_got(
    tmp_path: Path, reference: Path, stopped: Path, monkeypatch
) -> None:
    """A programming error (here a tracker raising at frame 9) ends a resume that has integrated
    frames 7 and 8: the error propagates, and summary.json says so (stopped, internal error) with
    the frames stored and this process's wall time, not the interrupted run's summary; a
    resume then finishes as the uninterrupted run."""
    import json

    from shearband.run.band import BandTracker

    out = tmp_path / "run"
    shutil.copytree(stopped, out)
    before = json.loads((out / "summary.json").read_text())
    wall = read_checkpoint(out).wall_time
    original = BandTracker.frame

    def failing(self, frame, sample):
        if frame.index == 9:
            raise RuntimeError("a bug in a tracker")
        return original(self, frame, sample)

    case = write_case(tmp_path)
    with monkeypatch.context() as patch:
        patch.setattr(BandTracker, "frame", failing)
        with pytest.raises(RuntimeError, match="a bug in a tracker"):
            run_case(load_case(case), out, resume=True)
    summary = json.loads((out / "summary.json").read_text())
    assert before["status"] == "interrupted" and before["run"]["frames"] == 7
    assert summary["status"] == "stopped" and summary["reason"] == "internal error"
    assert "RuntimeError: a bug in a tracker" in summary["detail"] and summary["resumable"]
    assert summary["run"]["frames"] == 9 == len(read_fields_frames(out))  # (frame 9 not stored)
    assert summary["run"]["wall_time_s"] > wall
    assert run(case, out, "--resume") == 0
    assert tree(out / "frames") == tree(reference / "frames")
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()


def read_fields_frames(out: Path) -> list[int]:
    from shearband.io.netcdf import read_fields

    return [int(k) for k in read_fields(out / FIELDS_NC)["frame"]]
