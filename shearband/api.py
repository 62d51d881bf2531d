"""The Python interface: cases, runs, sweeps and the homogeneous theory from a script or a notebook.

Everything the command line does, as functions that return results and
raise the project's errors (:mod:`shearband.errors`) instead of printing::

    import shearband

    case = shearband.load_case("cases/sand_localizing.toml", ["loading.strain=0.1"])
    result = shearband.run_case(case)                   # in memory, no files
    result.history["band_width"]                        # one numpy array per history.csv column
    result = shearband.run_case(case, out="runs/sand")  # the run directory of ``shearband run``
    shearband.steady_state("sand", "off", [1e-4, 1e-3]).chi_ss

A run in memory and a run into a directory give the same history (the
directory's is read back from ``history.csv``).  Floating-point errors raise
inside a run whatever numpy's global settings are: the simulation sets its
own policy.  See ``docs/api.md``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._public import API
from .case.validation import Case
from .case.validation import load_case as _load_case
from .inference.fit import run_fit
from .inference.result import FitResult as FitResult
from .io.history import read_history
from .io.layout import frame_path
from .model.grid import Grid
from .physics.homogeneous import steady_state as _steady_state
from .physics.params import make_parameters
from .run.band import BandTracker
from .run.directory import run_case as _run_into
from .run.files import history_columns
from .run.frames import Frame
from .run.outcome import RunOutcome
from .run.simulation import Simulation
from .run.steady import SteadyTracker, wants_steady
from .run.trackers import FrameCollector
from .sweep.execute import run_sweep as _run_sweep
from .sweep.plan import SweepPlan, load_sweep_plan
from .sweep.result import SweepResult

__all__ = list(API)

#: ``shearband.fit(...)``: a fit file to a :class:`FitResult` (:mod:`shearband.inference`, docs/fitting.md).
fit = run_fit


def load_case(path: str | Path, overrides: Iterable[str] = ()) -> Case:
    """A case file and ``--set``-style overrides (``"section.key=VALUE"``) to a validated :class:`Case`.

    Raises :class:`~shearband.errors.InputError` (one line naming the file
    and the key) for a case that ``shearband check`` would refuse.
    """
    return _load_case(str(path), list(overrides))


@dataclass(frozen=True)
class Run:
    """What a run produced.

    ``status`` is ``"finished"``, ``"stopped"`` (``reason`` says why) or
    ``"interrupted"``; ``history`` holds one array per ``history.csv``
    column (``docs/model.md``, "Band observables"), one entry per frame;
    ``band`` is the band's life (``summary.json["band"]``); ``y`` the cell
    centres.  ``out_dir`` is the run directory, or None for a run in memory.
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

    ``case`` is a validated :class:`Case` or the path of a case file (with
    ``overrides``).  A run that stops (a solver failure, the wall-time
    limit) returns with ``status == "stopped"`` and what it computed; bad
    input or an unusable directory raise :class:`~shearband.errors.InputError`.
    """
    if not isinstance(case, Case):
        case = load_case(case, overrides)
    elif tuple(overrides):
        raise TypeError("overrides apply to a case file; a Case is already resolved")
    if out is None:
        if force or resume or max_wall is not None:
            raise TypeError("force, resume and max_wall apply to a run directory (give out=...)")
        return _run_in_memory(case)
    outcome = _run_into(case, Path(out), force=force, resume=resume, max_wall=max_wall)
    history = read_history(outcome.history_path)
    y = Grid(case.layer.width, case.layer.cells).centres
    return Run(case, outcome.status, history, outcome.band, y, outcome.reason, Path(out), outcome)


def _run_in_memory(case: Case) -> Run:
    sim = Simulation(case)
    frames, band = FrameCollector(), BandTracker()
    steady = [SteadyTracker()] if wants_steady(sim.schedule) else []  # (numerics.stop_when_steady)
    result = sim.run([*steady, frames, band])
    return Run(
        case,
        result.status,
        _history(frames.frames),
        band.summary(),
        sim.output_grid.centres,
        result.reason,
        _frames=frames.frames,
    )


def load_sweep(path: str | Path | Mapping[str, Any], overrides: Iterable[str] = ()) -> SweepPlan:
    """A sweep file (a case with a ``[sweep]`` table) to its validated points."""
    return load_sweep_plan(path, list(overrides))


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
    """Run every point of a sweep into ``out/<point>/``, as ``shearband sweep`` does (``sweep.csv`` included)."""
    if not isinstance(plan, SweepPlan):
        plan = load_sweep(plan, overrides)
    return _run_sweep(plan, Path(out), force=force, resume=resume, workers=workers, scheduler=scheduler)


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
