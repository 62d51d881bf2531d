"""The band's life over a whole run, watched on every accepted step.

:class:`BandTracker` evaluates the state after every accepted step (not only
on frames) and reports, for ``summary.json["band"]`` (docs/model.md, "Band
observables", "Whole run"):

* ``peak_stress`` and ``peak_stress_strain``: the largest stress of any
  accepted step (and of the initial state) and its strain;
* ``band_start_strain``: the first strain at which a band exists
  (``band_contrast >= 2``); ``band_end_strain``: the first strain after the
  start at which it no longer exists (None if it lives to the end);
  ``band_lifetime_strain`` their difference (None while it lives);
  ``band_episodes``: how many times a band appeared;
* ``narrowest_band_width`` (and ``/L``) and ``narrowest_band_strain``, over
  the steps on which a band exists, with the band's measures at that step
  (``narrowest``: band_rate, band_chi, band_v, stress, dilation).

Crossings are interpolated linearly between the two steps that straddle
them, in the band margin ``1 - 2 q_min/q_max`` (zero where the contrast is
2, finite also where ``q_min = 0``; see
:func:`shearband.physics.observables.band_margin`); the peak and the
narrowest band are the extreme accepted steps.  A zero-D run (one cell) has
no band: its crossings stay None.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..physics.observables import band_observables
from .context import RunContext
from .context import Sample as StepSample
from .trackers import Entry, Tracker

#: the band's measures kept at its narrowest instant
NARROWEST_KEYS = ("band_width", "band_rate", "band_chi", "band_v", "stress", "dilation")


@dataclass
class Sample:
    """What the events need of one accepted step."""

    strain: float
    stress: float
    margin: float  # >= 0 iff a band exists
    width: float  # band_width


@dataclass
class BandEvents:
    """Event detection over a sequence of samples (pure: no model, no files)."""

    peak_stress: float = -math.inf
    peak_stress_strain: float = math.nan
    band_start_strain: float = math.nan
    band_end_strain: float = math.nan
    episodes: int = 0
    narrowest_width: float = math.inf
    narrowest_strain: float = math.nan
    narrowest: dict[str, float] = field(default_factory=lambda: {k: math.nan for k in NARROWEST_KEYS})
    last_strain: float = math.nan
    last_margin: float = math.nan

    def add(self, sample: Sample) -> bool:
        """Take one sample; returns whether it is the narrowest band so far."""
        if sample.stress > self.peak_stress:
            self.peak_stress, self.peak_stress_strain = sample.stress, sample.strain
        exists = sample.margin >= 0.0
        was = self.last_margin >= 0.0 if math.isfinite(self.last_margin) else False
        if exists and not was:
            self.episodes += 1
            if math.isnan(self.band_start_strain):
                self.band_start_strain = self._crossing(sample)
        elif was and not exists and math.isnan(self.band_end_strain):
            self.band_end_strain = self._crossing(sample)
        narrower = exists and sample.width < self.narrowest_width
        if narrower:
            self.narrowest_width, self.narrowest_strain = sample.width, sample.strain
        self.last_strain, self.last_margin = sample.strain, sample.margin
        return narrower

    def _crossing(self, sample: Sample) -> float:
        """Where the margin passes 0 on the line from the previous sample to ``sample``."""
        if not math.isfinite(self.last_margin):  # the first sample
            return sample.strain
        m0, m1 = self.last_margin, sample.margin
        if m1 == m0:
            return sample.strain
        return self.last_strain + (0.0 - m0) / (m1 - m0) * (sample.strain - self.last_strain)

    # -- resume ---------------------------------------------------------------
    _SCALARS = (
        "peak_stress",
        "peak_stress_strain",
        "band_start_strain",
        "band_end_strain",
        "narrowest_width",
        "narrowest_strain",
        "last_strain",
        "last_margin",
    )

    def arrays(self) -> dict[str, np.ndarray | float]:
        out: dict[str, np.ndarray | float] = {k: float(getattr(self, k)) for k in self._SCALARS}
        out["episodes"] = float(self.episodes)
        out["narrowest"] = np.array([self.narrowest[k] for k in NARROWEST_KEYS], dtype=float)
        return out

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any]) -> BandEvents:
        self = cls()
        for k in cls._SCALARS:
            setattr(self, k, float(arrays[k]))
        self.episodes = int(float(arrays["episodes"]))
        values = np.asarray(arrays["narrowest"], dtype=float).reshape(-1)
        self.narrowest = dict(zip(NARROWEST_KEYS, (float(x) for x in values)))
        return self

    def report(self, length: float) -> dict[str, Any]:
        """The section of ``summary.json`` (None for what never happened)."""

        def opt(x: float) -> float | None:
            return None if not math.isfinite(x) else float(x)

        start, end = opt(self.band_start_strain), opt(self.band_end_strain)
        width = opt(self.narrowest_width)
        return {
            "peak_stress": opt(self.peak_stress),
            "peak_stress_strain": opt(self.peak_stress_strain),
            "band_start_strain": start,
            "band_end_strain": end,
            "band_lifetime_strain": end - start if start is not None and end is not None else None,
            "band_episodes": self.episodes,
            "narrowest_band_width": width,
            "narrowest_band_width_over_L": width / length if width is not None else None,
            "narrowest_band_strain": opt(self.narrowest_strain),
            "narrowest": {k: opt(v) for k, v in self.narrowest.items()} if width is not None else None,
        }


class BandTracker(Tracker):
    """Band events of a run, from every accepted step (see the module docstring)."""

    name = "band"

    def __init__(self) -> None:
        self.events = BandEvents()
        self._restored = False
        self.length: float | None = None
        self.zero_d = False

    def start(self, context: RunContext, sample: StepSample, first: int) -> None:
        """Take the case; sample the first state unless a restore has already seen it."""
        self.grid = context.grid
        self.length = context.case.layer.width
        self.zero_d = context.grid.cells == 1
        if not self._restored:
            self.events = BandEvents()
            self.step(sample)

    def step(self, sample: StepSample) -> None:
        margin = -1.0 if self.zero_d else sample.band_margin  # one cell: uniform, never a band
        if self.events.add(Sample(sample.strain, sample.stress, margin, sample.band_width)):
            g = self.grid
            obs = band_observables(g.centres, g.dy, sample.chi, sample.q, sample.v)
            obs["stress"] = sample.stress
            obs["dilation"] = sample.dilation
            self.events.narrowest = {k: float(obs[k]) for k in NARROWEST_KEYS}

    def state_arrays(self) -> dict[str, np.ndarray | float]:
        arrays = self.events.arrays()
        arrays["length"] = math.nan if self.length is None else float(self.length)
        arrays["zero_d"] = float(self.zero_d)
        return arrays

    def state_spec(self, context: RunContext) -> dict[str, Entry]:
        """Every entry of :meth:`state_arrays`: the peak and the last sample seen (finite), the
        band's crossings and narrowest instant (NaN until they happen; the width +inf)."""
        strain = Entry(least=0.0)
        return {
            "peak_stress": Entry(),
            "peak_stress_strain": strain,
            "band_start_strain": Entry(missing=True, least=0.0),
            "band_end_strain": Entry(missing=True, least=0.0),
            "narrowest_width": Entry(infinite=True, least=0.0),
            "narrowest_strain": Entry(missing=True, least=0.0),
            "last_strain": strain,
            "last_margin": Entry(least=-1.0, most=1.0),
            "episodes": Entry(whole=True, least=0.0),
            "narrowest": Entry(shape=(len(NARROWEST_KEYS),), missing=True),
            "length": Entry(least=0.0),
            "zero_d": Entry(whole=True, least=0.0, most=1.0),
        }

    def restore(self, arrays: dict[str, Any]) -> None:
        """Take back :meth:`state_arrays`; arrays without them (a checkpoint
        written before the first step) leave the tracker to start afresh."""
        if "last_margin" not in arrays:
            return
        self.events = BandEvents.from_arrays(arrays)
        length = float(arrays.get("length", math.nan))
        self.length = length if math.isfinite(length) else self.length
        self.zero_d = bool(float(arrays.get("zero_d", 0.0)))
        self._restored = True

    def summary(self) -> dict[str, Any] | None:
        """``summary.json["band"]`` (None if the tracker never saw the case)."""
        if self.length is None:
            return None
        report = self.events.report(self.length)
        report["dimension"] = "0D" if self.zero_d else "1D"
        return report


def band_life_line(band: dict[str, Any] | None, final_strain: float) -> str:
    """The band's life at a glance, one line, from the ``band`` section of ``summary.json``."""
    if not band or band.get("dimension") == "0D":
        return "uniform layer (0D): no band"
    peak = band.get("peak_stress")
    peak_text = f"; peak s/p = {peak:.4g} at strain {band['peak_stress_strain']:.3g}" if peak is not None else ""
    start = band.get("band_start_strain")
    if start is None:
        return f"no band formed{peak_text}"
    end = band.get("band_end_strain")
    life = f"until strain {end:.3g}" if end is not None else f"still alive at strain {final_strain:.3g}"
    return (
        f"band from strain {start:.3g} {life}; narrowest W = {band['narrowest_band_width']:.3g} "
        f"({band['narrowest_band_width_over_L']:.3g} L) at strain {band['narrowest_band_strain']:.3g}"
        f"{peak_text}"
    )
