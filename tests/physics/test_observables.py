"""Band observables on hand-made profiles whose answers are known by hand.

Cells of width dy = 1 (centres 0.5, 1.5, ...) unless stated.  Expected
values are worked out in each docstring from the definitions in
docs/model.md ("Band observables").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shearband.physics.homogeneous import steady_state
from shearband.physics.observables import (
    BAND_MEASURES,
    CONTRAST_UNBOUNDED,
    MISSING_COLUMNS,
    THEORY_COLUMNS,
    band_margin,
    band_observables,
    finite_or_missing,
    frame_observables,
    half_maximum_region,
)
from shearband.physics.params import make_parameters
from shearband.physics.theory_table import ACCURACY

SAND = make_parameters("sand", "off")


def cells(n: int, dy: float = 1.0) -> np.ndarray:
    return (np.arange(n) + 0.5) * dy


def observe(q, chi=None, v=None, dy: float = 1.0):
    q = np.asarray(q, dtype=float)
    chi = np.linspace(0.1, 0.3, q.size) if chi is None else np.asarray(chi, float)
    v = np.linspace(0.8, 0.9, q.size) if v is None else np.asarray(v, float)
    return band_observables(cells(q.size, dy), dy, chi, q, v)


def test_top_hat():
    """q = 1e-2 on cells 5..9 of 20, 1e-4 elsewhere.

    The half-maximum level (1e-2 + 1e-4)/2 lies midway between the centres
    on either side of each jump, i.e. on the faces y = 5 and y = 10:
    width 5, centre 7.5, contrast 100.  Inside: rate 1e-2, chi and v the
    means of cells 5..9; flow fraction 5e-2 / (5e-2 + 15e-4).
    """
    q = np.full(20, 1e-4)
    q[5:10] = 1e-2
    chi = np.linspace(0.1, 0.3, 20)
    v = np.linspace(0.8, 0.9, 20)
    obs = observe(q, chi, v)
    assert obs["band_width"] == pytest.approx(5.0, rel=1e-14)
    assert obs["band_center"] == pytest.approx(7.5, rel=1e-14)
    assert obs["band_contrast"] == pytest.approx(100.0, rel=1e-14)
    assert obs["band_rate"] == pytest.approx(1e-2, rel=1e-14)
    assert obs["band_chi"] == pytest.approx(chi[5:10].mean(), rel=1e-14)
    assert obs["band_v"] == pytest.approx(v[5:10].mean(), rel=1e-14)
    assert obs["band_flow_fraction"] == pytest.approx(5e-2 / (5e-2 + 15e-4), rel=1e-14)
    assert obs["mean_chi"] == pytest.approx(chi.mean(), rel=1e-14)
    # participation width (sum q)^2 / sum q^2 with dy = 1
    assert obs["participation_width"] == pytest.approx((5e-2 + 15e-4) ** 2 / (5e-4 + 15e-8), rel=1e-12)


def test_linear_ramp_edges_are_interpolated():
    """q = [1, 1, 1, 1.5, 4, 6, 6, 6, 4, 1.5, 1, 1]: level h = 1 + 5/2 = 3.5.

    Left edge between y = 3.5 (q = 1.5) and y = 4.5 (q = 4):
    3.5 + (3.5 - 1.5)/(4 - 1.5) = 4.3.  Right edge between y = 8.5 (q = 4)
    and y = 9.5 (q = 1.5): 8.5 + (3.5 - 4)/(1.5 - 4) = 8.7.  Width 4.4,
    centre 6.5; the region holds cells 4..8, rate (4 + 6 + 6 + 6 + 4)/5.
    """
    q = [1, 1, 1, 1.5, 4, 6, 6, 6, 4, 1.5, 1, 1]
    region = half_maximum_region(cells(12), 1.0, np.array(q, float))
    assert region.intervals[0] == pytest.approx((4.3, 8.7), rel=1e-14)
    obs = observe(q)
    assert obs["band_width"] == pytest.approx(4.4, rel=1e-13)
    assert obs["band_center"] == pytest.approx(6.5, rel=1e-14)
    assert obs["band_rate"] == pytest.approx(26.0 / 5.0, rel=1e-14)


def test_band_at_the_wall():
    """q = 1 on cells 0..2 of 10, 0.01 elsewhere: the region reaches the wall y = 0.

    Left edge: the wall; right edge the face y = 3.  Width 3, centre 1.5.
    The mirror profile gives the mirror band (edges 7 and 10).
    """
    q = np.full(10, 0.01)
    q[:3] = 1.0
    obs = observe(q)
    assert obs["band_width"] == pytest.approx(3.0, rel=1e-14)
    assert obs["band_center"] == pytest.approx(1.5, rel=1e-14)
    mirror = observe(q[::-1])
    assert mirror["band_width"] == pytest.approx(3.0, rel=1e-14)
    assert mirror["band_center"] == pytest.approx(8.5, rel=1e-14)


def test_jammed_bulk_has_unbounded_contrast():
    """q = 0 outside the band (rho = 0 below yield): contrast is the finite stand-in for inf."""
    q = np.zeros(10)
    q[4:6] = 1e-3
    obs = observe(q)
    assert obs["band_contrast"] == CONTRAST_UNBOUNDED
    assert math.isfinite(obs["band_contrast"])
    assert obs["band_width"] == pytest.approx(2.0)
    assert obs["band_flow_fraction"] == 1.0
    assert band_margin(0.0, 1e-3) == 1.0


@pytest.mark.parametrize("q", [np.full(16, 3e-3), np.linspace(1.0, 1.9, 16)], ids=["uniform", "contrast-1.9"])
def test_flow_without_a_band_has_no_band_measures(q):
    """Uniform flow (contrast 1) or contrast 1.9 < 2: no band (``band`` false), every band
    measure missing (NaN), band_count 0; contrast, participation width and mean chi defined."""
    obs = observe(q)
    assert obs["band"] is False
    assert obs["band_contrast"] == pytest.approx(q.max() / q.min())
    for key in BAND_MEASURES:
        assert math.isnan(obs[key]), key
    assert obs["band_count"] == 0
    assert obs["participation_width"] == pytest.approx(16.0 * q.mean() ** 2 / np.mean(q * q))
    assert obs["mean_chi"] == pytest.approx(0.2)
    assert finite_or_missing(obs)
    assert band_margin(q.min(), q.max()) < 0.0


def test_contrast_two_is_a_band():
    """Contrast exactly 2 is a band (>= 2); the margin is zero there."""
    q = np.full(10, 1.0)
    q[4:6] = 2.0
    obs = observe(q)
    assert obs["band"] is True and obs["band_count"] == 1
    assert obs["band_width"] == pytest.approx(2.0)
    assert band_margin(1.0, 2.0) == 0.0


def test_nothing_flowing():
    """q = 0 everywhere (frame 0 of a run at rest): no band, its measures missing, participation
    width and contrast undefined (NaN), mean chi the layer's."""
    chi = np.linspace(0.1, 0.2, 8)
    v = np.linspace(0.8, 0.85, 8)
    obs = observe(np.zeros(8), chi, v, dy=0.5)
    assert obs["band"] is False and obs["band_count"] == 0
    assert all(math.isnan(obs[k]) for k in BAND_MEASURES)
    assert math.isnan(obs["participation_width"]) and math.isnan(obs["band_contrast"])
    assert finite_or_missing(obs)
    assert obs["mean_chi"] == pytest.approx(chi.mean())
    assert band_margin(0.0, 0.0) == -1.0


