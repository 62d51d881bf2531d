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
import math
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
    """Read ``out_dir/checkpoint.npz``; ``ValueError`` if it is not a valid checkpoint.

    Valid: a finite state with chi > 0, a finite time t >= 0, a positive
    finite step size, non-negative counters, a finite stepper history.  :func:`check_fits` checks it against the run's frame times.
    """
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
            checkpoint = Checkpoint(state, n_frames, str(data["fingerprint"]), float(data["wall_time"]),
                                    evaluations, trackers)
    except (OSError, KeyError, ValueError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path} is not a readable checkpoint ({type(exc).__name__}: {exc})") from None
    problem = _intrinsic_problem(checkpoint)
    if problem:
        raise ValueError(f"{path} is not a valid checkpoint: {problem}")
    return checkpoint


def _finite(value: Any) -> bool:
    array = np.asarray(value)
    return array.dtype.kind in "biu" or bool(np.all(np.isfinite(array)))


def _intrinsic_problem(ck: Checkpoint) -> str | None:
    """What is wrong with a checkpoint on its own (None: nothing)."""
    st = ck.state
    if st.u.ndim != 1 or st.u.size < 2:
        return f"the state has shape {st.u.shape}"
    if not np.all(np.isfinite(st.u)):
        return "the state holds NaN or infinite values"
    if not np.all(st.u[:-1] > 0.0):
        return "the state has chi <= 0"
    if not (math.isfinite(st.t) and st.t >= 0.0):
        return f"time t = {st.t!r} is not a finite t >= 0"
    if not (math.isfinite(st.dt) and st.dt > 0.0):
        return f"step size dt = {st.dt!r} is not positive and finite"
    if min(st.steps, st.rejected, st.newton_iterations, ck.n_frames) < 0 or any(
            v < 0 for v in ck.evaluations.values()):
        return "a counter is negative"
    if not (math.isfinite(ck.wall_time) and ck.wall_time >= 0.0):
        return f"wall time {ck.wall_time!r} is not a finite time >= 0"
    for key, value in st.history.items():  # (tracker entries may hold NaN: "not yet seen")
        if not _finite(value):
            return f"entry {key!r} holds NaN or infinite values"
    return None


def check_fits(ck: Checkpoint, times: list[float]) -> None:
    """Raise ``ValueError`` unless ``ck`` is a state of a run with frame times ``times``.

    ``0 <= t <= times[-1]``; ``n_frames`` frames made means
    ``times[n_frames - 1] <= t <= times[n_frames]``.
    """
    t, n = ck.state.t, ck.n_frames
    slack = 1e-12 * max(1.0, abs(times[-1]))
    if not 0 <= n <= len(times):
        raise ValueError(f"it counts {n} frames; the run has {len(times)}")
    if t > times[-1] + slack:
        raise ValueError(f"its time t = {t:.6g} is past the run's final time {times[-1]:.6g}")
    if n > 0 and t < times[n - 1] - slack:
        raise ValueError(f"its time t = {t:.6g} is before frame {n - 1} (t = {times[n - 1]:.6g}) "
                         f"that it counts as written")
    if n < len(times) and t > times[n] + slack:
        raise ValueError(f"its time t = {t:.6g} is past frame {n} (t = {times[n]:.6g}) "
                         f"that it counts as not written")
