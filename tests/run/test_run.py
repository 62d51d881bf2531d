"""Tests of ``shearband run`` and ``shearband check``: the files a run writes,
refusing to overwrite, and bad input (one line on stderr, exit code 2, no
traceback, no output directory)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import meshio
import numpy as np
import pytest
from run_helpers import SMALL, cli, history_rows, pvd_entries, tree, write_case

from shearband.case.validation import load_case
from shearband.cli import main
from shearband.io.checkpoint import read_checkpoint
from shearband.run.frames import frame_strains

#: The columns of history.csv, as docs/model.md "Band observables" names them.
COLUMNS = [
    "frame",
    "time",
    "strain",
    "stress",
    "band",
    "band_width",
    "participation_width",
    "band_contrast",
    "band_flow_fraction",
    "band_rate",
    "band_center",
    "band_chi",
    "band_v",
    "mean_chi",
    "band_extent",
    "band_count",
    "dilation",
    "hom_chi_qband",
    "hom_s_qband",
    "hom_v_qband",
    "steps",
]

CASE = SMALL
#: Columns that may be empty (no band, no theory at the band's rate, nothing flowing at frame 0):
#: NaN when read.
MAY_BE_EMPTY = {
    "participation_width",
    "band_contrast",
    "band_width",
    "band_flow_fraction",
    "band_rate",
    "band_center",
    "band_chi",
    "band_v",
    "band_extent",
    "hom_chi_qband",
    "hom_s_qband",
    "hom_v_qband",
}


def cell(column: str, text: str) -> float:
    """A history.csv cell as a number: ``band`` is true/false, an empty cell (allowed only in
    :data:`MAY_BE_EMPTY`) NaN."""
    if column == "band":
        assert text in ("true", "false"), text
        return 1.0 if text == "true" else 0.0
    if text == "":
        assert column in MAY_BE_EMPTY, column
        return float("nan")
    return float(text)


N_FRAMES = len(frame_strains(0.02, 0.002))  # 11


def pvd_files(out: Path) -> list[str]:
    return [name for _, name in pvd_entries(out)]


def assert_one_line_error(stderr: str, *words: str) -> None:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    for word in words:
        assert word in lines[0], (word, stderr)


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    """In-process runs skip fsync (durability, not atomicity): it dominates their time."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> tuple[Path, Path]:
    """A case file and the directory of its finished run (in-process CLI)."""
    base = tmp_path_factory.mktemp("finished")
    case = write_case(base)
    out = base / "out"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    return case, out


# --- what a run writes ---------------------------------------------------------------
def test_run_writes_the_expected_files(finished) -> None:
    _, out = finished
    assert sorted(os.listdir(out)) == [
        ".shearband-run.json",
        "checkpoint.npz",
        "fields.nc",
        "fields.pvd",
        "frames",
        "history.csv",
        "kymograph.vtr",
        "summary.json",
    ]
    names = [f"frame_{k:05d}.vtu" for k in range(N_FRAMES)]
    assert sorted(os.listdir(out / "frames")) == names
    assert pvd_files(out) == [f"frames/{n}" for n in names]


def test_history_has_one_row_per_frame(finished) -> None:
    _, out = finished
    rows = history_rows(out)
    assert rows[0] == COLUMNS
    body = rows[1:]
    assert len(body) == N_FRAMES
    assert [int(r[0]) for r in body] == list(range(N_FRAMES))
    strains = [float(r[2]) for r in body]
    np.testing.assert_allclose(strains, frame_strains(0.02, 0.002), rtol=1e-12, atol=1e-15)
    assert float(body[0][1]) == 0.0 and int(body[0][-1]) == 0
    steps = [int(r[-1]) for r in body]
    assert steps == sorted(steps) and steps[-1] > 0
    assert (out / "history.csv").read_text().endswith("\n")
    values = np.array([[cell(c, v) for c, v in zip(COLUMNS, r)] for r in body])
    missing = [c for k, c in enumerate(COLUMNS) if np.isnan(values[:, k]).any()]
    assert set(missing) <= MAY_BE_EMPTY
    assert values[0, COLUMNS.index("band")] == 0.0 and values[-1, COLUMNS.index("band")] == 1.0


def test_frames_hold_the_fields_of_the_history(finished) -> None:
    _, out = finished
    rows = history_rows(out)[1:]
    last = meshio.read(out / "frames" / f"frame_{N_FRAMES - 1:05d}.vtu")
    chi = last.cell_data["chi"][0]
    assert chi.shape == (40,)
    assert float(last.field_data["strain"][0]) == float(rows[-1][2])
    assert float(last.field_data["stress"][0]) == float(rows[-1][3])
    assert abs(float(np.mean(chi)) - float(rows[-1][COLUMNS.index("mean_chi")])) < 1e-12


