"""What a tracker sees of a run: the read-only :class:`RunContext` and one :class:`Sample` per step.

The loop (:meth:`shearband.run.simulation.Simulation.run`) hands every
tracker the same context once and one sample per accepted step (and at the
start, each frame and the end).  Neither holds the run's model, integrator
or solver state: a tracker reads the run, it cannot change it.  What every
tracker needs of a state (``q`` of every cell, the band's half-maximum
region, the volume and the dilation) is computed once per sample, when a
tracker first asks for it.

A tracker ends a segment of the schedule (or, for the last one, the run) by
returning :class:`EndSegment` from a hook; the loop knows the signal by its
type, not the tracker that sent it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..case.validation import Case
from ..model.grid import Grid
from ..model.loading import Loading
from ..model.schedule import Schedule, Segment
from ..physics.observables import BandRegion, band_margin, dilation, half_maximum_region
from ..physics.params import Parameters
from ..physics.volume import volume
from ..solvers.controller import SolverState

if TYPE_CHECKING:
    from ..model.layer import LayerModel


def read_only(array: np.ndarray) -> np.ndarray:
    """A view of ``array`` that cannot be written through."""
    view = np.asarray(array).view()
    view.flags.writeable = False
    return view


@dataclass(frozen=True)
class EndSegment:
    """A tracker's signal: segment ``index`` is over.

    The loop carries the state unchanged (not integrated) through the frames
    left in that segment, or ends the run (finished) if it is the last one.
    It applies to the frame interval after the hook that returned it, and
    only if that interval lies in segment ``index``.
    """

    index: int


#: What a tracker's hook may return (None: carry on).
Signal = EndSegment | None


@dataclass(frozen=True)
class RunContext:
    """The run as its trackers see it, set once before the first step.

    ``grid`` is the grid solved on (one cell for a uniform layer solved as 0D),
    ``output_grid`` the frames' (``case.layer.cells``); ``times`` and ``strains``
    are the frames' (``frame_segments[i]``: the segment frame ``i``'s interval
    lies in); ``v_initial`` the initial volume on ``grid``; ``started`` the
    ``time.perf_counter()`` of the set-up (a wall-time limit counts from it);
    ``exact_restart_anywhere``: a checkpoint between frames continues bit for bit.
    """

    case: Case
    grid: Grid
    output_grid: Grid
    zero_d: bool
    schedule: Schedule
    times: tuple[float, ...]
    strains: tuple[float, ...]
    frame_segments: tuple[int, ...]
    v_initial: np.ndarray
    started: float
    exact_restart_anywhere: bool
    _current: Callable[[], int]
    _model_for: Callable[[Segment, Loading | None], LayerModel]

    @property
    def last(self) -> int:
        """The index of the last frame."""
        return len(self.times) - 1

    @property
    def segment(self) -> Segment:
        """The segment the run is integrating (or last integrated)."""
        return self.schedule.segments[self._current()]

    def strain_at(self, t: float) -> float:
        """The nominal strain at time ``t``: ``int q_b dt`` (``q_b t`` without a schedule, bit for bit)."""
        return self.schedule.strain_at(t) if self.schedule.stepped else t * self.case.loading.q

    def model_for(self, segment: Segment, loading: Loading | None = None) -> LayerModel:
        """A new model of ``segment`` (its ``q_b`` and parameters; ``loading`` in place of the
        case's drive), built as the run builds its own: the run's models are not reachable."""
        return self._model_for(segment, loading)


class StepState:
    """The run's solver state, read-only: ``t``, ``u``, ``dt``, the counters and the stepper's
    ``history`` (arrays that cannot be written through), as they are when read: in a hook,
    the state of the step (or frame) the hook is called for."""

    __slots__ = ("_state",)

    def __init__(self, state: SolverState):
        self._state = state

    @property
    def t(self) -> float:
        return float(self._state.t)

    @property
    def dt(self) -> float:
        return float(self._state.dt)

    @property
    def steps(self) -> int:
        return int(self._state.steps)

    @property
    def rejected(self) -> int:
        return int(self._state.rejected)

    @property
    def newton_iterations(self) -> int:
        return int(self._state.newton_iterations)

    @property
    def u(self) -> np.ndarray:
        return read_only(self._state.u)

    @property
    def history(self) -> Mapping[str, Any]:
        """The stepper's and the controller's entries by name, read-only."""
        items = self._state.history.entries().items()
        return MappingProxyType({k: read_only(v) if isinstance(v, np.ndarray) else v for k, v in items})

    def stats(self) -> dict[str, int]:
        return self._state.stats()

    def copy(self) -> SolverState:
        """An independent :class:`SolverState` of the state now (for a checkpoint)."""
        return self._state.copy()


class Sample:
    """One state as every tracker sees it: ``t``, ``strain``, ``chi``, ``stress``, the solver's
    ``state`` (read-only) and, computed once on first use, ``q`` of every cell, the band's region
    and measures, the volume and the dilation.

    ``rates`` is the model's ``q`` of ``(s, chi)`` and ``params`` its parameters, those of the
    segment the state was reached in.
    """

    def __init__(
        self,
        context: RunContext,
        state: SolverState,
        rates: Callable[[float, np.ndarray], np.ndarray],
        params: Parameters,
    ):
        self.context = context
        self.state = StepState(state)
        self.t = float(state.t)
        self.strain = context.strain_at(self.t)
        self._u = read_only(state.u)  # (the step's own, whatever the state does later)
        self._rates = rates
        self._params = params

    @property
    def chi(self) -> np.ndarray:
        return self._u[:-1]

    @property
    def stress(self) -> float:
        return float(self._u[-1])

    @cached_property
    def q(self) -> np.ndarray:
        """The plastic rate of every cell (the model's ``rates``)."""
        return read_only(self._rates(self.stress, self.chi))

    @cached_property
    def region(self) -> BandRegion | None:
        """The half-maximum region of ``|q|`` (None for a layer solved as one cell)."""
        g = self.context.grid
        return half_maximum_region(g.centres, g.dy, self.q) if g.cells > 1 else None

    @property
    def band_margin(self) -> float:
        """``1 - 2 q_min/q_max``: >= 0 iff a band exists (-1 for one cell: never a band)."""
        region = self.region
        return -1.0 if region is None else band_margin(region.q_min, region.q_max)

    @property
    def band_width(self) -> float:
        """The band's width: the half-maximum region's (one cell: the layer's if it flows, else 0)."""
        region = self.region
        if region is None:
            return self.context.grid.width if self.q[0] != 0.0 else 0.0
        return float(region.width)

    @cached_property
    def v(self) -> np.ndarray:
        """``V/V0`` of every cell (``eq:V4``)."""
        return read_only(volume(self.chi, self._params))

    @cached_property
    def dilation(self) -> float:
        """The change of the layer's thickness since the initial state."""
        return dilation(self.v, self.context.v_initial, self.context.grid.dy)
