"""Checkpoints: everything needed to continue a run exactly, in one file.

``checkpoint.npz`` holds the solver state (time, unknowns, next step size,
the stepper's history arrays, counters), the number of frames already
written, the model's evaluation counters, the wall time spent so far and the
case fingerprint, so that a resume with a changed case is refused.  Floats
are stored as float64, so a resumed run continues bit for bit.  The file is
written atomically: a kill leaves the previous checkpoint.
"""
from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..solvers.controller import SolverState
from .atomic import atomic_write_bytes

FILENAME = "checkpoint.npz"
VERSION = 1


@dataclass
class Checkpoint:
    """The contents of ``checkpoint.npz``."""

    state: SolverState
    n_frames: int
    fingerprint: str
    wall_time: float
    evaluations: dict[str, int] = field(default_factory=dict)
    #: state of the run's trackers (``name.key`` -> number or array)
    trackers: dict[str, Any] = field(default_factory=dict)


def save_checkpoint(out_dir: Path, state: SolverState, n_frames: int, fingerprint: str,
                    wall_time: float, evaluations: dict[str, int] | None = None,
                    trackers: dict[str, Any] | None = None) -> None:
    """Write ``out_dir/checkpoint.npz`` atomically.

    ``evaluations`` are counters of the model (``rate_evaluations``, ...)
    restored on resume so that the run statistics add up; ``trackers`` the
    numeric state of the run's trackers.
    """
    evaluations = dict(evaluations or {})
    arrays: dict[str, Any] = {
        "version": np.int64(VERSION),
        "t": np.float64(state.t),
        "u": np.asarray(state.u, dtype=np.float64),
        "dt": np.float64(state.dt),
        "counters": np.array([state.steps, state.rejected, state.newton_iterations, n_frames],
                             dtype=np.int64),
        "wall_time": np.float64(wall_time),
        "fingerprint": np.array(fingerprint),
        "evaluation_names": np.array(list(evaluations), dtype=str),
        "evaluation_counts": np.array(list(evaluations.values()), dtype=np.int64),
    }
    for prefix, entries in (("history_", state.history), ("tracker_", trackers or {})):
        for key, value in entries.items():
            value = np.asarray(value)
            if value.dtype.kind not in "biuf":
                raise TypeError(f"{prefix[:-1]} entry {key!r} is not numeric ({value.dtype})")
            arrays[f"{prefix}{key}"] = value
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(out_dir / FILENAME, buffer.getvalue())


def read_checkpoint(out_dir: Path) -> Checkpoint:
    """Read ``out_dir/checkpoint.npz``; ``ValueError`` if it is not a valid checkpoint."""
    path = Path(out_dir) / FILENAME
    try:
        with np.load(path, allow_pickle=False) as data:
            history: dict[str, Any] = {}
            trackers: dict[str, Any] = {}
            for key in data.files:
                for prefix, entries in (("history_", history), ("tracker_", trackers)):
                    if key.startswith(prefix):
                        value = data[key]
                        entries[key[len(prefix):]] = float(value) if value.ndim == 0 else value.copy()
            steps, rejected, newton, n_frames = (int(x) for x in data["counters"])
            state = SolverState(t=float(data["t"]), u=data["u"].copy(), dt=float(data["dt"]),
                                history=history, steps=steps, rejected=rejected, newton_iterations=newton)
            evaluations: dict[str, int] = {}
            if "evaluation_names" in data.files:
                evaluations = {str(k): int(v) for k, v in
                               zip(data["evaluation_names"], data["evaluation_counts"], strict=True)}
            return Checkpoint(state, n_frames, str(data["fingerprint"]), float(data["wall_time"]),
                              evaluations, trackers)
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path} is not a readable checkpoint ({type(exc).__name__}: {exc})") from None