def test_summary_says_finished_with_case_observables_and_statistics(finished) -> None:
    case_path, out = finished
    summary = json.loads((out / "summary.json").read_text())
    case = load_case(case_path)
    assert summary["status"] == "finished"
    assert summary["case"] == json.loads(json.dumps(case.raw))
    assert summary["fingerprint"] == case.fingerprint()
    last = dict(zip(COLUMNS, history_rows(out)[-1]))
    final = summary["final"]
    for key in ("time", "strain", "stress", *COLUMNS[4:-1]):
        expected = cell(key, last[key])
        if np.isnan(expected):
            assert final[key] is None or np.isnan(final[key]), key
        else:
            assert float(final[key]) == pytest.approx(expected, rel=1e-12, abs=1e-15), key
    run = summary["run"]
    assert run["frames"] == N_FRAMES
    assert run["steps"] == int(last["steps"]) > 0
    assert run["rejected_steps"] >= 0 and run["newton_iterations"] >= run["steps"]
    assert run["rate_evaluations"] > 0 and run["wall_time_s"] > 0.0
    checkpoint = read_checkpoint(out)
    assert checkpoint.n_frames == N_FRAMES
    assert checkpoint.state.t == final["time"]
    assert checkpoint.state.steps == run["steps"]


def test_resuming_a_finished_run_says_so_and_changes_nothing(finished, capsys) -> None:
    case, out = finished
    before = tree(out)
    capsys.readouterr()
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    assert "already finished" in capsys.readouterr().err
    assert tree(out) == before


