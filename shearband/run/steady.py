"""When each segment of a run has settled, and what the steps between segments did.

:class:`SteadyTracker` samples the layer after accepted steps (at most every
``window/200`` of nominal strain) and on every frame, segment by segment
(:mod:`shearband.case.schedule`; a run without a schedule is one segment).
A segment has *settled* at the first sample ``e`` (at least ``window`` of
strain into the segment) such that over ``[e - window, e]`` (from the last
sample at or before ``e - window``) each of stress ``s``, dilation and band
width changed by at most ::

    range(X) <= tolerance * window * max(|X(e)|, floor_X)

i.e. a relative change below ``tolerance`` per unit strain
(:data:`TOLERANCE` = 1e-3, :data:`WINDOW` = 0.2; floors
:data:`STRESS_FLOOR`, :data:`DILATION_FLOOR` and one cell for the width).
``settled_strain`` is ``e - window`` (the start of the quiet window),
``detected_strain`` is ``e``, the settled values those at ``e``.

At each step between segments (a rate step, tapping switched) it records the
stress just before; the *direct* stresses, which carry the old and the new
``q_b`` at the frozen state of the step (the rigid-drive stress row solved at
fixed chi: rate-and-state's instantaneous response); the extreme stress
after the step (the elastic drive's visible jump); and, once the new segment
has settled, the settled change of stress and dilation and the strain the
dilation takes to cover 90 % of its change (interpolated between samples).  For a rate step
``a = d(s/p)/d ln q_b`` from the direct jump and ``a - b`` from the settled
change.  ``summary()`` is ``summary.json["segments"]``.
"""

from __future__ import annotations

import bisect
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import StepFailed
from ..model.loading import RigidLoading
from ..model.schedule import Schedule, Segment
from ..solvers.controller import NUMERICAL_ERRORS
from .context import EndSegment, RunContext, Sample, Signal
from .trackers import Entry, Tracker

if TYPE_CHECKING:
    from .frames import Frame

#: Relative change per unit strain below which a quantity counts as settled.
TOLERANCE = 1e-3
#: Strain over which the change is measured.
WINDOW = 0.2
#: Smallest scale of the stress (units of p) and of the dilation (grain diameters).
STRESS_FLOOR = 1e-3
DILATION_FLOOR = 1e-3
#: Samples between frames are at least this fraction of the window apart.
SAMPLE_SPACING = 1.0 / 200.0
#: Strains closer than this fraction of the window count as one (rounding of e - window).
WINDOW_SLACK = 1e-9
#: Fraction of the dilation's change that defines its transient.
DILATION_FRACTION = 0.9

#: Per segment: where it settled, the settled values, its final values, whether it was cut short.
SEGMENT_KEYS = (
    "settled_strain",
    "detected_strain",
    "stress",
    "dilation",
    "band_width",
    "final_strain",
    "final_stress",
    "final_dilation",
    "final_band_width",
    "stopped_when_steady",
)
#: Per step (the start of segments 1, 2, ...).
STEP_KEYS = (
    "stress_before",
    "dilation_before",
    "direct_before",
    "direct_after",
    "peak_stress",
    "peak_stress_strain",
    "dilation_90_strain",
)


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def settled_at(
    strains: np.ndarray,
    values: np.ndarray,
    floors: np.ndarray,
    start: float,
    window: float = WINDOW,
    tolerance: float = TOLERANCE,
) -> bool:
    """Whether the samples (``strains`` ascending, ``values`` one column per quantity) have
    settled at their last sample ``e``, counting from the segment start ``start``.

    The window runs from the last sample at or before ``e - window`` (to a
    rounding step: ``29 * 0.05 - 0.2`` lies just above ``25 * 0.05``), so it
    spans at least ``window`` of strain whatever the samples' spacing.
    """
    e = float(strains[-1])
    slack = WINDOW_SLACK * window
    if e - start < window - slack:
        return False
    first = max(bisect.bisect_right(strains.tolist(), e - window + slack) - 1, 0)
    block = values[first:]
    change = block.max(axis=0) - block.min(axis=0)
    scale = np.maximum(np.abs(values[-1]), floors)
    return bool(np.all(change <= tolerance * window * scale))


