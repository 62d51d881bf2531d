"""The library's run: ``run_case`` returns a :class:`RunOutcome`, raises the project's errors
and prints nothing (what a caller wants shown goes to the Progress it passes)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, write_case

from shearband.case.validation import load_case
from shearband.errors import InputError
from shearband.io.layout import HISTORY, SUMMARY
from shearband.run.band import band_life_line
from shearband.run.directory import run_case, run_case_file
from shearband.run.frames import frame_strains
from shearband.run.outcome import RunOutcome
from shearband.run.trackers import Progress

FRAMES = len(frame_strains(0.02, 0.002))  # 11


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def test_a_finished_run_returns_its_outcome_and_prints_nothing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    outcome = run_case(load_case(write_case(tmp_path)), out)
    assert capsys.readouterr() == ("", "")
    assert isinstance(outcome, RunOutcome)
    assert (outcome.status, outcome.exit_code, outcome.reason, outcome.message) == ("finished", 0, None, None)
    assert outcome.n_frames == FRAMES and all(p.is_file() for p in outcome.frame_paths)
    history = outcome.history()
    assert history["frame"].tolist() == list(range(FRAMES))
    np.testing.assert_allclose(history["strain"][-1], outcome.strain, rtol=1e-12)
    summary = json.loads((out / SUMMARY).read_text())
    assert outcome.summary() == summary and outcome.band == summary["band"]
    assert outcome.summary_path == out / SUMMARY and outcome.history_path == out / HISTORY
    assert outcome.final_state.t == pytest.approx(0.02 / 1e-3)
    assert band_life_line(outcome.band, outcome.strain)  # what the command line shows on a terminal
    with pytest.raises(AttributeError):
        outcome.status = "stopped"  # type: ignore[misc]

    again = run_case(load_case(write_case(tmp_path)), out, resume=True)
    assert again.nothing_to_do and again.exit_code == 0 and "already finished" in (again.message or "")
    assert capsys.readouterr() == ("", "")


def test_a_stopped_run_is_an_outcome_and_a_bad_directory_an_error(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    stopped = run_case_file(str(write_case(tmp_path)), out, [], max_wall=1e-9)
    assert (stopped.status, stopped.reason, stopped.exit_code, stopped.resumable) == (
        "stopped",
        "wall-time limit",
        3,
        True,
    )
    assert stopped.message is not None and stopped.message.startswith("run stopped: wall-time limit")
    with pytest.raises(InputError, match="not empty"):
        run_case_file(str(write_case(tmp_path)), out, [])
    assert capsys.readouterr() == ("", "")


def test_what_a_run_has_to_say_goes_to_the_progress_it_is_given(tmp_path: Path, capsys) -> None:
    text = SMALL.replace("[output]", "[numerics]\ndt_max = 1e-5\n\n[output]")
    heard: list[str] = []
    outcome = run_case(
        load_case(write_case(tmp_path, text)), tmp_path / "run", max_wall=1e-9, progress=Progress(report=heard.append)
    )
    assert outcome.status == "stopped" and capsys.readouterr() == ("", "")
    assert len(heard) == 1 and heard[0].startswith("warning:") and "steps" in heard[0]