def test_finished_run_without_summary_gets_one_on_resume(tmp_path: Path, capsys) -> None:
    """A kill between the final checkpoint and the summary: --resume writes the summary."""
    case = write_case(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    expected = json.loads((out / "summary.json").read_text())
    kymograph = (out / "kymograph.vtr").read_bytes()
    (out / "summary.json").unlink()
    (out / "kymograph.vtr").unlink()
    assert main(["run", str(case), "--out", str(out), "--resume"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished"
    assert summary["final"] == expected["final"]
    assert (out / "kymograph.vtr").read_bytes() == kymograph  # the frames' values, read back exactly


def test_a_kymograph_that_cannot_be_written_is_a_warning_not_a_lost_run(tmp_path: Path, monkeypatch, capsys) -> None:
    from shearband.io import kymograph

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(kymograph, "write_kymograph", broken)
    case = write_case(tmp_path)
    out = tmp_path / "out"
    capsys.readouterr()
    assert main(["run", str(case), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "kymograph.vtr" in lines[0], captured.err
    assert "No space left on device" in lines[0] and "finished" in captured.out
    assert json.loads((out / "summary.json").read_text())["status"] == "finished"
    assert not (out / "kymograph.vtr").exists() and (out / "fields.nc").is_file()


@pytest.mark.system
def test_no_progress_bar_but_one_final_line_when_not_a_tty(tmp_path: Path) -> None:
    case, out = write_case(tmp_path), tmp_path / "out"
    result = cli("run", case, "--out", out, "--set", "output.every=0.01")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    assert result.stdout.count("\n") == 1 and result.stdout.startswith(f"shearband: {out}: finished, 3 frames")
    assert "band" in result.stdout and "\r" not in result.stdout
    quiet = cli("run", case, "--out", out, "--set", "output.every=0.01", "--force", "--quiet")
    assert quiet.returncode == 0 and quiet.stderr == "" and quiet.stdout == ""


# --- existing directories ------------------------------------------------------------
@pytest.mark.system
def test_existing_directory_is_refused_and_untouched(finished) -> None:
    case, out = finished
    before = tree(out)
    result = cli("run", case, "--out", out)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, str(out), "--force")
    assert tree(out) == before


def test_force_replaces_a_previous_run(tmp_path: Path) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--quiet", "--set", "output.every=0.001"]) == 0
    assert len(os.listdir(out / "frames")) == 21
    assert main(["run", str(case), "--out", str(out), "--quiet", "--force"]) == 0
    assert len(os.listdir(out / "frames")) == N_FRAMES
    assert len(history_rows(out)) == N_FRAMES + 1
    assert json.loads((out / "summary.json").read_text())["case"]["output"]["every"] == 0.002


def test_force_does_not_delete_a_directory_that_is_no_run(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "precious"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    assert main(["run", str(case), "--out", str(out), "--force"]) == 2
    assert_one_line_error(capsys.readouterr().err, str(out))
    assert os.listdir(out) == ["thesis.tex"]


def test_empty_existing_directory_is_used(tmp_path: Path) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "empty"
    out.mkdir()
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 0
    assert (out / "summary.json").is_file()


def test_output_path_that_is_a_file_is_refused(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["run", str(case), "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert_one_line_error(err, str(target))
    assert target.read_text() == "x"


# --- check and bad input -------------------------------------------------------------
def test_check_accepts_a_good_case(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    assert main(["check", str(case)]) == 0
    assert "ok" in capsys.readouterr().out


def test_check_refuses_a_bad_case(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path, CASE.replace("cells = 40", "cells = 2"))
    assert main(["check", str(case)]) == 2
    assert_one_line_error(capsys.readouterr().err, str(case), "layer.cells")


@pytest.mark.system
def test_bad_case_in_a_fresh_process_is_one_line_exit_2_no_directory(tmp_path: Path) -> None:
    case = write_case(tmp_path, CASE.replace("cells = 40", "cels = 40"))
    out = tmp_path / "out"
    result = cli("run", case, "--out", out)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, str(case), "layer.cels")
    assert not out.exists()


BAD_CASES = {
    "unknown_key": (CASE.replace("cells = 40", "cels = 40"), "layer.cels"),
    "wrong_type": (CASE.replace("q = 1e-3", 'q = "fast"'), "loading.q"),
    "out_of_range": (CASE.replace("chi = 0.1", "chi = 1.5"), "initial.chi"),
    "missing_required": (CASE.replace("strain = 0.02", ""), "loading.strain"),
    "bad_stepper": (CASE + '\n[numerics]\nstepper = "rk45"\n', "numerics.stepper"),
}


@pytest.mark.parametrize("name", sorted(BAD_CASES))
def test_bad_case_is_one_line_exit_2_no_directory(tmp_path: Path, name: str, capsys) -> None:
    """In-process: an exception escaping ``main`` (a traceback) would fail the test."""
    text, key = BAD_CASES[name]
    case = write_case(tmp_path, text, name=f"{name}.toml")
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, str(case), key)
    assert not out.exists()


@pytest.mark.system
def test_toml_syntax_error_names_the_file(tmp_path: Path) -> None:
    case = write_case(tmp_path, CASE.replace("q = 1e-3", "q = = 1e-3"))
    out = tmp_path / "out"
    result = cli("run", case, "--out", out)
    assert result.returncode == 2
    assert_one_line_error(result.stderr, str(case))
    assert not out.exists()


def test_missing_case_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    missing = tmp_path / "nope.toml"
    assert main(["run", str(missing), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, str(missing))
    assert not out.exists()


def test_bad_override_names_set_and_key(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(case), "--out", str(out), "--set", "numerics.rtol=-1"]) == 2
    assert_one_line_error(capsys.readouterr().err, "--set", "numerics.rtol")
    assert not out.exists()


def test_bad_input_with_force_keeps_the_old_directory(finished, capsys) -> None:
    case, out = finished
    before = tree(out)
    assert main(["run", str(case), "--out", str(out), "--force", "--set", "layer.cells=1"]) == 2
    assert_one_line_error(capsys.readouterr().err, "layer.cells")
    assert tree(out) == before


def test_output_directory_that_cannot_be_created(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    (tmp_path / "file").write_text("x")
    out = tmp_path / "file" / "out"
    assert main(["run", str(case), "--out", str(out)]) == 2
    assert_one_line_error(capsys.readouterr().err, str(out), "cannot create")


# --- a resume needs only the case file: the --set flags the run was started with are its own ----
FLAGS = ["--set", "layer.cells=16", "--set", "output.every=0.004"]


def test_resume_uses_the_run_s_own_overrides(tmp_path: Path, capsys) -> None:
    case = write_case(tmp_path)
    ref, out = tmp_path / "ref", tmp_path / "out"
    assert main(["run", str(case), "--out", str(ref), "--quiet", *FLAGS]) == 0
    assert main(["run", str(case), "--out", str(out), "--quiet", "--max-wall", "1e-9", *FLAGS]) == 3
    assert read_checkpoint(out).n_frames < 6
    capsys.readouterr()
    assert main(["run", str(case), "--out", str(out), "--resume", "--set", "layer.cells=20"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "case differs" in err[0]
    assert main(["run", str(case), "--out", str(out), "--resume", "--quiet"]) == 0  # no flags
    assert (out / "history.csv").read_bytes() == (ref / "history.csv").read_bytes()
    assert (
        json.loads((out / "summary.json").read_text())["fingerprint"]
        == json.loads((ref / "summary.json").read_text())["fingerprint"]
    )
    (out / "summary.json").unlink()  # as if killed at the very end: the same flag retyped is fine
    assert main(["run", str(case), "--out", str(out), "--resume", "--quiet", "--set", "layer.cells=16"]) == 0
