"""Checkpoints are validated on load: a bad one is one line naming the file, exit 2, nothing touched."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, tree, write_case

from shearband.cli import main
from shearband.io.checkpoint import read_checkpoint, save_checkpoint
from shearband.run.frames import frame_strains

FRAMES = len(frame_strains(0.02, 0.002))
#: Stop after a few frames (a wall-time limit of a nanosecond stops at the first check).
PARTIAL = SMALL.replace("[output]", "[numerics]\nmax_wall = 1e-9\n\n[output]")


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> tuple[Path, Path]:
    """A run stopped by its wall-time limit after its first step: (case, run directory)."""
    base = tmp_path_factory.mktemp("ck")
    case = write_case(base, PARTIAL)
    out = base / "run"
    assert main(["run", str(case), "--out", str(out), "--quiet"]) == 3
    return case, out


def _spoiled(src: Path, dst: Path, **changes) -> Path:
    import shutil

    shutil.copytree(src, dst)
    ck = read_checkpoint(dst)
    state_changes = {k: v for k, v in changes.items() if k in ("t", "u", "dt", "steps")}
    n_frames = changes.get("n_frames", ck.n_frames)
    save_checkpoint(
        dst, replace(ck.state, **state_changes), n_frames, ck.fingerprint, ck.wall_time, ck.evaluations, ck.trackers
    )
    return dst


def _nan_u(u: np.ndarray) -> np.ndarray:
    u = u.copy()
    u[3] = np.nan
    return u


def _bad(name):
    return {
        "nan_state": lambda ck: {"u": _nan_u(ck.state.u)},
        "chi_zero": lambda ck: {"u": np.concatenate([np.zeros(ck.state.u.size - 1), ck.state.u[-1:]])},
        "dt_zero": lambda ck: {"dt": 0.0},
        "dt_inf": lambda ck: {"dt": np.inf},
        "t_huge": lambda ck: {"t": 1e9},
        "t_negative": lambda ck: {"t": -1.0},
        "frames_ahead": lambda ck: {"n_frames": FRAMES - 1},
        "frames_too_many": lambda ck: {"n_frames": FRAMES + 5},
        "negative_counter": lambda ck: {"steps": -4},
    }[name]


@pytest.mark.parametrize(
    "name",
    [
        "nan_state",
        "chi_zero",
        "dt_zero",
        "dt_inf",
        "t_huge",
        "t_negative",
        "frames_ahead",
        "frames_too_many",
        "negative_counter",
    ],
)
def test_a_bad_checkpoint_is_refused_on_resume(stopped, tmp_path: Path, capsys, name: str) -> None:
    case, out = stopped
    changes = _bad(name)(read_checkpoint(out))
    bad = _spoiled(out, tmp_path / "bad", **changes)
    before = tree(bad)
    capsys.readouterr()
    code = main(["run", str(case), "--out", str(bad), "--resume", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "checkpoint.npz" in err and "Traceback" not in err
    assert tree(bad) == before


def test_the_untouched_checkpoint_resumes(stopped, tmp_path: Path) -> None:
    case, out = stopped
    good = _spoiled(out, tmp_path / "good")
    assert main(["run", str(case), "--out", str(good), "--resume", "--quiet", "--max-wall", "1e6"]) == 0
    assert read_checkpoint(good).n_frames == FRAMES