def test_two_bands():
    """Bands on cells 2..3 (q = 1) and 10..12 (q = 0.8), background 0.01 on 16 cells.

    Level 0.505.  First piece: faces 2 and 4 (midway, since the jump is
    symmetric about the level up to the background: edges interpolated as
    2 - (...)); computed: left 1.5 + (0.505 - 0.01)/(0.99) = 2.0, right
    3.5 + (0.505 - 1)/(0.01 - 1) = 4.0.  Second: left 9.5 + 0.495/0.79,
    right 12.5 + (0.505 - 0.8)/(0.01 - 0.8).  Width: the sum; centre: the
    first piece's midpoint 3.0 (it holds q_max).
    """
    q = np.full(16, 0.01)
    q[2:4] = 1.0
    q[10:13] = 0.8
    obs = observe(q)
    second = (12.5 + 0.295 / 0.79) - (9.5 + 0.495 / 0.79)
    assert obs["band_width"] == pytest.approx(2.0 + second, rel=1e-13)
    assert obs["band_center"] == pytest.approx(3.0, rel=1e-14)
    assert obs["band_rate"] == pytest.approx((2 * 1.0 + 3 * 0.8) / 5, rel=1e-14)


def test_gaussian_width_converges_at_second_order():
    """A Gaussian q = exp(-(y - L/2)^2 / 2 w^2) on L = 20, w = 1.5, N = 20 .. 320.

    Exact half-maximum width (background exp(-(L/2)^2/2w^2) ~ 2e-10 is
    negligible): 2 sqrt(2 ln 2) w.  Linear interpolation of the edges and
    the sampled maximum are both O(dy^2).  Where an edge falls relative to
    the cell centres changes with N, so the pairwise orders scatter (2.41,
    1.75, 2.02, 2.08, 2.30 measured; fitted 2.07); the least-squares order over N = 20 .. 640
    is 2 +- 0.1 and err / dy^2 stays within a factor 3.
    """
    length, w = 20.0, 1.5
    exact = 2.0 * math.sqrt(2.0 * math.log(2.0)) * w
    h, err = [], []
    for n in (20, 40, 80, 160, 320, 640):
        dy = length / n
        y = cells(n, dy)
        q = np.exp(-((y - length / 2) ** 2) / (2 * w * w))
        width = band_observables(y, dy, np.full(n, 0.2), q, np.ones(n))["band_width"]
        h.append(dy)
        err.append(abs(width - exact))
    order = np.polyfit(np.log(h), np.log(err), 1)[0]
    print(f"pairwise orders {np.diff(np.log(err)) / np.diff(np.log(h))}, fitted {order:.3f}")
    assert abs(order - 2.0) < 0.1, order
    scaled = np.array(err) / np.array(h) ** 2
    assert scaled.max() / scaled.min() < 3.0, scaled


