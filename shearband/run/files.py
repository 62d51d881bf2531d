"""Trackers that fill a run directory: fields, history, ``fields.nc``, the kymograph, checkpoints.

Each file is written atomically (history rows and the index's new entries
are appended in place), and in an order that keeps the directory resumable
after a kill at any instant: a checkpoint of the initial state
comes first, and each checkpoint is written after the frames and history rows
it counts (a resume truncates the series to the checkpoint's frame count).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..io.checkpoint import save_checkpoint
from ..io.history import HistoryWriter
from ..io.layout import KYMOGRAPH
from ..io.netcdf import FieldsDataset
from ..io.netcdf_records import Layout, column_kind
from ..io.vtk import FieldWriter
from ..solvers.controller import SolverState
from .context import RunContext, Sample, Signal
from .frames import Frame
from .trackers import Tracker

#: Columns of ``history.csv`` that come before the frame's observables.
HISTORY_LEAD = ["frame", "time", "strain", "stress"]


def history_columns(observables: dict[str, float]) -> list[str]:
    """The columns of ``history.csv`` for frames with these observables."""
    return HISTORY_LEAD + list(observables)


def frame_row(frame: Any) -> dict[str, Any]:
    """A frame's per-frame scalars by column (a ``history.csv`` row, a ``fields.nc`` record)."""
    return {
        "frame": frame.index,
        "time": frame.time,
        "strain": frame.strain,
        "stress": frame.stress,
        **frame.observables,
    }


def dataset_layout(case: Any, y_faces: np.ndarray, template: Any, n_frames: int) -> Layout:
    """What ``fields.nc`` holds for a run of ``case`` whose frames look like ``template``
    (frame 0): its fields, its columns with their types, the case as global attributes."""
    raw = case.raw
    attributes = {
        "title": "shearband run: compactivity chi(y, t) and plastic rate q(y, t) across a sheared layer",
        "source": f"shearband {__version__}",
        "units_note": "lengths in grain diameters a, times in tau = a sqrt(rho_G / p), stresses over "
        "the wall pressure p, rates in 1/tau (docs/model.md, Units and scalings)",
        "case": json.dumps(raw, sort_keys=True, separators=(",", ":"), allow_nan=False),
        "case_fingerprint": case.fingerprint(),
        "material": str(raw.get("material", {}).get("preset", "")),
        "tapping": str(raw.get("tapping", {}).get("preset", "")),
        "q_b": float(case.loading.q),
        "loading_mode": str(raw.get("loading", {}).get("mode", "")),
        "final_strain": float(raw.get("loading", {}).get("strain", math.nan)),
        "layer_width": float(case.layer.width),
        "cells": int(case.layer.cells),
        "initial_chi": float(raw.get("initial", {}).get("chi", math.nan)),
        "frames_planned": int(n_frames),
    }
    columns = {name: column_kind(name, value) for name, value in frame_row(template).items()}
    return Layout(np.asarray(y_faces, dtype=np.float64), tuple(template.fields), columns, attributes)


class FieldsTracker(Tracker):
    """Every frame's cell fields into ``frames/*.vtu``, listed in ``fields.pvd``.

    A checkpoint records the size and CRC-32 of the last frame file
    (``fields.last_frame``), which a resume checks the file against.
    """

    name = "fields"

    def __init__(self, writer: FieldWriter):
        self.writer = writer

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        self.writer.write_frame(
            frame.index, frame.time, frame.strain, frame.stress, frame.fields, scalars=frame.observables
        )
        return None

    def state_arrays(self):
        return {"last_frame": np.array(self.writer.last_digest, dtype=np.int64)}


class HistoryTracker(Tracker):
    """One row of ``history.csv`` per frame.

    A checkpoint records the last row's values (``history.last_row``) and the
    file's running digest (``history.digest``: rows, size, CRC-32), which a
    resume checks the file against.
    """

    name = "history"

    def __init__(self, writer: HistoryWriter):
        self.writer = writer

    def state_arrays(self):
        return {"last_row": self.writer.last_values(), "digest": self.writer.digest()}

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        self.writer.append(frame_row(frame))
        return None


class DatasetTracker(Tracker):
    """One record of ``fields.nc`` per frame (its columns and fields).

    A checkpoint records the file's digest (``netcdf.digest``: records,
    where they begin, their size, CRC-32), which a resume checks the file
    against before cutting it to the checkpoint's frames.
    """

    name = "netcdf"

    def __init__(self, writer: FieldsDataset):
        self.writer = writer

    def state_arrays(self):
        return {"digest": self.writer.digest()}

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        self.writer.append(frame_row(frame), frame.fields)
        return None


