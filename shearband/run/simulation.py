"""A case, set up for solving: model, initial state, integrator, frames.

This module turns a validated :class:`~shearband.case.validation.Case` into the pieces
of a run and drives the one frame loop, :meth:`Simulation.run`; what happens
besides stepping (files, checkpoints, progress, band events) is done by
trackers (:mod:`shearband.run.trackers`), so tests and studies can run a case
in memory::

    sim = Simulation(case)
    frames = sim.run_in_memory()

:meth:`Simulation.run` returns a :class:`~shearband.run.outcome.RunResult`
(the final state, how the run ended, its statistics).  The loop runs under the floating-point
policy of :func:`strict_arithmetic` whoever calls it, so a script gets the
command line's behaviour: overflow, division by zero and invalid operations
raise (and end as a rejected step or a named stop), never a warning.

A uniform layer (no seed) is integrated as one cell (the 0D equations)
unless ``layer.resolve`` is set; its frames are broadcast to the requested
cells.
"""

from __future__ import annotations

import contextlib
import functools
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from typing import Any, TypeVar

import numpy as np

from ..case.validation import Case
from ..errors import OutputFailed, SolverStopped, StepFailed
from ..model.grid import Grid
from ..model.initial import initial_profile
from ..model.layer import Forcing, LayerModel
from ..model.loading import Loading, make_loading
from ..model.schedule import Schedule, Segment
from ..physics.observables import frame_observables
from ..physics.volume import volume
from ..solvers.controller import NUMERICAL_ERRORS, SolverState, numerical_failure
from ..solvers.registry import Integrator, make_integrator
from .context import EndSegment, RunContext, Sample, Signal, StepState, read_only
from .frames import Frame, cell_fields, frame_strains
from .outcome import RunResult, output_failure
from .steady import SteadyTracker, wants_steady
from .trackers import FrameCollector, Interrupted, StepCallback, Tracker

#: The model's counters of evaluations, summed over a run's segments.
EVALUATIONS = ("rate_evaluations", "jacobian_evaluations")


@contextlib.contextmanager
def strict_arithmetic() -> Iterator[None]:
    """The floating-point policy of a run: numpy's overflow, division by zero and invalid
    operations raise ``FloatingPointError`` (underflow is ignored), and numpy's and scipy's
    ``RuntimeWarning``s raise; the caller's settings are restored afterwards."""
    with np.errstate(all="raise", under="ignore"), warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


_F = TypeVar("_F", bound=Callable[..., Any])


def _strict(method: _F) -> _F:
    """``method`` run under :func:`strict_arithmetic`."""

    @functools.wraps(method)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with strict_arithmetic():
            return method(*args, **kwargs)

    return wrapped  # type: ignore[return-value]