def test_frame_observables_theory_at_the_band_rate():
    """hom_*_qband is the steady state at band_rate (the table's, within its ACCURACY of the
    root search), missing (NaN) where there is none.

    A top-hat of rate 1e-2 (inside (0, q0)): the sand steady state at 1e-2.
    Nothing flowing (no band), uniform flow (no band) and a band faster than
    q0 = 2: NaN.  Every value is finite but in the missing-value columns,
    the keys come in the documented order, and dilation is sum (v - v_initial) dy.
    """
    n, dy = 20, 0.5
    y = cells(n, dy)
    q = np.full(n, 1e-4)
    q[8:12] = 1e-2
    chi = np.full(n, 0.2)
    v, v0 = np.full(n, 0.9), np.full(n, 0.85)
    obs = frame_observables(y, dy, chi, q, v, v0, 0.5, SAND)
    assert list(obs) == [
        "band",
        "band_width",
        "participation_width",
        "band_contrast",
        "band_flow_fraction",
        "band_rate",
        "band_center",
        "band_chi",
        "band_v",
        "mean_chi",
        "band_extent",
        "band_count",
        "dilation",
        "hom_chi_qband",
        "hom_s_qband",
        "hom_v_qband",
    ]
    ss = steady_state(1e-2, SAND)
    assert (obs["hom_chi_qband"], obs["hom_s_qband"], obs["hom_v_qband"]) == pytest.approx(
        (ss.chi_ss, ss.s_over_p, ss.v_over_v0), rel=ACCURACY
    )
    assert obs["dilation"] == pytest.approx(0.05 * n * dy, rel=1e-12)
    assert all(math.isfinite(x) for x in obs.values())
    fast = np.full(n, 3.0)
    fast[:4] = 1.0
    for q_none in (np.zeros(n), np.full(n, 1e-2), fast):
        obs = frame_observables(y, dy, chi, q_none, v, v0, 0.5, SAND)
        assert all(math.isnan(obs[k]) for k in THEORY_COLUMNS)
        assert finite_or_missing(obs)
    assert obs["band"] is True and obs["band_rate"] == 3.0  # (a band, faster than q0)
    without = frame_observables(y, dy, chi, q, v, v0, 0.5)  # (no parameters: no theory)
    assert without["band"] is True and all(math.isnan(without[k]) for k in THEORY_COLUMNS)


