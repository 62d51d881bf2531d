"""Band observables of one state, from the cell values of chi and q (docs/model.md, "Band observables").

Cells ``j`` have centres ``y_j`` and width ``dy``; ``q_max, q_min`` are the
extremes of ``|q|`` over the layer.

* **Band region**: the cells with ``|q| >= h = q_min + (q_max - q_min)/2``
  (half maximum).  Each edge of the region lies where the straight line
  between the two cell centres that straddle ``h`` reaches ``h``; an edge in
  the outermost cell is the wall.  ``band_width`` is the region's length.
  Two or more separate bands: ``band_width`` is their total length,
  ``band_center`` the midpoint of the piece that holds ``q_max`` (the first
  such piece), and the means below are over all cells of the region.
* **Shape of the region**: ``band_count`` is the number of its pieces (runs
  of neighbouring cells above half maximum), ``band_extent`` the length from
  the left edge of its first piece to the right edge of its last (the same
  interpolated edges as ``band_width``).  One piece: ``band_extent =
  band_width``; a band split around a frozen core: ``band_count = 2`` and
  ``band_extent`` the width of the whole structure, core included.
* **A band exists** while ``band_contrast = q_max / q_min >= 2``: the
  boolean ``band``.  ``q_min = 0 < q_max`` (a layer jammed outside its band)
  gives ``band_contrast = CONTRAST_UNBOUNDED`` (1e300, a finite stand-in for
  inf); nothing flowing (``q_max = 0``, frame 0 of a run at rest) leaves
  ``band_contrast`` and ``participation_width`` undefined: NaN (no band).
* **No band** (``band`` false): the band's measures have no value, NaN
  (:data:`MISSING`; an empty cell in history.csv and sweep.csv, null in
  summary.json): ``band_width, band_extent, band_center, band_rate,
  band_chi, band_v, band_flow_fraction`` and the theory at ``band_rate``;
  ``band_count = 0``.  ``band_contrast`` and ``participation_width`` are
  defined in every state where something flows (:data:`UNDEFINED_AT_REST`),
  ``mean_chi`` and ``dilation`` in every state.  :data:`MISSING_COLUMNS`
  lists the columns that may hold NaN; no other observable may.

Every measure of the profile's shape (the region, its edges, the contrast,
the participation width, the flow fraction) is computed on ``|q| / q_max``,
so a layer whose flow underflows (``q^2`` below 1e-308, subnormal cells)
has the band of the same profile at ``q ~ 1``; only ``q = 0`` in every cell
is "nothing flows".

Other measures::

    participation_width = (sum |q| dy)^2 / sum q^2 dy      (NaN when nothing flows)
    band_flow_fraction  = sum_region |q| / sum |q|
    band_rate, band_chi, band_v = means of |q|, chi, V/V0 over the region's cells
    dilation            = sum (v - v_initial) dy             grain diameters

The homogeneous theory at the band's rate (``eq:X_ss2``, ``eq:q_s2``,
``eq:V4``): ``hom_chi_qband, hom_s_qband, hom_v_qband``, read from the
run's table of the steady state (:mod:`shearband.physics.theory_table`,
within its stated ``ACCURACY`` of the root search); NaN when there is no
band, when ``band_rate`` is outside ``[1e-300, q0)`` or when no stable
steady state exists there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import Parameters
from .theory_table import steady_table

#: band_contrast when q_min = 0 < q_max (a finite stand-in for infinity).
CONTRAST_UNBOUNDED = 1e300
#: A band exists while band_contrast >= this.
BAND_CONTRAST = 2.0
#: A value an observable does not have (no band, or no theory at band_rate).
MISSING = math.nan
#: The band's measures, which have no value while no band exists.
BAND_MEASURES = ("band_width", "band_flow_fraction", "band_rate", "band_center", "band_chi", "band_v", "band_extent")
#: The homogeneous theory at band_rate.
THEORY_COLUMNS = ("hom_chi_qband", "hom_s_qband", "hom_v_qband")
#: The measures of the profile's shape that have no value while nothing flows (q = 0 in every cell).
UNDEFINED_AT_REST = ("participation_width", "band_contrast")
#: The observables that may be missing (NaN); every other one is finite.
MISSING_COLUMNS = frozenset(BAND_MEASURES + THEORY_COLUMNS + UNDEFINED_AT_REST)


@dataclass(frozen=True)
class BandRegion:
    """The half-maximum region of one |q| profile.

    ``intervals`` are the region's pieces ``(left, right)`` in y, left to
    right (one empty piece at L/2 when nothing flows); ``inside`` marks its
    cells; ``peak`` is the index of the piece holding q_max.
    """

    q_min: float
    q_max: float
    contrast: float
    exists: bool
    inside: np.ndarray
    intervals: tuple[tuple[float, float], ...]
    peak: int

    @property
    def width(self) -> float:
        return float(sum(b - a for a, b in self.intervals))

    @property
    def extent(self) -> float:
        """Outer edge to outer edge: ``right`` of the last piece minus ``left`` of the first."""
        return float(self.intervals[-1][1] - self.intervals[0][0])

    @property
    def count(self) -> int:
        """The number of pieces: 0 when nothing flows, 1 when no band exists while the layer flows."""
        return len(self.intervals) if self.q_max > 0.0 else 0

    @property
    def center(self) -> float:
        a, b = self.intervals[self.peak]
        return 0.5 * (a + b)


def contrast(q_min: float, q_max: float) -> float:
    """``q_max / q_min``; ``CONTRAST_UNBOUNDED`` if ``q_min = 0 < q_max``; NaN (:data:`MISSING`) if
    nothing flows."""
    if q_max <= 0.0:
        return MISSING
    if q_min <= 0.0 or q_max >= q_min * CONTRAST_UNBOUNDED:
        return CONTRAST_UNBOUNDED
    return q_max / q_min


def band_margin(q_min: float, q_max: float) -> float:
    """``1 - 2 q_min / q_max``: >= 0 exactly where a band exists, in [-1, 1].

    Finite also where ``q_min = 0`` (margin 1), and -1 when nothing flows;
    run events interpolate it linearly between steps.
    """
    if q_max <= 0.0:
        return -1.0
    return 1.0 - 2.0 * q_min / q_max


def _edge(y0: float, q0: float, y1: float, q1: float, h: float) -> float:
    """Where the line from (y0, q0) to (y1, q1) reaches h (q0 and q1 on either side)."""
    return y0 + (h - q0) / (q1 - q0) * (y1 - y0)


def _relative(q: np.ndarray) -> tuple[np.ndarray, float]:
    """``|q| / q_max`` (in [0, 1], its largest entry 1) and ``q_max``; zeros when nothing flows.

    Every measure of the profile's shape is computed on this scaled profile,
    so that a layer flowing at any rate, down to the smallest subnormal, has
    the same band as the same profile at q ~ 1 (``q^2`` and the half-maximum
    level of the unscaled profile underflow below about 1e-154 and 1e-308).
    """
    a = np.abs(np.asarray(q, dtype=float))
    q_max = float(a.max())
    return (a / q_max if q_max > 0.0 else a), q_max


def half_maximum_region(y: np.ndarray, dy: float, q: np.ndarray) -> BandRegion:
    """The half-maximum region of ``|q|`` on cells centred at ``y`` (width ``dy``)."""
    a, q_max = _relative(q)
    n = a.size
    length = dy * n
    q_min = float(np.min(np.abs(q)))
    c = contrast(q_min, q_max)
    exists = q_max > 0.0 and c >= BAND_CONTRAST
    if q_max <= 0.0:
        return BandRegion(q_min, q_max, c, False, np.zeros(n, bool), ((0.5 * length, 0.5 * length),), 0)
    if not exists:
        return BandRegion(q_min, q_max, c, False, np.ones(n, bool), ((0.0, length),), 0)
    low = float(a.min())
    h = low + 0.5 * (1.0 - low)
    inside = a >= h
    starts = np.flatnonzero(inside & ~np.r_[False, inside[:-1]])
    ends = np.flatnonzero(inside & ~np.r_[inside[1:], False])
    intervals = []
    for i, j in zip(starts, ends):
        left = 0.0 if i == 0 else _edge(y[i - 1], a[i - 1], y[i], a[i], h)
        right = length if j == n - 1 else _edge(y[j], a[j], y[j + 1], a[j + 1], h)
        intervals.append((float(left), float(right)))
    top = int(np.argmax(a))
    peak = int(np.flatnonzero((starts <= top) & (ends >= top))[0])
    return BandRegion(q_min, q_max, c, True, inside, tuple(intervals), peak)


def participation_width(q: np.ndarray, dy: float) -> float:
    """``(sum |q| dy)^2 / sum q^2 dy``: L for uniform flow, NaN (:data:`MISSING`) when nothing flows.

    Computed on ``|q| / q_max`` (the ratio does not change), so that it stays
    defined when ``q^2`` underflows.
    """
    a, q_max = _relative(q)
    if q_max == 0.0:
        return MISSING
    return float(np.sum(a) ** 2 * dy / np.sum(a * a))


def dilation(v: np.ndarray, v_initial: np.ndarray, dy: float) -> float:
    """Change of layer thickness ``sum (v - v_initial) dy`` (grain diameters)."""
    return float(np.sum(v - v_initial) * dy)


def band_observables(y: np.ndarray, dy: float, chi: np.ndarray, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
    """The band's measures of one state (no theory): see the module docstring.

    Every value is a float except ``band`` (a bool) and ``band_count`` (an
    int); the :data:`BAND_MEASURES` are NaN while no band exists.
    """
    region = half_maximum_region(y, dy, q)
    obs: dict[str, float] = {"band": region.exists}  # (a bool: an int, to the type checker)
    obs.update(
        {
            "band_width": MISSING,
            "participation_width": participation_width(q, dy),
            "band_contrast": region.contrast,
            "band_flow_fraction": MISSING,
            "band_rate": MISSING,
            "band_center": MISSING,
            "band_chi": MISSING,
            "band_v": MISSING,
            "mean_chi": float(np.mean(chi)),
            "band_extent": MISSING,
            "band_count": region.count if region.exists else 0,
        }
    )
    if region.exists:
        cells = region.inside
        scaled, _ = _relative(q)
        rate, band_chi, band_v = (float(np.mean(x[cells])) for x in (np.abs(q), chi, v))
        obs.update(
            band_width=region.width,
            band_flow_fraction=float(np.sum(scaled[cells]) / np.sum(scaled)),
            band_rate=rate,
            band_center=region.center,
            band_chi=band_chi,
            band_v=band_v,
            band_extent=region.extent,
        )
    return obs


def theory_at(q: float, params: Parameters) -> tuple[float, float, float] | None:
    """``(chi_ss, s/p, V/V0)`` of the stable homogeneous steady state at ``q``, or None.

    Read from the table of ``params`` (:func:`~shearband.physics.theory_table.steady_table`,
    within its ``ACCURACY`` of :func:`~shearband.physics.homogeneous.steady_state`); None
    when ``q`` is outside ``[SLOWEST_RATE, q0)`` (1e-300) or no stable steady state exists.
    """
    if not math.isfinite(q):
        return None
    return steady_table(params)(float(q))


def frame_observables(
    y: np.ndarray,
    dy: float,
    chi: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    v_initial: np.ndarray,
    stress: float,
    params: Parameters | None = None,
) -> dict[str, float]:
    """Every observable of one frame, in the order of the history columns.

    ``stress`` is in the frame's own column; without ``params`` the theory
    columns are NaN (:data:`MISSING`), as they are where the theory has no value.
    """
    obs = band_observables(y, dy, chi, q, v)
    obs["dilation"] = dilation(v, v_initial, dy)
    theory = theory_at(obs["band_rate"], params) if params is not None else None
    chi_ss, s_ss, v_ss = theory if theory is not None else (MISSING,) * 3
    obs["hom_chi_qband"], obs["hom_s_qband"], obs["hom_v_qband"] = chi_ss, s_ss, v_ss
    return obs


def finite_or_missing(observables: dict[str, float]) -> bool:
    """Whether every observable is finite, NaN allowed in the :data:`MISSING_COLUMNS` only."""
    return all(
        math.isfinite(float(v)) or (k in MISSING_COLUMNS and math.isnan(float(v))) for k, v in observables.items()
    )
