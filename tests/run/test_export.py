"""``output.vtk = false`` (the store and history.csv only) and :func:`export_run`, which writes a
run's exports again from its ``fields.nc``."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, tree, write_case

from shearband.case.validation import load_case
from shearband.cli import main
from shearband.errors import InputError, OutputFailed
from shearband.io import atomic
from shearband.io.checkpoint import read_checkpoint
from shearband.io.layout import FIELDS_NC, FRAMES_DIR, HISTORY, KYMOGRAPH, MANIFEST, PVD
from shearband.io.netcdf import read_fields
from shearband.run.export import export_run
from shearband.run.lock import RunLock

NO_VTK = SMALL + "vtk = false\n"
VTK_FILES = {PVD, KYMOGRAPH, FRAMES_DIR}


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def run(case: Path, out: Path, *extra: str) -> int:
    return main(["run", str(case), "--out", str(out), "--quiet", *extra])


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    """The run of SMALL, and of SMALL with ``output.vtk = false``."""
    base = tmp_path_factory.mktemp("runs")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        assert run(write_case(base), base / "vtk") == 0
        assert run(write_case(base, NO_VTK, "novtk.toml"), base / "novtk") == 0
    return base / "vtk", base / "novtk"


def copy(source: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(source, out, symlinks=True)
    return out


def test_the_key_is_a_boolean_and_off_leaves_the_case_as_it_was(tmp_path: Path) -> None:
    assert load_case(write_case(tmp_path)).output.vtk is True
    off = load_case(write_case(tmp_path, NO_VTK, "off.toml"))
    assert off.output.vtk is False and off.raw["output"]["vtk"] is False
    on = load_case(write_case(tmp_path, SMALL + "vtk = true\n", "on.toml"))
    assert "vtk" not in on.raw["output"] and on.fingerprint() == load_case(write_case(tmp_path)).fingerprint()
    with pytest.raises(InputError, match=r"output\.vtk: must be true or false"):
        load_case(write_case(tmp_path, SMALL + 'vtk = "no"\n', "bad.toml"))


def test_without_vtk_a_run_writes_its_store_and_history_only(runs) -> None:
    vtk, novtk = runs
    assert set(os.listdir(vtk)) - set(os.listdir(novtk)) == VTK_FILES
    assert not VTK_FILES & set(os.listdir(novtk))
    assert (novtk / HISTORY).read_bytes() == (vtk / HISTORY).read_bytes()
    ours, theirs = read_fields(novtk / FIELDS_NC), read_fields(vtk / FIELDS_NC)
    assert ours.keys() == theirs.keys()
    for name, values in theirs.items():
        np.testing.assert_array_equal(ours[name], values, err_msg=name)


def test_without_vtk_a_stopped_run_resumes_to_the_same_files(runs, tmp_path: Path) -> None:
    _, novtk = runs
    case, out = write_case(tmp_path, NO_VTK), tmp_path / "out"
    assert run(case, out, "--max-wall", "1e-9") == 3
    assert read_checkpoint(out).n_frames < 11
    assert run(case, out, "--resume") == 0
    assert (out / FIELDS_NC).read_bytes() == (novtk / FIELDS_NC).read_bytes()
    assert (out / HISTORY).read_bytes() == (novtk / HISTORY).read_bytes()
    assert not VTK_FILES & set(os.listdir(out))


def test_export_writes_the_vtk_files_a_vtk_run_writes(runs, tmp_path: Path) -> None:
    """export_run of a run without VTK files: the frames, fields.pvd and kymograph.vtr, byte for
    byte those of the same run with them; --force then deletes them with the run."""
    vtk, novtk = runs
    out = copy(novtk, tmp_path)
    written = export_run(out, csv=False)
    assert {p.relative_to(out).as_posix() for p in written} == {
        PVD,
        KYMOGRAPH,
        *(f"{FRAMES_DIR}/frame_{k:05d}.vtu" for k in range(11)),
    }
    expected = {k: v for k, v in tree(vtk).items() if k.startswith(FRAMES_DIR) or k in (PVD, KYMOGRAPH)}
    assert {k: v for k, v in tree(out).items() if k in expected} == expected
    assert run(write_case(tmp_path, NO_VTK), out, "--force") == 0
    assert not VTK_FILES & set(os.listdir(out))


def test_export_of_the_history_rebuilds_it_and_is_idempotent(runs, tmp_path: Path) -> None:
    vtk, _ = runs
    out = copy(vtk, tmp_path)
    (out / HISTORY).write_text("frame\n")
    (out / FRAMES_DIR / "frame_00004.vtu").unlink()
    assert export_run(out, vtk=False) == [out / HISTORY]
    assert (out / HISTORY).read_bytes() == (vtk / HISTORY).read_bytes()
    export_run(out)
    assert tree(out) == tree(vtk)


def test_export_keeps_what_is_not_the_run_s(runs, tmp_path: Path) -> None:
    """A user's file in frames/ and a frame-named file past the run's frames are left alone."""
    vtk, _ = runs
    out = copy(vtk, tmp_path)
    mine, past = out / FRAMES_DIR / "notes.txt", out / FRAMES_DIR / "frame_00099.vtu"
    mine.write_text("mine\n")
    past.write_text("not the run's\n")
    export_run(out)
    assert mine.read_text() == "mine\n" and past.read_text() == "not the run's\n"


def one_line(exc: pytest.ExceptionInfo, *needles: str) -> None:
    text = str(exc.value)
    assert "\n" not in text, text
    for needle in needles:
        assert needle in text, text


def test_what_is_not_a_run_directory_is_refused_and_left_alone(runs, tmp_path: Path) -> None:
    vtk, _ = runs
    with pytest.raises(InputError) as err:
        export_run(tmp_path / "nowhere")
    one_line(err, "nowhere")
    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / FIELDS_NC).write_bytes((vtk / FIELDS_NC).read_bytes())
    with pytest.raises(InputError) as err:
        export_run(plain)
    one_line(err, MANIFEST)
    assert os.listdir(plain) == [FIELDS_NC]
    out = copy(vtk, tmp_path)
    (out / FIELDS_NC).unlink()
    before = tree(out)
    with pytest.raises(InputError) as err:
        export_run(out)
    one_line(err, FIELDS_NC, "cannot export")
    (out / FIELDS_NC).write_bytes(b"CDF\x02 not really")
    with pytest.raises(InputError) as err:
        export_run(out)
    one_line(err, FIELDS_NC)
    (out / FIELDS_NC).unlink()
    assert tree(out) == before


def test_links_and_a_live_writer_are_refused(runs, tmp_path: Path) -> None:
    vtk, _ = runs
    out = copy(vtk, tmp_path)
    (out / HISTORY).unlink()
    (tmp_path / "elsewhere.csv").write_text("precious\n")
    (out / HISTORY).symlink_to(tmp_path / "elsewhere.csv")
    with pytest.raises(InputError) as err:
        export_run(out)
    one_line(err, HISTORY, "symbolic link")
    assert (tmp_path / "elsewhere.csv").read_text() == "precious\n"
    (out / HISTORY).unlink()
    with RunLock(out), pytest.raises(InputError) as err:
        export_run(out)
    one_line(err, "another shearband process")
    assert not (out / HISTORY).exists()


def test_a_failed_write_is_an_output_failure_naming_the_file(runs, tmp_path: Path, monkeypatch) -> None:
    vtk, _ = runs
    out = copy(vtk, tmp_path)

    def full(tmp, data, target):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic, "write_and_replace", full)
    with pytest.raises(OutputFailed) as err:
        export_run(out, vtk=False)
    one_line(err, str(out / HISTORY), "No space left on device")
    assert (out / HISTORY).read_bytes() == (vtk / HISTORY).read_bytes()


def test_the_export_command_writes_what_its_flags_name(runs, tmp_path: Path, capsys) -> None:
    """``shearband export DIR --vtk`` writes the VTK files of a run without them (exit 0, one line),
    ``--csv`` only history.csv, and no flag both."""
    _, novtk = runs
    out = copy(novtk, tmp_path)
    (out / HISTORY).unlink()
    assert main(["export", str(out), "--vtk"]) == 0
    assert (out / PVD).is_file() and (out / KYMOGRAPH).is_file() and not (out / HISTORY).exists()
    assert capsys.readouterr().out.strip().endswith("from fields.nc")
    assert main(["export", str(out), "--csv"]) == 0
    assert (out / HISTORY).is_file()
    both = copy(novtk, tmp_path / "both")
    (both / HISTORY).unlink()
    assert main(["export", str(both)]) == 0
    assert (both / PVD).is_file() and (both / HISTORY).is_file()


def test_the_export_command_refuses_what_is_not_a_run_in_one_line(tmp_path: Path, capsys) -> None:
    (tmp_path / "notes").mkdir()
    assert main(["export", str(tmp_path / "notes")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("shearband: error:") and "notes" in err[0]