def wants_steady(schedule: Schedule) -> bool:
    """Whether a run of ``schedule`` needs a :class:`SteadyTracker` to run as the case asks
    (a schedule's steps, or ``numerics.stop_when_steady``)."""
    return schedule.stepped or schedule.stop_when_steady


def direct_stress(context: RunContext, u: np.ndarray, seg: Segment, t: float) -> float:
    """The stress that carries ``seg``'s ``q_b`` (with its tapping) at the frozen chi of ``u``
    (NaN if none does): the stress row of a rigid drive, on a model of its own."""
    model = context.model_for(seg, RigidLoading(seg.q_b))
    s = float(u[-1])
    try:
        return float(model.stress_of_step(u[:-1], 0.0, max(s, seg.params.s0), 1.0, t))
    except StepFailed:
        return math.nan
    except NUMERICAL_ERRORS:
        return math.nan


class SteadyTracker(Tracker):
    """Settling of each segment and the response to each step (see the module docstring).

    With ``numerics.stop_when_steady`` it returns :class:`~shearband.run.context.EndSegment`
    after a frame (or at a resume's start) when the next frame interval lies in a segment that
    has settled by then; the loop carries that segment to its end without integrating it.
    """

    name = "segments"

    def __init__(self) -> None:
        self._restored: dict[str, Any] | None = None
        self.bound = False
        #: the segment this tracker asked the loop to end for the next frame interval
        self._ending: int | None = None

    # -- set-up and resume ------------------------------------------------------
    def _bind(self, context: RunContext) -> None:
        self.context = context
        self.schedule: Schedule = context.schedule
        self.spacing = SAMPLE_SPACING * WINDOW
        self.width_floor = context.grid.dy if context.grid.cells > 1 else 0.0
        n = len(self.schedule.segments)
        self.current = 0
        self.samples: list[list[float]] = []
        self.segments = np.full((n, len(SEGMENT_KEYS)), math.nan)
        self.steps = np.full((n, len(STEP_KEYS)), math.nan)
        self.segments[:, SEGMENT_KEYS.index("stopped_when_steady")] = 0.0
        if self._restored is not None:
            a = self._restored
            self.current = int(float(a["current"]))
            self.samples = [list(map(float, r)) for r in np.asarray(a["samples"], float).reshape(-1, 4)]
            self.segments = np.asarray(a["by_segment"], float).reshape(n, len(SEGMENT_KEYS)).copy()
            self.steps = np.asarray(a["steps"], float).reshape(n, len(STEP_KEYS)).copy()
        self.bound = True

    def start(self, context: RunContext, sample: Sample, first: int) -> Signal:
        """Take the run's schedule; sample the first state unless a restore has already seen it."""
        self._bind(context)
        if self._restored is None:
            self._sample(sample, force=True)
        return self._verdict(first)

    def state_arrays(self) -> dict[str, np.ndarray | float]:
        return {
            "current": float(self.current),
            "samples": np.asarray(self.samples, float).reshape(-1, 4),
            "by_segment": self.segments.copy(),
            "steps": self.steps.copy(),
        }

    def state_spec(self, context: RunContext) -> dict[str, Entry]:
        """Every entry of :meth:`state_arrays`, for the segments of ``context``'s schedule: the
        segment sampled, the samples (strain, stress, dilation, width: finite), and per segment
        and per step what has been found (NaN until it is)."""
        n = len(context.schedule.segments)
        return {
            "current": Entry(whole=True, least=0.0, most=n - 1),
            "samples": Entry(shape=(None, 4)),
            "by_segment": Entry(shape=(n, len(SEGMENT_KEYS)), missing=True),
            "steps": Entry(shape=(n, len(STEP_KEYS)), missing=True),
        }

    def restore(self, arrays: dict[str, Any]) -> None:
        if arrays:
            self._restored = arrays
            if self.bound:
                self._bind(self.context)

    # -- sampling ----------------------------------------------------------------
    def measures(self, sample: Sample) -> list[float]:
        """``[strain, stress, dilation, band width]`` of a sample."""
        return [self.schedule.strain_at(sample.t), sample.stress, sample.dilation, sample.band_width]

    def settled(self, index: int) -> bool:
        """Whether segment ``index`` has settled."""
        return math.isfinite(self.segments[index, 0])

    def settled_by(self, index: int, strain: float) -> bool:
        """Whether segment ``index`` had settled at a sample no later than ``strain``."""
        return bool(self.segments[index, 1] <= strain)

    def _verdict(self, index: int) -> Signal:
        """:class:`EndSegment` for frame interval ``index`` (from frame ``index - 1`` to frame
        ``index``) if the run stops settled segments and that interval's segment had settled by
        frame ``index - 1``."""
        context = self.context
        self._ending = None
        if not self.schedule.stop_when_steady or not 0 < index <= context.last:
            return None
        k = context.frame_segments[index]
        if not self.settled_by(k, self.schedule.strain_at(context.times[index - 1])):
            return None
        self._ending = k
        return EndSegment(k)

    def _sample(self, sample: Sample, force: bool = False) -> None:
        seg = self.schedule.segment_at_time(sample.t)
        if seg.index != self.current:  # the first sample of a new segment
            self.current, self.samples = seg.index, []
        if self.settled(seg.index):
            return
        if not force and self.samples and self.schedule.strain_at(sample.t) - self.samples[-1][0] < self.spacing:
            return
        row = self.measures(sample)
        if self.samples and row[0] <= self.samples[-1][0]:
            return
        self.samples.append(row)
        self._follow_peak(seg, row)
        slack = WINDOW_SLACK * WINDOW
        if row[0] - seg.start < WINDOW - slack:
            return
        first = len(self.samples) - 1  # the window's samples only (the check stays O(window))
        while first > 0 and self.samples[first][0] > row[0] - WINDOW + slack:
            first -= 1  # (down to the last sample at or before e - WINDOW)
        window = np.asarray(self.samples[first:])
        floors = np.array([STRESS_FLOOR, DILATION_FLOOR, self.width_floor])
        if settled_at(window[:, 0], window[:, 1:], floors, seg.start):
            self._settle(seg, np.asarray(self.samples))

    def _follow_peak(self, seg: Segment, row: list[float]) -> None:
        if seg.index == 0:
            return
        st = self.steps[seg.index]
        before, jump = st[0], st[3] - st[2]
        sign = 1.0 if not math.isfinite(jump) or jump >= 0.0 else -1.0
        if math.isnan(st[4]) or sign * (row[1] - before) > sign * (st[4] - before):
            st[4], st[5] = row[1], row[0]

    def _settle(self, seg: Segment, data: np.ndarray) -> None:
        e, s, dil, width = (float(x) for x in data[-1])
        self.segments[seg.index, :5] = [e - WINDOW, e, s, dil, width]
        if seg.index == 0:
            return
        st = self.steps[seg.index]
        before = st[1]
        target = before + DILATION_FRACTION * (dil - before)
        moved = (data[:, 2] - target) * np.sign(dil - before) >= 0.0
        if dil != before and moved.any():  # interpolated linearly between the samples around it
            j = int(np.argmax(moved))
            e0, d0 = (float(data[j - 1, 0]), float(data[j - 1, 2])) if j > 0 else (seg.start, before)
            w = (target - d0) / (data[j, 2] - d0)  # (d0 is short of the target, data[j] is not)
            st[6] = e0 + w * (float(data[j, 0]) - e0) - seg.start

    def _close(self, index: int, row: list[float]) -> None:
        self.segments[index, 5:9] = row

    def step(self, sample: Sample) -> Signal:
        self._sample(sample)
        return None

    def frame(self, frame: Frame, sample: Sample) -> Signal:
        if self._ending is not None and self._ending == self.context.frame_segments[frame.index]:
            self.stopped_early(self._ending)  # the loop carried this frame: the segment was cut short
        self._sample(sample, force=True)
        segments = self.schedule.segments
        k = self.schedule.segment_at_time(sample.t).index
        if k + 1 < len(segments) and sample.t == segments[k + 1].t_start:  # the step's frame
            row = self.measures(sample)
            self._close(k, row)
            nxt = segments[k + 1]
            u = np.asarray(sample.state.u)
            self.steps[k + 1, :4] = [
                row[1],
                row[2],
                direct_stress(self.context, u, segments[k], sample.t),
                direct_stress(self.context, u, nxt, sample.t),
            ]
        return self._verdict(frame.index + 1)

    def stopped_early(self, index: int) -> None:
        """Segment ``index`` was cut short once settled (``numerics.stop_when_steady``)."""
        self.segments[index, SEGMENT_KEYS.index("stopped_when_steady")] = 1.0

    def finish(self, sample: Sample, status: dict[str, Any]) -> None:
        finished = status.get("status") == "finished"
        if finished and self._ending == len(self.schedule.segments) - 1:
            self.stopped_early(self._ending)  # the loop ended the run there
        k = self.schedule.segment_at_time(sample.t).index
        if math.isnan(self.segments[k, 5]) and finished:
            self._close(k, self.measures(sample))

    # -- report ----------------------------------------------------------------
    def summary(self) -> dict[str, Any] | None:
        if not self.bound:
            return None
        segs = self.schedule.segments
        by_segment = []
        for seg, row in zip(segs, self.segments, strict=True):
            values = dict(zip(SEGMENT_KEYS, row, strict=True))
            by_segment.append(
                {
                    **seg.describe(),
                    "settled": math.isfinite(values["settled_strain"]),
                    **{k: _opt(v) for k, v in values.items() if k != "stopped_when_steady"},
                    "stopped_when_steady": bool(values["stopped_when_steady"]),
                }
            )
        steps = []
        for k in range(1, len(segs)):
            old, new, st = segs[k - 1], segs[k], dict(zip(STEP_KEYS, self.steps[k], strict=True))
            log_ratio = math.log(new.q_b / old.q_b) if new.q_b != old.q_b else math.nan
            jump = st["direct_after"] - st["direct_before"]
            change = self.segments[k, 2] - self.segments[k - 1, 2]
            steps.append(
                {
                    "strain": new.start,
                    "segment": k,
                    "changed": list(new.changed),
                    "q_before": old.q_b,
                    "q_after": new.q_b,
                    **{key: _opt(v) for key, v in st.items()},
                    "stress_jump": _opt(jump),
                    "a": _opt(jump / log_ratio) if math.isfinite(log_ratio) else None,
                    "stress_settled_change": _opt(change),
                    "a_minus_b": _opt(change / log_ratio) if math.isfinite(log_ratio) else None,
                    "dilation_settled_change": _opt(self.segments[k, 3] - self.segments[k - 1, 3]),
                }
            )
        return {
            "criterion": {
                "quantities": ["stress", "dilation", "band_width"],
                "window_strain": WINDOW,
                "tolerance_per_strain": TOLERANCE,
                "stress_floor": STRESS_FLOOR,
                "dilation_floor": DILATION_FLOOR,
                "band_width_floor": self.width_floor,
                "dilation_fraction": DILATION_FRACTION,
            },
            "stop_when_steady": self.schedule.stop_when_steady,
            "by_segment": by_segment,
            "steps": steps,
        }