class Simulation:
    """The frame schedule of one case, its model and integrator per segment, and the loop.

    ``model`` and ``integrator`` are those of the segment being integrated
    (:attr:`segment`): each segment gets a model and an integrator of its own,
    built fresh when the run enters it (:meth:`use_segment`), never a model
    changed in place.  :attr:`context` is what the trackers see.
    """

    def __init__(self, case: Case, forcing: Forcing | None = None):
        #: ``time.perf_counter()`` when the set-up began: a wall-time limit counts from here
        self.started = time.perf_counter()
        self.case = case
        self.forcing = forcing
        cells = case.effective_cells
        self.grid = Grid(case.layer.width, cells)
        self.output_grid = Grid(case.layer.width, case.layer.cells)
        self.zero_d = cells == 1 and case.layer.cells > 1
        assert case.schedule is not None, "a validated case has its schedule"
        #: the run's segments (rate and tapping schedules): each step is a frame
        self.schedule: Schedule = case.schedule
        self.strains = frame_strains(
            case.loading.strain, case.output.every, case.output.strains, self.schedule.step_strains
        )
        self.times = [self.schedule.time_at(e) for e in self.strains]
        #: the segment each frame's interval (times[i-1], times[i]] lies in
        self.frame_segments = [self.schedule.segment_at_time(t).index for t in self.times]
        #: the segment the model and integrator are set up for
        self.segment = 0
        self.model = self.model_for(self.schedule.segments[0])
        n = case.numerics
        self.integrator: Integrator = make_integrator(n.backend, n.stepper, self.model, n.settings())
        #: evaluations of the models of the segments left behind (and of a run before a resume)
        self._evaluations_before = dict.fromkeys(EVALUATIONS, 0)
        self.chi_initial = initial_profile(case.initial, self.grid.centres)
        self.v_initial = read_only(volume(self.chi_initial, case.params))
        self.context = RunContext(
            case=case,
            grid=self.grid,
            output_grid=self.output_grid,
            zero_d=self.zero_d,
            schedule=self.schedule,
            times=tuple(self.times),
            strains=tuple(self.strains),
            frame_segments=tuple(self.frame_segments),
            v_initial=self.v_initial,
            started=self.started,
            exact_restart_anywhere=bool(getattr(self.integrator, "exact_midsegment_restart", True)),
            _current=lambda: self.segment,
            _model_for=lambda segment, loading: self.model_for(segment, loading, forced=False),
        )

    def model_for(self, segment: Segment, loading: Loading | None = None, forced: bool = True) -> LayerModel:
        """A new model of ``segment``: its ``q_b`` and parameters, the case's drive (or ``loading``),
        and the simulation's manufactured forcing if ``forced``."""
        case = self.case
        ld = case.loading
        return LayerModel(
            segment.params,
            self.grid,
            loading if loading is not None else make_loading(ld.mode, segment.q_b, ld.mu),
            case.transport.c0,
            case.transport.ell,
            self.forcing if forced else None,
            overburden=case.layer.overburden,
            kernel=case.numerics.kernel,
            threads=case.numerics.threads,
        )

    @property
    def exact_restart_anywhere(self) -> bool:
        """Whether a checkpoint between frames continues bit for bit."""
        return self.context.exact_restart_anywhere

    def evaluations(self) -> dict[str, int]:
        """The run's evaluations of F and J (every segment's model, and those before a resume)."""
        return {k: self._evaluations_before[k] + int(getattr(self.model, k)) for k in EVALUATIONS}

    def count_evaluations_from(self, counts: dict[str, int]) -> None:
        """Count the evaluations on from ``counts`` (a resumed run's checkpoint)."""
        for k in EVALUATIONS:
            self._evaluations_before[k] = int(counts.get(k, 0)) - int(getattr(self.model, k))

    def initial_u(self) -> np.ndarray:
        chi = self.chi_initial.copy()
        u = np.append(chi, self.case.loading.s_initial)
        if not self.model.differential[-1]:  # rigid: the stress that carries q_b
            try:
                u[-1] = self.model.stress_of_step(chi, u[-1], max(u[-1], self.case.params.s0), 1.0, 0.0)
            except StepFailed as failure:
                raise SolverStopped("no stress carries q_b", failure.reason) from None
        return u

    @_strict
    def initial_state(self) -> SolverState:
        n = self.case.numerics
        dt = n.dt if n.dt is not None else (n.dt_initial or self._automatic_dt())
        return self.integrator.initial_state(0.0, self.initial_u(), dt)

    def _automatic_dt(self) -> float:
        """A small first step: a thousandth of the first output interval."""
        return max(1e-3 * self.times[1] if len(self.times) > 1 else 1e-3, self.case.numerics.dt_min)

    @_strict
    def frame(self, index: int, state: SolverState) -> Frame:
        """The frame of ``state``, on the output grid (its arrays read-only)."""
        fields = cell_fields(self.model, state.u)
        if self.zero_d:
            fields = {k: np.full(self.output_grid.cells, v[0]) for k, v in fields.items()}
        fields = {k: read_only(v) for k, v in fields.items()}
        v0 = self.v_initial if not self.zero_d else np.full(self.output_grid.cells, self.v_initial[0])
        g = self.output_grid
        stress = float(state.u[-1])
        obs = frame_observables(g.centres, g.dy, fields["chi"], fields["q"], fields["v"], v0, stress, self.case.params)
        obs["steps"] = state.steps
        on_time = self.schedule.stepped and index < len(self.times) and state.t == self.times[index]
        strain = self.strains[index] if on_time else self.strain_at(state.t)  # a step's frame: its strain
        return Frame(index, state.t, strain, stress, fields, obs)

    def strain_at(self, t: float) -> float:
        """The nominal strain at time ``t``: ``int q_b dt`` (``q_b t`` without a schedule, bit for bit)."""
        return self.context.strain_at(t)

    def sample(self, state: SolverState) -> Sample:
        """What the trackers see of ``state``, with the current segment's model."""
        return Sample(self.context, state, self.model.rates, self.model.params)

    @_strict
    def advance(
        self, state: SolverState, index: int, on_step: Callable[[SolverState], None] | None = None
    ) -> SolverState:
        """Carry ``state`` to the time of frame ``index``.

        The first frame interval of a new segment of the schedule (``state``
        at the step's time) begins that segment from ``state``
        (:meth:`start_segment`).
        """
        k = self.frame_segments[index]
        if k != self.schedule.segment_at_time(state.t).index:
            self.start_segment(state, k, index)
        else:  # (a resumed state may be in a later segment than the model)
            self.use_segment(k)
        return self.integrator.advance_to(state, self.times[index], on_step)

    def use_segment(self, k: int) -> None:
        """Integrate segment ``k`` from now on: a model of its ``q_b`` and parameters, with an
        integrator of its own (both new; the evaluations of the one left are kept in the count)."""
        if k == self.segment:
            return
        for name in EVALUATIONS:
            self._evaluations_before[name] += int(getattr(self.model, name))
        self.model = self.model_for(self.schedule.segments[k])
        n = self.case.numerics
        self.integrator = make_integrator(n.backend, n.stepper, self.model, n.settings())
        self.segment = k

    def start_segment(self, state: SolverState, k: int, index: int) -> None:
        """Begin segment ``k`` from ``state`` (at the step's time), changed in place.

        The integrator restarts from the state as at t = 0 (the stepper's
        history is dropped, the counters kept), with a step no larger than a
        thousandth of the frame interval; a rigid drive's stress jumps to the
        one that carries the new ``q_b``.  The same state always restarts the
        same way, so a resume from the step's frame continues bit for bit.
        """
        self.use_segment(k)
        u = state.u.copy()
        if not self.model.differential[-1]:
            try:
                u[-1] = self.model.stress_of_step(u[:-1], u[-1], max(u[-1], self.model.params.s0), 1.0, state.t)
            except StepFailed as failure:
                raise SolverStopped(
                    "no stress carries q_b",
                    f"{failure.reason}, at the step to segment {k} (strain {self.schedule.segments[k].start:.6g})",
                ) from None
        n = self.case.numerics
        first = max(1e-3 * (self.times[index] - self.times[index - 1]), n.dt_min)
        fresh = self.integrator.initial_state(state.t, u, n.dt if n.dt is not None else min(state.dt, first))
        state.u, state.dt, state.history = fresh.u, fresh.dt, fresh.history

    @_strict
    def run(self, trackers: Sequence[Tracker], state: SolverState | None = None, first: int = 0) -> RunResult:
        """The run loop: frames ``first ..`` from ``state`` (default: the initial state).

        Every tracker sees the context, a sample of every accepted step and of
        every frame (:mod:`shearband.run.trackers`), and at the end
        ``finish(sample, status)`` with :meth:`RunResult.as_status` (plus
        ``"bad_frame": True`` after a frame with non-finite values).  A
        tracker's :class:`~shearband.run.context.EndSegment` carries the state
        through the rest of its segment (or ends the run in the last one).  A
        frame with non-finite values is not passed on: the run stops there.
        Numerical failures, OS errors of a tracker's files and interrupts end
        the run as a :class:`RunResult`; anything else (a programming error)
        propagates.
        """
        state = self.initial_state() if state is None else state
        self.use_segment(self.schedule.segment_at_time(state.t).index)
        last_segment = len(self.schedule.segments) - 1
        ending: set[int] = set()  # the segments trackers ended, for the next frame interval
        bad_frame = False
        stop: SolverStopped | None = None
        interrupt: Interrupted | None = None

        def heed(signal: Signal) -> None:
            if isinstance(signal, EndSegment):
                ending.add(signal.index)

        def on_step(st: SolverState) -> None:
            sample = self.sample(st)
            for tracker in trackers:
                heed(tracker.step(sample))

        try:
            sample = self.sample(state)
            for tracker in trackers:
                heed(tracker.start(self.context, sample, first))
            for index in range(first, len(self.times)):
                k = self.frame_segments[index]
                ended = k in ending
                ending.clear()
                if ended:
                    if k == last_segment:
                        break  # the last segment is over: the run ends
                    state.t = self.times[index]  # carried to the next frame (not integrated)
                else:
                    self.advance(state, index, on_step)
                frame = self.frame(index, state)
                if not frame.is_finite():
                    bad_frame = True
                    raise SolverStopped("non-finite values", f"in the fields of frame {index} at t = {state.t:.6g}")
                sample = self.sample(state)
                for tracker in trackers:
                    heed(tracker.frame(frame, sample))
        except SolverStopped as exc:
            stop = exc
        except Interrupted as exc:
            interrupt = exc
        except OSError as exc:  # a file of a tracker could not be written
            stop = output_failure(exc)
        except NUMERICAL_ERRORS as exc:  # outside a step attempt (frame observables, ...)
            stop = SolverStopped("numerical failure", f"{numerical_failure(exc).reason} at t = {state.t:.6g}")
        final = self.sample(state)
        for tracker in trackers:
            status = _result(state, stop, interrupt, bad_frame).as_status()
            try:
                tracker.finish(final, {**status, "bad_frame": True} if bad_frame else status)
            except OSError as exc:  # e.g. the last checkpoint on a full disk: the earlier one stays
                if stop is None or not isinstance(stop, OutputFailed):
                    stop = output_failure(exc)
        return _result(state, stop, interrupt, bad_frame)

    def run_frames(self, on_step: Callable[[StepState], None] | None = None) -> tuple[list[Frame], RunResult]:
        """Run the whole case in memory (no files written): its frames and how it ended.

        A schedule's segments (and ``numerics.stop_when_steady``) are followed by a
        :class:`~shearband.run.steady.SteadyTracker`, whose report is the result's ``segments``.
        """
        frames = FrameCollector()
        trackers: list[Tracker] = [frames] if on_step is None else [frames, StepCallback(on_step)]
        steady = SteadyTracker() if wants_steady(self.schedule) else None
        result = self.run([steady, *trackers] if steady is not None else trackers)
        return frames.frames, result if steady is None else replace(result, segments=steady.summary())

    def run_in_memory(self, on_step: Callable[[StepState], None] | None = None) -> list[Frame]:
        """Run the whole case and return its frames (no files written).

        ``on_step`` is called after every accepted step with its read-only
        :class:`~shearband.run.context.StepState`.  Raises the
        :class:`SolverStopped` that stopped the run, if one did.
        """
        frames, result = self.run_frames(on_step)
        if result.stop is not None:
            raise result.stop
        return frames

    def describe(self) -> dict[str, Any]:
        """Which model and terms this scene runs."""
        p = self.case.params
        return {
            "dimension": "0D (uniform layer, one cell)" if self.grid.cells == 1 else "1D",
            "cells_solved": self.grid.cells,
            "terms": {
                "stz_plasticity": True,
                "disorder_diffusion": self.grid.cells > 1,
                "frictional_noise": p.frictional,
                "tapping": p.tapped,
                "misalignment_volume": p.misalignment,
            },
            "loading": self.model.loading.name,
            "backend": self.case.numerics.backend,
            "stepper": self.case.numerics.stepper,
        }


def _result(
    state: SolverState, stop: SolverStopped | None, interrupt: Interrupted | None, bad_frame: bool
) -> RunResult:
    if stop is not None:
        return RunResult(state, "stopped", stop.reason, stop.detail, stop=stop, bad_frame=bad_frame)
    if interrupt is not None:
        return RunResult(state, "interrupted", str(interrupt), signal=interrupt.signum)
    return RunResult(state, "finished")