def test_missing_values_only_in_the_missing_columns():
    """finite_or_missing accepts NaN in MISSING_COLUMNS only, never inf; MISSING_COLUMNS are
    the band measures, the theory at band_rate and the measures undefined at rest."""
    assert MISSING_COLUMNS == set(BAND_MEASURES) | set(THEORY_COLUMNS) | {"band_contrast", "participation_width"}
    obs = observe(np.full(6, 1e-3))
    assert finite_or_missing(obs)
    for key in ("mean_chi", "dilation", "band_count"):
        assert not finite_or_missing({**obs, key: math.nan}), key
    assert not finite_or_missing({**obs, "band_width": math.inf})
    assert finite_or_missing({**obs, "band_width": 2.0})


# --- flow that underflows ------------------------------------------------------------------
@pytest.mark.parametrize("scale", [1e-150, 1e-200, 1e-300, 1e-305])
def test_flow_that_underflows_has_the_band_of_its_shape(scale):
    """A profile scaled down until q^2 underflows (1e-150 .. 1e-305, the last with subnormal
    cells) has the band measures of the same profile at q ~ 1e-2: width, centre, contrast,
    participation width and flow fraction.  (Before, participation_width was 0/0 there and
    stopped the run.)  Rates and their theory scale with it."""
    q = np.full(20, 1e-4)
    q[5:10] = 1e-2
    q[10] = 3e-3
    ref = observe(q)
    obs = observe(q * scale)
    rel = 1e-14 if scale >= 1e-290 else 1e-9  # the cells at 1e-309 are subnormal
    for key in (
        "band_width",
        "band_center",
        "band_contrast",
        "participation_width",
        "band_flow_fraction",
        "band_chi",
        "band_v",
        "band_extent",
        "band_count",
    ):
        assert obs[key] == pytest.approx(ref[key], rel=rel), key
    assert obs["band_rate"] == pytest.approx(ref["band_rate"] * scale, rel=rel)


def test_uniform_flow_at_the_smallest_rates_is_not_a_band():
    """Uniform flow at 4e-205 (a tapped layer with rho = 1e-200 below yield) and at the smallest
    subnormal: no band (its measures missing), participation_width = L."""
    for rate in (4e-205, 5e-324):
        obs = observe(np.full(8, rate), dy=0.5)
        assert obs["band_contrast"] == 1.0 and obs["band"] is False
        assert math.isnan(obs["band_width"]) and obs["participation_width"] == 4.0
        assert math.isnan(obs["band_flow_fraction"]) and math.isnan(obs["band_rate"])


def test_theory_columns_below_the_slowest_rate_are_missing():
    """The homogeneous theory of a frame is solved for band_rate in [1e-300, q0); a slower band
    (subnormal flow) gets none (NaN), a band at 1e-300 gets the state at 1e-300."""
    y, chi, v = cells(4), np.full(4, 0.2), np.ones(4)
    q = np.array([1e-301, 1e-310, 1e-310, 1e-310])
    obs = frame_observables(y, 1.0, chi, q, v, v, 0.4, SAND)
    assert obs["band"] is True
    assert math.isnan(obs["hom_chi_qband"]) and math.isnan(obs["hom_s_qband"])
    obs = frame_observables(y, 1.0, chi, np.array([1e-300, 1e-300, 1e-303, 1e-303]), v, v, 0.4, SAND)
    assert obs["band_rate"] == 1e-300
    assert obs["hom_chi_qband"] == pytest.approx(steady_state(1e-300, SAND).chi_ss, rel=ACCURACY)
    assert obs["hom_chi_qband"] > SAND.chihat0


# --- the region's shape: band_count and band_extent ---------------------------------------
def test_two_bands_count_and_extent():
    """The two bands of test_two_bands: two pieces, extent from the first piece's left edge
    (2.0) to the second's right edge (12.5 + 0.295/0.79), core between them included."""
    q = np.full(16, 0.01)
    q[2:4] = 1.0
    q[10:13] = 0.8
    obs = observe(q)
    assert obs["band_count"] == 2 and isinstance(obs["band_count"], int)
    assert obs["band_extent"] == pytest.approx((12.5 + 0.295 / 0.79) - 2.0, rel=1e-13)
    assert obs["band_extent"] > obs["band_width"]


