"""Checkpoints are validated on load: a bad one is one line naming the file, exit 2, nothing touched.

The solver state's typed history (the stepper's and the controller's) goes
through the file entry by entry, bit for bit; an entry of the wrong shape,
sign, dtype or name is refused naming it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, tree, write_case

from shearband.cli import main
from shearband.io.checkpoint import read_checkpoint, save_checkpoint
from shearband.run.frames import frame_strains
from shearband.solvers.state import ControlHistory, History, SolverState, StepperHistory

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


def _full_history_state(cells: int = 5) -> SolverState:
    """A state whose history holds every entry (the stepper's and the controller's), none of them round."""
    rng = np.random.default_rng(7)
    u = np.append(rng.uniform(0.1, 0.2, cells), 0.45)
    stepper = StepperHistory(F=rng.normal(size=cells + 1), u_prev=u * 0.99, dt_prev=0.1 / 3, sweep_rate=rng.random(3))
    control = ControlHistory(accepted_dt=0.2 / 7, accepted_error=0.3, regrowth_cap=0.8 / 9, regrowth_release=1 / 9)
    return SolverState(t=1.0 / 3.0, u=u, dt=0.01 / 7, history=History(stepper, control), steps=12, rejected=3)


def test_the_typed_history_goes_through_the_checkpoint_bit_for_bit(tmp_path: Path) -> None:
    """Every history entry is saved as ``history_<name>`` and read back into the same type, bit for bit."""
    state = _full_history_state()
    save_checkpoint(tmp_path, state, 2, "fingerprint", 0.5)
    with np.load(tmp_path / "checkpoint.npz") as data:
        assert sorted(k for k in data.files if k.startswith("history_")) == sorted(
            f"history_{k}" for k in History.keys()
        )
    back = read_checkpoint(tmp_path).state
    assert isinstance(back.history, History)
    a, b = state.history.entries(), back.history.entries()
    assert list(a) == list(b) == list(History.keys())
    for key in a:
        assert np.array_equal(a[key], b[key]) and np.asarray(a[key]).dtype == np.asarray(b[key]).dtype, key
    assert back.history.stepper.dt_prev == state.history.stepper.dt_prev
    assert (back.t, back.dt, back.steps, back.rejected) == (state.t, state.dt, state.steps, state.rejected)


@pytest.mark.parametrize(
    "entry, value, says",
    [
        ("history_u_prev", np.ones(3), "'u_prev' has shape"),
        ("history_sweep_rate", np.ones(2), "'sweep_rate' has shape"),
        ("history_regrowth_cap", np.float64(-1.0), "'regrowth_cap' is -1.0"),
        ("history_accepted_dt", np.float64(np.nan), "'accepted_dt' holds NaN"),
        ("history_F", np.ones(6, dtype=np.int64), "'F' has dtype int64"),
        ("history_jacobian", np.ones(6), "unknown stepper history entry 'jacobian'"),
    ],
)
def test_a_bad_history_entry_is_refused_naming_it(tmp_path: Path, entry: str, value, says: str) -> None:
    """A history entry of the wrong shape, sign, dtype or name: ``ValueError`` naming the entry and the file."""
    save_checkpoint(tmp_path, _full_history_state(), 2, "fingerprint", 0.5)
    with np.load(tmp_path / "checkpoint.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays[entry] = value
    np.savez(tmp_path / "checkpoint.npz", **arrays)
    with pytest.raises(ValueError) as info:
        read_checkpoint(tmp_path)
    assert "checkpoint.npz" in str(info.value) and "stepper history" in str(info.value) and says in str(info.value)
