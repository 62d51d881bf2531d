"""Trackers that fill a run directory: the store ``fields.nc`` with its exports, and checkpoints.

``fields.nc``, ``checkpoint.npz`` and ``summary.json`` are the run; the
VTU/PVD series, ``history.csv`` and ``kymograph.vtr`` are exports, written
from each record as it is stored (:class:`StoreTracker`) and rebuilt from
the store on a resume (:mod:`shearband.io.record`).  Each file is written
atomically (records, history rows and the index's new entries are appended
in place), and in an order that keeps the directory resumable after a kill
at any instant: a checkpoint of the initial state comes first, and each
checkpoint is written after the records it counts (a resume cuts the store
to the checkpoint's frame count and brings the exports to it).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .._version import __version__
from ..io.checkpoint import save_checkpoint
from ..io.history import HistoryWriter
from ..io.kymograph import KymographWriter
from ..io.layout import HISTORY
from ..io.netcdf import FieldsDataset
from ..io.record import LEAD, Export, Layout, column_kind
from ..io.vtk import FieldWriter
from ..solvers.controller import SolverState
from .context import RunContext, Sample
from .frames import Frame
from .trackers import Entry, Tracker

#: Columns of ``history.csv`` that come before the frame's observables.
HISTORY_LEAD = list(LEAD)


def history_columns(observables: dict[str, float]) -> list[str]:
    """The columns of ``history.csv`` (and of ``fields.nc``) for frames with these observables."""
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


def exports(out: Path, layout: Layout, vtk: bool = True, csv: bool = True, limit: int | None = None) -> list[Export]:
    """The exports of a run directory written from its store: ``history.csv`` (``csv``), the
    VTU/PVD series and ``kymograph.vtr`` (``vtk``; ``limit``: the frames the run writes)."""
    chosen: list[Export] = []
    if csv:
        chosen.append(HistoryWriter.attach(out / HISTORY, [*layout.columns]))
    if vtk:
        chosen += [FieldWriter.attach(out, layout.y_faces, limit), KymographWriter(out)]
    return chosen


class StoreTracker(Tracker):
    """Each frame into the store, ``fields.nc`` (one record), then into every export from that
    record (:func:`exports`); at the end of the run the exports written then (the kymograph).

    A checkpoint records the store's digest (``netcdf.digest``: records, where
    they begin, their size, CRC-32), which a resume checks ``fields.nc``
    against before cutting it to the checkpoint's frames and bringing the
    exports to them, and each export's own state (``netcdf.frames``: the
    frames listed and the CRC-32 of their files' CRC-32s), which the export
    checks its files by.  A failure to write an export at the end (the
    kymograph) does not stop or fail the run: it is kept in :attr:`warning`
    (one line), which the run reports.
    """

    name = "netcdf"
    #: what a checkpoint holds of it: the store's digest and the frame files' (four and two whole
    #: numbers; the frames' left out by a run without them)
    STATE = {
        "digest": Entry(shape=(4,), whole=True, least=0.0),
        "frames": Entry(shape=(2,), whole=True, least=0.0, optional=True),
    }

    def __init__(self, store: FieldsDataset, exports: list[Export]):
        self.store = store
        self.exports = exports
        #: frames stored and exported, and the store's digest after them
        self.written = store.records
        self.digest = store.digest()
        self.warning: str | None = None

    def state_arrays(self) -> dict[str, np.ndarray | float]:
        states = {e.key: state for e in self.exports if (state := e.state()) is not None}
        return {"digest": self.digest, **states}

    def frame(self, frame: Frame, sample: Sample) -> None:
        record = self.store.append(frame_row(frame), frame.fields)
        for export in self.exports:
            export.append(record)
        self.written, self.digest = frame.index + 1, self.store.digest()

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        self.warning = finish_exports(self.store, self.written, self.exports)


def finish_exports(store: FieldsDataset, count: int, chosen: list[Export]) -> str | None:
    """End the exports of ``count`` records: None, or a one-line warning saying what was not
    written (the run's data are kept whatever an export's end does)."""
    warning = None
    for export in chosen:
        try:
            export.finish(store, count)
        except Exception as exc:  # noqa: BLE001 - a file written from the store can always be written again
            warning = warning or export_warning(export, exc, store)
    return warning


def export_warning(export: Export, exc: Exception, store: FieldsDataset) -> str:
    """The one-line warning of an export that could not be written."""
    detail = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    text = " ".join(f"{type(exc).__name__}: {detail}".split())
    return f"warning: {getattr(export, 'path', store.path.parent)} not written ({text})"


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

    def start(self, context: RunContext, sample: Sample, first: int) -> None:
        self.strains = context.strains
        self.exact = context.exact_restart_anywhere
        self.last = context.last
        self.every = context.case.output.checkpoint_every
        self.wall_every = context.case.output.checkpoint_wall
        self.accepted: Point = (sample.state.copy(), self.evaluations())
        self.at_frame = (*self.accepted, self._tracker_arrays())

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

    def step(self, sample: Sample) -> None:
        self.accepted = (sample.state.copy(), self.evaluations())
        if self.exact and self._wall_due():
            self.save(self.accepted)

    def frame(self, frame: Frame, sample: Sample) -> None:
        self.n_frames = frame.index + 1
        self.accepted = (sample.state.copy(), self.evaluations())
        self.at_frame = (*self.accepted, self._tracker_arrays())
        if self._due(frame.index):
            self.save(self.accepted, self.at_frame[2])

    def _due(self, index: int) -> bool:
        if index in (0, self.last):
            return True
        slot = lambda e: math.floor(e / self.every * (1.0 + 1e-9))  # noqa: E731
        return slot(self.strains[index]) > slot(self.strains[index - 1]) or self._wall_due()

    def kept_state(self, bad_frame: bool = False) -> SolverState:
        """The state the run keeps: the last accepted one, or the last frame's."""
        return self.accepted[0] if self.exact and not bad_frame else self.at_frame[0]

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        state, evaluations, arrays = self.at_frame
        if self.exact and not status.get("bad_frame"):
            self.save(self.accepted)
        elif status.get("status") == "finished":  # the last frame ended the run: the trackers' state now is its
            self.save((state, evaluations))
        else:
            self.save((state, evaluations), arrays)