def test_band_split_around_a_jammed_core():
    """A split band: q = [0, 0, 0.4, 1, 1, 0.2, 0, 0.2, 1, 1, 0.4, 0, 0] (a jammed core at y = 6.5).

    Level 0.5.  Outer edges: left 2.5 + (0.5 - 0.4)/(1 - 0.4) = 2.5 + 1/6, right
    10.5 - 1/6 (the mirror); inner edges 4.5 + (0.5 - 1)/(0.2 - 1) = 5.125 and 7.875.
    Extent 8 - 1/3; width twice 5.125 - (2.5 + 1/6); count 2; contrast unbounded
    (q_min = 0); centre the first piece's midpoint (it holds q_max).
    """
    q = np.array([0, 0, 0.4, 1, 1, 0.2, 0, 0.2, 1, 1, 0.4, 0, 0], float)
    obs = observe(q)
    left, inner = 2.5 + 1.0 / 6.0, 5.125
    assert obs["band_count"] == 2 and isinstance(obs["band_count"], int)
    assert obs["band_extent"] == pytest.approx(8.0 - 1.0 / 3.0, rel=1e-14)
    assert obs["band_width"] == pytest.approx(2.0 * (inner - left), rel=1e-14)
    assert obs["band_center"] == pytest.approx(0.5 * (left + inner), rel=1e-14)
    assert obs["band_contrast"] == CONTRAST_UNBOUNDED


def test_a_dip_above_half_maximum_is_one_band():
    """Two peaks of 1 with a dip to 0.6 between them, background 0: the dip is above the level
    0.5, so one piece, count 1, extent = width = 7.125 - 2.875 (edges 2.5 + 0.3/0.8 and
    6.5 + 0.5/0.8).  The same peaks with a dip to 0.4 split: count 2, the same extent, and
    the width less the core between the inner edges 3.5 + 0.5/0.6 and 5.5 + 0.1/0.6."""
    q = np.array([0, 0, 0.2, 1, 0.6, 0.6, 1, 0.2, 0, 0], float)
    obs = observe(q)
    assert obs["band_count"] == 1
    assert obs["band_extent"] == obs["band_width"] == pytest.approx(4.25, rel=1e-14)
    q[4:6] = 0.4
    obs = observe(q)
    assert obs["band_count"] == 2
    assert obs["band_extent"] == pytest.approx(4.25, rel=1e-14)
    core = (5.5 + 0.1 / 0.6) - (3.5 + 0.5 / 0.6)  # inner edges, between the centres on either side
    assert obs["band_width"] == pytest.approx(4.25 - core, rel=1e-14)


def test_three_bands_and_bands_at_both_walls():
    """Pieces at both walls and one in the middle: count 3, extent L (the outer edges are the walls)."""
    q = np.full(12, 0.01)
    q[:2] = q[5:7] = q[10:] = 1.0
    obs = observe(q)
    assert obs["band_count"] == 3
    assert obs["band_extent"] == 12.0
    assert obs["band_width"] == pytest.approx(6.0, rel=1e-14)


def test_one_band_has_count_one_and_extent_its_width():
    """One band (the ramp of test_linear_ramp_edges_are_interpolated, a band at either wall,
    a top hat): count 1 and extent = width exactly."""
    wall = np.full(10, 0.01)
    wall[:3] = 1.0
    hat = np.full(20, 1e-4)
    hat[5:10] = 1e-2
    for q in ([1, 1, 1, 1.5, 4, 6, 6, 6, 4, 1.5, 1, 1], wall, wall[::-1], hat):
        obs = observe(q)
        assert obs["band_count"] == 1
        assert obs["band_extent"] == obs["band_width"] > 0.0


def test_no_band_and_no_flow_have_the_documented_shape():
    """Flowing without a band (uniform, contrast 1.9, two plateaus of contrast 1.9) and nothing
    flowing: band false, count 0, extent and width missing (NaN).  The half-maximum region
    itself is still the whole layer (flowing) or empty (at rest)."""
    y = cells(16, 0.5)
    for q in (np.full(16, 3e-3), np.linspace(1.0, 1.9, 16), np.r_[np.full(8, 1.9), np.full(8, 1.0)]):
        obs = observe(q, dy=0.5)
        assert obs["band"] is False and obs["band_count"] == 0
        assert math.isnan(obs["band_extent"]) and math.isnan(obs["band_width"])
        assert half_maximum_region(y, 0.5, q).width == 8.0
    obs = observe(np.zeros(16), dy=0.5)
    assert obs["band"] is False and obs["band_count"] == 0
    assert math.isnan(obs["band_extent"]) and math.isnan(obs["band_width"])
    assert half_maximum_region(y, 0.5, np.zeros(16)).width == 0.0
