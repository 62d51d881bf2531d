"""The Python interface: cases, runs, sweeps and the homogeneous theory from a script or a notebook.

Everything the command line does, as functions that return results and
raise the project's errors (:mod:`shearband.errors`) instead of printing::

    import shearband

    case = shearband.load_case("cases/sand_localizing.toml", ["loading.strain=0.1"])
    result = shearband.run_case(case)                   # in memory, no files
    result.history["band_width"]                        # one numpy array per history.csv column
    result.to_xarray()                                  # the Dataset fields.nc holds (the [data] extra)
    result = shearband.run_case(case, out="runs/sand")  # the run directory of ``shearband run``
    shearband.steady_state("sand", "off", [1e-4, 1e-3]).chi_ss

A run in memory and a run into a directory give the same history (the
directory's is read back from ``history.csv``).  Floating-point errors raise
inside a run whatever numpy's global settings are: the simulation sets its
own policy.  The arguments are checked as the command line checks its own:
a wrong type raises :class:`ArgumentError` (an ``InputError`` and a
``TypeError``), a bad value (an empty path, a negative ``max_wall``) an
``InputError``, each one line naming the argument.  See ``docs/api.md``.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._public import API
from .case.messages import describe
from .case.validation import Case, case_from_dict
from .case.validation import load_case as _load_case
from .errors import InputError
from .inference.fit import run_fit
from .inference.result import FitResult as FitResult
from .io.history import read_history
from .io.labelled import open_dataset, xarray_module
from .io.layout import FIELDS_NC, frame_path
from .io.netcdf import FieldsDataset
from .io.record import Layout
from .model.grid import Grid
from .physics.homogeneous import steady_state as _steady_state
from .physics.params import make_parameters
from .run.band import BandTracker
from .run.directory import run_case as _run_into
from .run.files import dataset_layout, frame_row, history_columns
from .run.frames import Frame
from .run.outcome import RunOutcome
from .run.ownership import resume_overrides
from .run.simulation import Simulation
from .run.steady import SteadyTracker, wants_steady
from .run.trackers import FrameCollector
from .sweep.execute import run_sweep as _run_sweep
from .sweep.plan import SweepPlan, load_sweep_plan
from .sweep.result import SweepResult

__all__ = list(API)

#: ``shearband.fit(...)``: a fit file to a :class:`FitResult` (:mod:`shearband.inference`, docs/fitting.md).
fit = run_fit


class ArgumentError(InputError, TypeError):
    """An argument of the wrong type: one line naming it, as the command line's errors."""


def _file_name(value: Any, name: str) -> Path:
    """A path argument: a non-empty ``str`` or ``os.PathLike`` of one."""
    if isinstance(value, os.PathLike):
        value = os.fspath(value)
    if not isinstance(value, str):
        raise ArgumentError(f"must be a file name (str or pathlib.Path), got {describe(value)}", source=name)
    if not value.strip():
        raise InputError("is empty: give a directory (or file) name", source=name)
    return Path(value)


def _overrides(overrides: Iterable[str] | None) -> list[str]:
    """``--set``-style texts: a list (or other iterable) of ``"section.key=VALUE"`` strings."""
    if overrides is None:
        return []
    if isinstance(overrides, (str, bytes)) or not isinstance(overrides, Iterable):
        raise ArgumentError(
            f"must be a list of 'section.key=VALUE' strings, got {describe(overrides)}", source="overrides"
        )
    texts = list(overrides)
    for text in texts:
        if not isinstance(text, str):
            raise ArgumentError(
                f"must be a list of 'section.key=VALUE' strings, got {describe(text)} among them", source="overrides"
            )
    return texts


def _flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise ArgumentError(f"must be True or False, got {describe(value)}", source=name)
    return value


