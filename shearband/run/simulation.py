"""A case, set up for solving: model, initial state, integrator, frames.

This module turns a validated :class:`~shearband.case.Case` into the pieces
of a run and drives the frame loop; writing files is left to
:mod:`shearband.run`, so tests and studies can run a case in memory::

    sim = Simulation(case)
    frames = sim.run_in_memory()

A uniform layer (no seed) is integrated as one cell (the 0D equations)
unless ``layer.resolve`` is set; its frames are broadcast to the requested
cells.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from ..io.case import Case, initial_profile
from ..solvers.controller import Controller, SolverState, StepControl
from ..errors import SolverStopped, StepFailed
from ..model.layer import Forcing, Grid, LayerModel
from ..physics.observables import band_observables, dilation
from ..solvers.steppers import Tolerances, make_stepper
from ..physics.volume import volume


class Integrator(Protocol):
    def initial_state(self, t: float, u: np.ndarray, dt: float) -> SolverState: ...

    def advance_to(self, state: SolverState, t_end: float,
                   on_step: Callable[[SolverState], None] | None = None) -> SolverState: ...


@dataclass
class Frame:
    """One saved frame: time, strain, stress, cell fields and observables."""

    index: int
    time: float
    strain: float
    stress: float
    fields: dict[str, np.ndarray]
    observables: dict[str, float]


def frame_strains(strain: float, every: float) -> list[float]:
    """Nominal strains of the frames: 0, every, 2 every, ..., and the final strain."""
    count = int(math.floor(strain / every * (1.0 + 1e-12)))
    values = [k * every for k in range(count + 1)]
    if strain - values[-1] > 1e-9 * every:
        values.append(strain)
    else:
        values[-1] = strain
    return values


def tolerances(case: Case) -> Tolerances:
    n = case.numerics
    return Tolerances(rtol=n.rtol, atol=n.atol, newton_tol=n.newton_tol, max_newton=n.max_newton)


def step_control(case: Case) -> StepControl:
    n = case.numerics
    return StepControl(dt_min=n.dt_min, dt_max=n.dt_max if n.dt_max is not None else np.inf,
                       dt_fixed=n.dt, max_retries=n.max_retries)


class Simulation:
    """The model, integrator and frame schedule of one case."""

    def __init__(self, case: Case, forcing: Forcing | None = None):
        self.case = case
        cells = case.effective_cells
        self.grid = Grid(case.layer.width, cells)
        self.output_grid = Grid(case.layer.width, case.layer.cells)
        self.zero_d = cells == 1 and case.layer.cells > 1
        ld, tr = case.loading, case.transport
        self.model = LayerModel(case.params, self.grid, ld.q, ld.mode, ld.mu, tr.c0, tr.ell, forcing)
        self.integrator = self._integrator()
        self.strains = frame_strains(ld.strain, case.output.every)
        self.times = [e / ld.q for e in self.strains]
        self.v_initial = volume(initial_profile(case, self.grid.centres), case.params)

    def _integrator(self) -> Integrator:
        n = self.case.numerics
        if n.backend == "fipy":
            from ..solvers.fipy import FipyStepper

            return Controller(FipyStepper(self.model, tolerances(self.case), n.max_sweeps, n.sweep_tol),
                              step_control(self.case))
        if n.stepper == "scipy_bdf":
            from ..solvers.scipy_bdf import ScipyBDF

            return ScipyBDF(self.model, tolerances(self.case), step_control(self.case))
        return Controller(make_stepper(n.stepper, self.model, tolerances(self.case)), step_control(self.case))

    @property
    def exact_restart_anywhere(self) -> bool:
        """Whether a checkpoint between frames continues bit for bit."""
        return getattr(self.integrator, "exact_midsegment_restart", True)

    def initial_u(self) -> np.ndarray:
        chi = initial_profile(self.case, self.grid.centres)
        u = np.append(chi, self.case.loading.s_initial)
        if self.model.mode == "rigid":
            try:
                u[-1] = self.model.carried_stress(chi, max(u[-1], self.case.params.s0))
            except StepFailed as failure:
                raise SolverStopped("no stress carries q_b", failure.reason) from None
        return u

    def initial_state(self) -> SolverState:
        n = self.case.numerics
        dt = n.dt if n.dt is not None else (n.dt_initial or self._automatic_dt())
        return self.integrator.initial_state(0.0, self.initial_u(), dt)

    def _automatic_dt(self) -> float:
        """A small first step: a thousandth of the first output interval."""
        return max(1e-3 * self.times[1] if len(self.times) > 1 else 1e-3, self.case.numerics.dt_min)

    def frame(self, index: int, state: SolverState) -> Frame:
        """The frame of ``state``, on the output grid."""
        fields = self.model.fields(state.u)
        if self.zero_d:
            fields = {k: np.full(self.output_grid.cells, v[0]) for k, v in fields.items()}
        v0 = self.v_initial if not self.zero_d else np.full(self.output_grid.cells, self.v_initial[0])
        g = self.output_grid
        obs = band_observables(g.centres, g.dy, fields["chi"], fields["q"])
        obs["dilation"] = dilation(fields["v"], v0, g.dy)
        obs["steps"] = state.steps
        strain = state.t * self.case.loading.q
        return Frame(index, state.t, strain, float(state.u[-1]), fields, obs)

    def advance(self, state: SolverState, index: int,
                on_step: Callable[[SolverState], None] | None = None) -> SolverState:
        """Carry ``state`` to the time of frame ``index``."""
        return self.integrator.advance_to(state, self.times[index], on_step)

    def run_in_memory(self, on_step: Callable[[SolverState], None] | None = None) -> list[Frame]:
        """Run the whole case and return its frames (no files written)."""
        state = self.initial_state()
        frames = [self.frame(0, state)]
        for index in range(1, len(self.times)):
            self.advance(state, index, on_step)
            frames.append(self.frame(index, state))
        self.final_state = state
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
            "loading": self.model.mode,
            "backend": self.case.numerics.backend,
            "stepper": self.case.numerics.stepper,
        }
