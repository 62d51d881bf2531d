"""Checkpoints: everything needed to continue a run exactly, in one file.

``checkpoint.npz`` holds the solver state (time, unknowns, next step size,
the stepper's history arrays, counters), the number of frames already
written, and the case fingerprint, so that a resume with a changed case is
refused.  It is written atomically: a kill leaves the previous checkpoint.
"""
from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np

from .controller import SolverState
from .output import atomic_write_bytes

FILENAME = "checkpoint.npz"


def save_checkpoint(out_dir: Path, state: SolverState, n_frames: int, fingerprint: str,
                    wall_time: float) -> None:
    arrays: dict[str, Any] = {
        "t": np.float64(state.t),
        "u": state.u,
        "dt": np.float64(state.dt),
        "counters": np.array([state.steps, state.rejected, state.newton_iterations, n_frames], dtype=np.int64),
        "wall_time": np.float64(wall_time),
        "fingerprint": np.array(fingerprint),
    }
    for key, value in state.history.items():
        arrays[f"history_{key}"] = np.asarray(value)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(out_dir / FILENAME, buffer.getvalue())


def load_checkpoint(out_dir: Path) -> tuple[SolverState, int, str, float]:
    """The state, frames written, case fingerprint and wall time spent so far."""
    with np.load(out_dir / FILENAME, allow_pickle=False) as data:
        history: dict[str, Any] = {}
        for key in data.files:
            if key.startswith("history_"):
                value = data[key]
                history[key[len("history_"):]] = float(value) if value.ndim == 0 else value.copy()
        steps, rejected, newton, n_frames = (int(x) for x in data["counters"])
        state = SolverState(t=float(data["t"]), u=data["u"].copy(), dt=float(data["dt"]),
                            history=history, steps=steps, rejected=rejected, newton_iterations=newton)
        return state, n_frames, str(data["fingerprint"]), float(data["wall_time"])
