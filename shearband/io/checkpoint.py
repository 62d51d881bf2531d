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

from ..solvers.state import History, SolverState
from .atomic import atomic_write_bytes, read_own_bytes
from .layout import CHECKPOINT

VERSION = 1
#: Stepper history arrays shaped like the state (rates, the previous state).
_STATE_SHAPED = ("F", "u_prev")
#: Stepper history arrays of a fixed shape.
_FIXED_SHAPES = {"sweep_rate": (3,)}
#: Stepper history scalars that must be positive (step sizes, an error ratio, the regrowth cap).
_POSITIVE = ("dt_prev", "accepted_dt", "accepted_error", "regrowth_cap", "regrowth_release")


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


def save_checkpoint(
    out_dir: Path,
    state: SolverState,
    n_frames: int,
    fingerprint: str,
    wall_time: float,
    evaluations: dict[str, int] | None = None,
    trackers: dict[str, Any] | None = None,
) -> None:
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
        "counters": np.array([state.steps, state.rejected, state.newton_iterations, n_frames], dtype=np.int64),
        "wall_time": np.float64(wall_time),
        "fingerprint": np.array(fingerprint),
        "evaluation_names": np.array(list(evaluations), dtype=str),
        "evaluation_counts": np.array(list(evaluations.values()), dtype=np.int64),
    }
    for prefix, entries in (("history_", state.history.entries()), ("tracker_", trackers or {})):
        for key, value in entries.items():
            value = np.asarray(value)
            if value.dtype.kind not in "biuf":
                raise TypeError(f"{prefix[:-1]} entry {key!r} is not numeric ({value.dtype})")
            arrays[f"{prefix}{key}"] = value
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    atomic_write_bytes(out_dir / CHECKPOINT, buffer.getvalue(), follow=False)


def read_checkpoint(out_dir: Path) -> Checkpoint:
    """Read ``out_dir/checkpoint.npz``; ``ValueError`` if it is not a valid checkpoint.

    Valid: a finite state with chi > 0, a finite time t >= 0, a positive
    finite step size, non-negative counters, a stepper history of finite
    floats in the shapes the steppers keep (positive previous step sizes).
    :func:`check_fits` checks it against the run's frame times.  The file is
    read without following a link.
    """
    path = Path(out_dir) / CHECKPOINT
    try:
        with np.load(io.BytesIO(read_own_bytes(path)), allow_pickle=False) as data:
            history: dict[str, Any] = {}
            trackers: dict[str, Any] = {}
            for key in data.files:
                for prefix, entries in (("history_", history), ("tracker_", trackers)):
                    if key.startswith(prefix):
                        value = data[key]
                        if value.dtype.kind not in "biuf":
                            what = "stepper history" if prefix == "history_" else "tracker"
                            raise ValueError(f"{what} entry {key[len(prefix) :]!r} is not numeric ({value.dtype})")
                        entries[key[len(prefix) :]] = float(value) if value.ndim == 0 else value.copy()
            steps, rejected, newton, n_frames = (int(x) for x in data["counters"])
            state = SolverState(
                t=float(data["t"]),
                u=data["u"].copy(),
                dt=float(data["dt"]),
                history=History.from_entries(history),
                steps=steps,
                rejected=rejected,
                newton_iterations=newton,
            )
            evaluations: dict[str, int] = {}
            if "evaluation_names" in data.files:
                evaluations = {
                    str(k): int(v) for k, v in zip(data["evaluation_names"], data["evaluation_counts"], strict=True)
                }
            checkpoint = Checkpoint(
                state, n_frames, str(data["fingerprint"]), float(data["wall_time"]), evaluations, trackers
            )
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
    if min(st.steps, st.rejected, st.newton_iterations, ck.n_frames) < 0 or any(v < 0 for v in ck.evaluations.values()):
        return "a counter is negative"
    if not (math.isfinite(ck.wall_time) and ck.wall_time >= 0.0):
        return f"wall time {ck.wall_time!r} is not a finite time >= 0"
    for key, value in st.history.entries().items():  # (tracker entries may hold NaN: "not yet seen")
        problem = _history_problem(key, np.asarray(value), st.u.shape)
        if problem:
            return f"stepper history entry {key!r} {problem}"
    for key, value in ck.trackers.items():
        if np.asarray(value).dtype.kind not in "biuf":
            return f"tracker entry {key!r} is not numeric"
    return None


def _history_problem(key: str, value: np.ndarray, state_shape: tuple[int, ...]) -> str | None:
    """What is wrong with one stepper history entry (None: nothing)."""
    if value.dtype.kind != "f":
        return f"has dtype {value.dtype}, not float"
    shape = state_shape if key in _STATE_SHAPED else _FIXED_SHAPES.get(key)
    if shape is not None and value.shape != shape:
        return f"has shape {value.shape}, expected {shape}"
    if value.ndim > 1:
        return f"has shape {value.shape}"
    if not _finite(value):
        return "holds NaN or infinite values"
    if key in _POSITIVE and not (value.ndim == 0 and float(value) > 0.0):
        return f"is {value.tolist()!r}, not a positive number"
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
        raise ValueError(
            f"its time t = {t:.6g} is before frame {n - 1} (t = {times[n - 1]:.6g}) that it counts as written"
        )
    if n < len(times) and t > times[n] + slack:
        raise ValueError(f"its time t = {t:.6g} is past frame {n} (t = {times[n]:.6g}) that it counts as not written")