def _seconds(value: Any, name: str) -> float | None:
    """A wall-time limit: None, or a positive finite number of seconds (as ``--max-wall``)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ArgumentError(f"must be a number of seconds, got {describe(value)}", source=name)
    if not (math.isfinite(value) and value > 0.0):
        raise InputError(f"must be a positive finite number of seconds, got {value!r}", source=name)
    return float(value)


def _directory_modes(force: Any, resume: Any) -> tuple[bool, bool]:
    force, resume = _flag(force, "force"), _flag(resume, "resume")
    if force and resume:
        raise InputError("force and resume exclude each other: give one")
    return force, resume


def load_case(path: str | Path, overrides: Iterable[str] = ()) -> Case:
    """A case file and ``--set``-style overrides (``"section.key=VALUE"``) to a validated :class:`Case`.

    Raises :class:`~shearband.errors.InputError` (one line naming the file
    and the key) for a case that ``shearband check`` would refuse.
    """
    return _load_case(str(_file_name(path, "path")), _overrides(overrides))


def _load_sweep(path: Any, texts: list[str], name: str) -> SweepPlan:
    if isinstance(path, Mapping):
        return load_sweep_plan(path, texts)
    if not isinstance(path, (str, os.PathLike)):
        raise ArgumentError(f"must be a sweep file's name or a dict of sections, got {describe(path)}", source=name)
    return load_sweep_plan(_file_name(path, name), texts)


@dataclass(frozen=True)
class Run:
    """What a run produced.

    ``status`` is ``"finished"``, ``"stopped"`` (``reason`` says why) or
    ``"interrupted"``; ``history`` holds one array per ``history.csv``
    column (``docs/model.md``, "Band observables"), one entry per frame;
    ``band`` is the band's life (``summary.json["band"]``); ``y`` the cell
    centres.  ``out_dir`` is the run directory, or None for a run in memory.
    :meth:`to_xarray` is the run's ``fields.nc`` as an ``xarray.Dataset``.
    """

    case: Case
    status: str
    history: dict[str, np.ndarray]
    band: dict[str, Any] | None
    y: np.ndarray
    reason: str | None = None
    out_dir: Path | None = None
    outcome: RunOutcome | None = None
    _frames: list[Frame] | None = field(default=None, repr=False)
    _layout: Layout | None = field(default=None, repr=False)

    @property
    def finished(self) -> bool:
        return self.status == "finished"

    @property
    def strain(self) -> np.ndarray:
        """The nominal strain of every frame."""
        return self.history["strain"]

    def field(self, name: str) -> np.ndarray:
        """A cell field (``chi``, ``q``, ``log10_q``, ``v``, ...) at every frame: shape (frames, cells).

        A run in memory keeps its frames; a run directory's are read from
        its ``frames/*.vtu``.
        """
        if self._frames is not None:
            if name not in self._frames[0].fields:
                raise KeyError(f"no field {name!r}; the fields are {', '.join(self._frames[0].fields)}")
            return np.array([frame.fields[name] for frame in self._frames])
        from .io.vtk import read_vtu

        assert self.out_dir is not None
        rows = []
        for index in range(len(self.history["frame"])):
            mesh = read_vtu(frame_path(self.out_dir, index))
            if name not in mesh.cell_data:
                raise KeyError(f"no field {name!r}; the fields are {', '.join(mesh.cell_data)}")
            rows.append(np.asarray(mesh.cell_data[name][0], dtype=float))
        return np.array(rows)

    def to_xarray(self) -> Any:
        """The run's ``fields.nc`` as an ``xarray.Dataset`` in memory: every frame's fields over
        ``(strain, y)`` and its columns over ``strain``, with the file's units and attributes.

        A run in memory gives the Dataset its ``fields.nc`` would hold (its frames are written
        to a scratch file and read back).  ``ImportError`` naming the ``[data]`` extra without
        xarray.
        """
        if self.outcome is not None:
            return self.outcome.to_xarray()
        xarray_module()  # (before anything is written)
        if not self._frames or self._layout is None:
            raise ValueError("the run saved no frame: it has no Dataset")
        with tempfile.TemporaryDirectory(prefix="shearband-") as scratch:
            path = Path(scratch) / FIELDS_NC
            store = FieldsDataset(path, self._layout)
            for frame in self._frames:
                store.append(frame_row(frame), frame.fields)
            return open_dataset(path)


def _history(frames: Sequence[Frame]) -> dict[str, np.ndarray]:
    """The history.csv columns of ``frames``, as arrays."""
    if not frames:
        return {}
    columns = history_columns(frames[0].observables)
    lead = {
        "frame": [f.index for f in frames],
        "time": [f.time for f in frames],
        "strain": [f.strain for f in frames],
        "stress": [f.stress for f in frames],
    }
    return {c: np.array(lead[c] if c in lead else [f.observables[c] for f in frames]) for c in columns}


def run_case(
    case: Case | str | Path,
    out: str | Path | None = None,
    *,
    overrides: Iterable[str] = (),
    force: bool = False,
    resume: bool = False,
    max_wall: float | None = None,
) -> Run:
    """Run a case, in memory (``out=None``) or into a run directory, as ``shearband run`` does.

    ``case`` is a validated :class:`Case`, the path of a case file (with
    ``overrides``) or a case as a dict of sections (:func:`case_from_dict`).
    A run that stops (a solver failure, the wall-time limit) returns with
    ``status == "stopped"`` and what it computed; bad input or an unusable
    directory raise :class:`~shearband.errors.InputError`.  A resume applies the
    overrides the run was started with, as ``shearband run --resume`` does.
    """
    texts = _overrides(overrides)
    force, resume = _directory_modes(force, resume)
    limit = _seconds(max_wall, "max_wall")
    directory = None if out is None else _file_name(out, "out")
    if directory is None and (force or resume or limit is not None):
        raise ArgumentError("force, resume and max_wall apply to a run directory (give out=...)", source="out")
    if isinstance(case, Mapping):
        if texts:
            raise ArgumentError("apply to a case file; a dict is given whole", source="overrides")
        case = case_from_dict(case)
    elif not isinstance(case, Case):
        if not isinstance(case, (str, os.PathLike)):
            raise ArgumentError(
                f"must be a Case, a case file's name or a dict of sections, got {describe(case)}", source="case"
            )
        if resume and directory is not None:  # (the overrides the run was started with, as --resume)
            texts = resume_overrides(directory, texts)
        case = _load_case(str(_file_name(case, "case")), texts)
    elif texts:
        raise ArgumentError("apply to a case file; a Case is already resolved", source="overrides")
    if directory is None:
        return _run_in_memory(case)
    outcome = _run_into(case, directory, force=force, resume=resume, max_wall=limit, overrides=texts)
    history = read_history(outcome.history_path)
    y = Grid(case.layer.width, case.layer.cells).centres
    return Run(case, outcome.status, history, outcome.band, y, outcome.reason, directory, outcome)


def _run_in_memory(case: Case) -> Run:
    sim = Simulation(case)
    frames, band = FrameCollector(), BandTracker()
    steady = [SteadyTracker()] if wants_steady(sim.schedule) else []  # (numerics.stop_when_steady)
    result = sim.run([*steady, frames, band])
    layout = dataset_layout(case, sim.output_grid.faces, frames.frames[0], len(sim.times)) if frames.frames else None
    return Run(
        case,
        result.status,
        _history(frames.frames),
        band.summary(),
        sim.output_grid.centres,
        result.reason,
        _frames=frames.frames,
        _layout=layout,
    )


def load_sweep(path: str | Path | Mapping[str, Any], overrides: Iterable[str] = ()) -> SweepPlan:
    """A sweep file (a case with a ``[sweep]`` table, or such a case as a dict) to its validated points."""
    return _load_sweep(path, _overrides(overrides), "path")


def run_sweep(
    plan: SweepPlan | str | Path,
    out: str | Path,
    *,
    overrides: Iterable[str] = (),
    workers: int = 1,
    force: bool = False,
    resume: bool = False,
    scheduler: str | None = None,
) -> SweepResult:
    """Run every point of a sweep into ``out/<point>/``, as ``shearband sweep`` does (``sweep.csv`` included).

    ``plan`` is a :class:`SweepPlan` or what :func:`load_sweep` takes (with ``overrides``).
    """
    texts = _overrides(overrides)
    force, resume = _directory_modes(force, resume)
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise ArgumentError(f"must be an integer, got {describe(workers)}", source="workers")
    if scheduler is not None and not isinstance(scheduler, str):
        raise ArgumentError(
            f"must be a Dask scheduler's address (a str) or None, got {describe(scheduler)}", source="scheduler"
        )
    directory = _file_name(out, "out")
    if not isinstance(plan, SweepPlan):
        plan = _load_sweep(plan, texts, "plan")
    elif texts:
        raise ArgumentError("apply to a sweep file; a SweepPlan is already resolved", source="overrides")
    return _run_sweep(plan, directory, force=force, resume=resume, workers=workers, scheduler=scheduler)


@dataclass(frozen=True)
class SteadyStates:
    """The homogeneous steady state at each rate ``q`` (``shearband homogeneous``'s columns)."""

    q: np.ndarray
    chi_ss: np.ndarray
    s_over_p: np.ndarray
    gamma: np.ndarray
    v_over_v0: np.ndarray


def steady_state(
    material: str = "sand", tapping: str = "off", q: float | Sequence[float] = 1e-3, **parameters: float
) -> SteadyStates:
    """The paper's homogeneous steady state (eq:X_ss2, eq:q_s2) at the rates ``q``.

    ``parameters`` override Table I (as ``homogeneous --set NAME=VALUE``).
    Where there is more than one steady state, the one on the stable branch
    that ``shearband homogeneous`` prints is returned.
    """
    p = make_parameters(material, tapping, **parameters)
    rates = np.atleast_1d(np.asarray(q, dtype=float))
    states = [_steady_state(float(r), p) for r in rates]
    return SteadyStates(
        rates,
        np.array([s.chi_ss for s in states]),
        np.array([s.s_over_p for s in states]),
        np.array([s.gamma for s in states]),
        np.array([s.v_over_v0 for s in states]),
    )


def yield_stress(chi: float | Sequence[float], material: str = "sand", **parameters: float) -> np.ndarray:
    """The yield stress ``s_y/p`` of the jammed material (no tapping) at compactivity ``chi``.

    The root of ``(s_y/s0) T(s_y, chi) = 1`` (eq:Ts); below it a cell does not
    flow.  ``parameters`` override Table I.
    """
    from .physics.rheology import yield_stress as _yield_stress

    return np.asarray(_yield_stress(np.asarray(chi, dtype=float), make_parameters(material, "off", **parameters)))


@dataclass(frozen=True)
class LinearPrediction:
    """The linearized prediction of a case's band along its homogeneous (0D) path.

    ``strain`` samples the path (every accepted step of the 0D run); ``banded``
    is True where the case's initial perturbation, carried by the linear
    growth rates of its cosine modes, gives a rate profile of band contrast
    >= 2 (or has grown past the linear range).
    """

    strain: np.ndarray
    banded: np.ndarray

    @property
    def start(self) -> float | None:
        """The first strain with a band, or None."""
        return float(self.strain[np.argmax(self.banded)]) if self.banded.any() else None

    @property
    def end(self) -> float | None:
        """The first strain after :attr:`start` without a band, or None (the band lasts)."""
        start = self.start
        if start is None:
            return None
        after = np.flatnonzero(~self.banded & (self.strain > start))
        return float(self.strain[after[0]]) if after.size else None

    @property
    def kind(self) -> str:
        """``"uniform"`` (no band), ``"transient"`` (a band that ends) or ``"persistent"``."""
        if self.start is None:
            return "uniform"
        return "transient" if self.end is not None else "persistent"


def linear_prediction(case: Case) -> LinearPrediction:
    """The linearized prediction for ``case`` (``shearband.physics.stability``).

    The homogeneous path is the case run as one uniform cell at the mean of
    its initial profile; ``q`` of the perturbed profile is the local rheology
    at the path's stress.
    """
    from .model.initial import initial_profile
    from .physics.observables import BAND_CONTRAST, contrast
    from .physics.rheology import local_state
    from .physics.stability import linear_perturbation

    grid = Grid(case.layer.width, case.layer.cells)
    chi0 = initial_profile(case.initial, grid.centres)
    uniform = Simulation(
        case.updated({"initial.chi": float(np.mean(chi0)), "initial.perturbation": 0.0, "layer.resolve": False})
    )
    path = [(0.0, float(uniform.initial_u()[-1]), float(np.mean(chi0)))]
    uniform.run_in_memory(lambda st: path.append((st.t, float(st.u[-1]), float(st.u[0]))))
    t, s, chi = map(np.array, zip(*path))
    p, transport = case.params, case.transport
    with np.errstate(over="ignore", invalid="ignore"):
        delta = linear_perturbation(t, s, chi, chi0, grid.centres, grid.dy, p, transport.ell, transport.c0)
    banded = []
    for s_n, chi_n, d in zip(s, chi, delta):
        if not np.all(np.isfinite(d)) or np.max(np.abs(d)) > 0.5 * chi_n:
            banded.append(True)  # grown past the linear range: localized
            continue
        q = np.abs(local_state(s_n, chi_n + d, p).q)
        banded.append(bool(q.max() > 0.0 and contrast(float(q.min()), float(q.max())) >= BAND_CONTRAST))
    return LinearPrediction(t * case.loading.q, np.array(banded))
