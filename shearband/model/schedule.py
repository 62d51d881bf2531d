"""The schedule of a run: its segments, each with one rate ``q_b`` and one set of parameters.

Nominal strain is ``int q_b dt``: with ``q_b`` piecewise constant, segment
``k`` starts at time ``t_k`` and strain ``e_k``, and a strain ``e`` of it is
reached at ``t = t_k + (e - e_k)/q_k`` (:meth:`Schedule.time_at`).  Without
a schedule there is one segment: ``t = e/q_b`` and ``e = t q_b``.  The run
asks it which segment holds a time, and the strain of a time, at every
frame; :mod:`shearband.case.schedule` builds it from a case's
``loading.schedule`` and ``tapping.schedule``.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Any

from ..physics.params import Parameters


@dataclass(frozen=True)
class Segment:
    """A stretch of the run with one rate and one tapping state.

    ``start``/``end``: nominal strains; ``t_start``: the time (tau) it starts
    at; ``changed``: what changed at its start (``"q"``, ``"tapping"``; empty
    for the first segment); ``omega``: the rotation rate when ``q_b`` came
    from one.
    """

    index: int
    start: float
    end: float
    t_start: float
    q_b: float
    params: Parameters
    changed: tuple[str, ...] = ()
    omega: float | None = None

    def describe(self) -> dict[str, Any]:
        """JSON-ready description (for ``summary.json``)."""
        p = self.params
        return {
            "index": self.index,
            "start_strain": self.start,
            "end_strain": self.end,
            "start_time": self.t_start,
            "q_b": self.q_b,
            "omega": self.omega,
            "tapping": {"preset": p.tapping, "rho": p.rho, "theta": p.theta},
            "changed": list(self.changed),
        }


@dataclass(frozen=True)
class Schedule:
    """The segments of a run (one when the case has no schedule) and the steady-state option."""

    segments: tuple[Segment, ...]
    stop_when_steady: bool = False
    #: the segments' start strains and start times, for the lookups (a bisection each)
    _starts: tuple[float, ...] = field(init=False, repr=False, compare=False)
    _t_starts: tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_starts", tuple(s.start for s in self.segments))
        object.__setattr__(self, "_t_starts", tuple(s.t_start for s in self.segments))

    @property
    def stepped(self) -> bool:
        """Whether the run has more than one segment."""
        return len(self.segments) > 1

    @property
    def duration(self) -> float:
        """How long the run lasts (tau): the end of its last segment (``loading.strain / q_b``
        without steps)."""
        last = self.segments[-1]
        return last.t_start + (last.end - last.start) / last.q_b

    @property
    def step_strains(self) -> tuple[float, ...]:
        """The nominal strains at which a segment starts (each is a frame)."""
        return tuple(s.start for s in self.segments[1:])

    def _by_strain(self, strain: float) -> Segment:
        """The segment whose interval ``(start, end]`` holds ``strain`` (the first for 0)."""
        k = max(bisect.bisect_left(self._starts, strain) - 1, 0)
        return self.segments[k]

    def segment_at_time(self, t: float) -> Segment:
        """The segment whose time interval ``(t_start, t_end]`` holds ``t`` (the first for 0).

        A state exactly at a step's time belongs to the segment that ends there.
        """
        k = max(bisect.bisect_left(self._t_starts, t) - 1, 0)
        return self.segments[k]

    def time_at(self, strain: float) -> float:
        """The time (tau) at which the nominal strain ``strain`` is reached."""
        seg = self._by_strain(strain)
        return seg.t_start + (strain - seg.start) / seg.q_b

    def strain_at(self, t: float) -> float:
        """The nominal strain ``int q_b dt`` at time ``t``."""
        seg = self.segment_at_time(t)
        return seg.start + (t - seg.t_start) * seg.q_b