class KymographTracker(Tracker):
    """``kymograph.vtr`` when the run ends, however it ended
    (:func:`shearband.io.kymograph.write_kymograph`), from the frames this process made
    (kept in memory, the kymograph's fields only) and the earlier ones read from their files.

    A failure to write it does not stop or fail the run: it is kept in :attr:`warning`
    (one line), which the run reports.
    """

    name = ""  # nothing to checkpoint: the frames on disk are the kymograph's source

    def __init__(self, out: Path, y_centres: np.ndarray):
        self.out = out
        self.y_centres = np.asarray(y_centres, dtype=np.float64)
        self.known: dict[int, tuple[float, float, dict[str, np.ndarray]]] = {}
        self.warning: str | None = None
        self.names: tuple[str, ...] | None = None

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        if self.names is None:
            self.names = _kymograph_fields()
        kept = {
            k: np.array(v, dtype=np.float64) for k, v in frame.fields.items() if self.names is None or k in self.names
        }
        self.known[frame.index] = (float(frame.strain), float(frame.time), kept)
        return None

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        self.warning = write_kymograph_warning(self.out, self.known, self.y_centres)


def _kymograph_fields() -> tuple[str, ...] | None:
    try:
        from ..io.kymograph import KYMOGRAPH_FIELDS
    except ImportError:
        return None
    return tuple(KYMOGRAPH_FIELDS)


def write_kymograph_warning(
    out: Path, known: dict[int, tuple[float, float, dict[str, np.ndarray]]], y_centres: np.ndarray | None
) -> str | None:
    """Write ``out/kymograph.vtr``; None, or a one-line warning saying why it is not written."""
    try:
        from ..io.kymograph import write_kymograph

        write_kymograph(out, known, y_centres)
    except Exception as exc:  # noqa: BLE001 - the run's data are kept whatever the kymograph does
        detail = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        text = " ".join(f"{type(exc).__name__}: {detail}".split())
        return f"warning: {out / KYMOGRAPH} not written ({text})"
    return None


class Clock:
    """Wall time of a run, across resumes."""

    def __init__(self, before: float = 0.0):
        self.before = before
        self.started = time.perf_counter()

    def __call__(self) -> float:
        return self.before + time.perf_counter() - self.started


#: What a checkpoint holds besides the trackers' state: the solver state and the model's evaluations.
Point = tuple[SolverState, dict[str, int]]


class CheckpointTracker(Tracker):
    """``checkpoint.npz`` on its schedules, and the last good state at the end.

    Schedules: at the first and last frame, on crossing a multiple of
    ``checkpoint_every`` of strain, and every ``checkpoint_wall`` seconds
    (between frames too when the integrator restarts exactly anywhere).  At
    the end of the run the last accepted state is kept (the last frame's state
    when that one is not a valid restart point or its frame was bad).
    ``trackers`` are the other trackers whose ``state_arrays`` the checkpoint
    carries: taken when a checkpoint is written (and at each frame, for the
    end of a run that keeps the last frame's state), never on every step.
    """

    def __init__(
        self,
        out: Path,
        fingerprint: str,
        clock: Clock,
        n_frames: int,
        evaluations: Callable[[], dict[str, int]],
        trackers: list[Tracker],
    ):
        self.out = out
        self.fingerprint = fingerprint
        self.clock = clock
        self.n_frames = n_frames
        self.evaluations = evaluations
        self.trackers = trackers
        self.last_wall = time.perf_counter()

    def start(self, context: RunContext, sample: Sample, first: int) -> Signal:
        self.strains = context.strains
        self.exact = context.exact_restart_anywhere
        self.last = context.last
        self.every = context.case.output.checkpoint_every
        self.wall_every = context.case.output.checkpoint_wall
        self.accepted: Point = (sample.state.copy(), self.evaluations())
        self.at_frame = (*self.accepted, self._tracker_arrays())
        return None

    def _tracker_arrays(self) -> dict[str, Any]:
        return {f"{t.name}.{k}": v for t in self.trackers if t.name for k, v in t.state_arrays().items()}

    def save(self, point: Point, arrays: dict[str, Any] | None = None) -> None:
        """Write ``point`` with the trackers' ``arrays`` (default: their state now)."""
        state, evaluations = point
        arrays = self._tracker_arrays() if arrays is None else arrays
        save_checkpoint(self.out, state, self.n_frames, self.fingerprint, self.clock(), evaluations, arrays)
        self.last_wall = time.perf_counter()

    def _wall_due(self) -> bool:
        return time.perf_counter() - self.last_wall >= self.wall_every

    def step(self, sample: Sample) -> Signal:
        self.accepted = (sample.state.copy(), self.evaluations())
        if self.exact and self._wall_due():
            self.save(self.accepted)
        return None

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        self.n_frames = frame.index + 1
        self.accepted = (sample.state.copy(), self.evaluations())
        self.at_frame = (*self.accepted, self._tracker_arrays())
        if self._due(frame.index):
            self.save(self.accepted, self.at_frame[2])
        return None

    def _due(self, index: int) -> bool:
        if index in (0, self.last):
            return True
        slot = lambda e: math.floor(e / self.every * (1.0 + 1e-9))  # noqa: E731
        return slot(self.strains[index]) > slot(self.strains[index - 1]) or self._wall_due()

    def kept_state(self, bad_frame: bool = False) -> SolverState:
        """The state the run keeps: the last accepted one, or the last frame's."""
        return self.accepted[0] if self.exact and not bad_frame else self.at_frame[0]

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        if self.exact and not status.get("bad_frame"):
            self.save(self.accepted)
        else:
            state, evaluations, arrays = self.at_frame
            self.save((state, evaluations), arrays)
