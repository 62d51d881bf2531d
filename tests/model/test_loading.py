"""The loading: the stress row of the layer and the stress that solves it.

Problems (``shearband.model.loading``; ``docs/model.md``, "Loading"):

* the row is ``scale (q_b - <q>)`` with (mass, scale) = (1, mu) for elastic
  and (0, 1) for rigid loading;
* elastic: the stress of a backward-Euler step at fixed chi solves
  ``g(s) = (s - s_old) - h (mu (q_b - <q(s, chi)>) + extra) = 0``; it must
  agree with an independent root (Brent's method on g to 1e-16) to 1e-14,
  from guesses far from the root (-5 .. 1e3);
* rigid: the stress carries ``<q(s, chi)> = q_b + extra`` to 1e-13 relative
  from the same guesses, also on a jammed-at-low-stress layer (rho = 0:
  q = 0 for s < s0, where g is flat) and for a reversed drive (q_b < 0);
* rigid loading cannot carry more than the capacity ``<2 eps0 C0 Lambda>``:
  asking for it raises StepFailed with a message that names q_b and the
  capacity;
* ``make_loading`` builds each mode and refuses an unknown one, naming the
  known modes.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from shearband.errors import StepFailed
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import LOADINGS, ElasticLoading, RigidLoading, make_loading
from shearband.physics.params import make_parameters
from shearband.physics.rheology import local_state, max_plastic_rate

SAND = make_parameters("sand", "off")
TAPPED = make_parameters("sand", "on")
GRID = Grid(20.0, 16)
CHI = 0.1 + 0.12 * np.exp(-((GRID.centres - 8.0) ** 2) / 8.0)
Q_B = 1e-3
GUESSES = [-5.0, 0.0, 0.1, 0.45, 10.0, 1e3]


def mean_q(s: float, chi: np.ndarray = CHI, p=SAND) -> float:
    return float(np.mean(local_state(s, chi, p).q))


def test_mass_scale_and_stress_rate_of_each_loading():
    """Elastic: mass 1, row ``mu (q_b - <q>)``; rigid: mass 0, row ``q_b - <q>``."""
    el, rg = ElasticLoading(Q_B, 250.0), RigidLoading(Q_B)
    assert (el.mass, el.scale) == (1.0, 250.0)
    assert (rg.mass, rg.scale) == (0.0, 1.0)
    for q in (0.0, 3e-4, Q_B, 5e-3):
        assert el.stress_rate(q) == pytest.approx(250.0 * (Q_B - q), rel=1e-15, abs=1e-18)
        assert rg.stress_rate(q) == pytest.approx(Q_B - q, rel=1e-15, abs=1e-18)
    assert el.stress_rate(Q_B) == 0.0 == rg.stress_rate(Q_B)


@pytest.mark.parametrize("extra", [0.0, 2e-4], ids=["plain", "forced"])
@pytest.mark.parametrize("guess", GUESSES)
def test_elastic_stress_is_the_root_of_the_backward_euler_row(guess, extra):
    """``stress`` returns the root of g(s) = (s - s_old) - h (mu (q_b - <q>) + extra) to 1e-14.

    The reference root is Brent's method on the same g between 0.3 and 0.6
    (g < 0 at 0.3, > 0 at 0.6), to xtol 1e-16.
    """
    el = ElasticLoading(Q_B, 300.0)
    s_old, h = 0.45, 0.5

    def g(s: float) -> float:
        return (s - s_old) - h * (300.0 * (Q_B - mean_q(s)) + extra)

    reference = brentq(g, 0.3, 0.6, xtol=1e-16, rtol=4 * np.finfo(float).eps)
    s = el.stress(CHI, SAND, s_old, guess, h, extra)
    assert s == pytest.approx(reference, abs=1e-14)
    assert abs(g(s)) < 1e-14


@pytest.mark.parametrize("extra", [0.0, 2e-4], ids=["plain", "forced"])
@pytest.mark.parametrize("guess", GUESSES)
def test_rigid_stress_carries_the_nominal_rate(guess, extra):
    """``carried_stress`` gives ``<q(s, chi)> = q_b + extra`` to 1e-13 relative from any guess."""
    s = RigidLoading(Q_B).carried_stress(CHI, SAND, guess, extra)
    assert mean_q(s) == pytest.approx(Q_B + extra, rel=1e-13)


@pytest.mark.parametrize("guess", [-5.0, 0.0, 0.2, 0.39, 1e3])
def test_rigid_stress_from_the_jammed_range(guess):
    """rho = 0: q = 0 for every s < s0 = 0.4, so g is flat there; the root (above yield) is still found."""
    assert mean_q(0.39) == 0.0
    s = RigidLoading(1e-4).carried_stress(CHI, SAND, guess)
    assert s > SAND.s0
    assert mean_q(s) == pytest.approx(1e-4, rel=1e-13)


def test_rigid_stress_for_a_reversed_drive():
    """The rheology is odd in s: q_b < 0 is carried by the opposite stress."""
    forward = RigidLoading(Q_B).carried_stress(CHI, TAPPED, 0.3)
    backward = RigidLoading(-Q_B).carried_stress(CHI, TAPPED, 0.3)
    assert backward == pytest.approx(-forward, rel=1e-13)
    assert mean_q(backward, p=TAPPED) == pytest.approx(-Q_B, rel=1e-13)


def test_rigid_stress_does_not_depend_on_the_step():
    """The rigid row is algebraic: the layer's implicit stress is the carried one whatever h is."""
    model = LayerModel(SAND, GRID, RigidLoading(Q_B))
    carried = model.loading.carried_stress(CHI, SAND, 0.45)
    for h in (1e-3, 1.0, 1e3):
        assert model.stress_of_step(CHI, 0.2, 0.45, h, 0.0) == pytest.approx(carried, abs=1e-15)


@pytest.mark.parametrize("extra", [0.0, 0.0105], ids=["q_b", "forced"])
def test_rigid_loading_beyond_capacity_fails_with_a_clear_message(extra):
    """Asking for <q> >= <2 eps0 C0 Lambda> raises StepFailed naming the rate and the capacity."""
    rg = RigidLoading(0.02 - extra)
    cap = float(np.mean(max_plastic_rate(CHI, SAND)))
    assert rg.capacity(CHI, SAND) == pytest.approx(cap, rel=1e-15)
    assert rg.q_b + extra > cap > Q_B  # the nominal 1e-3 fits, 2e-2 does not
    with pytest.raises(StepFailed) as info:
        rg.carried_stress(CHI, SAND, 0.45, extra)
    message = str(info.value)
    assert "rigid loading cannot carry" in message and f"{rg.q_b + extra:.4g}" in message
    assert f"{cap:.4g}" in message
    if extra == 0.0:
        with pytest.raises(StepFailed, match="saturates"):
            rg.check(CHI, SAND)
    RigidLoading(Q_B).check(CHI, SAND)  # below capacity: no complaint


def test_elastic_loading_has_no_capacity_check():
    """The elastic row is an ODE: any q_b is allowed (the stress just keeps rising)."""
    ElasticLoading(1.0, 300.0).check(CHI, SAND)


def test_make_loading_builds_each_mode_and_refuses_others():
    """``make_loading`` returns the named loading with its values; an unknown mode names the known ones."""
    el = make_loading("elastic", 2e-3, 150.0)
    assert isinstance(el, ElasticLoading) and (el.q_b, el.mu) == (2e-3, 150.0)
    rg = make_loading("rigid", 2e-3)
    assert isinstance(rg, RigidLoading) and rg.q_b == 2e-3
    assert set(LOADINGS) == {"elastic", "rigid"}
    with pytest.raises(ValueError) as info:
        make_loading("plastic", 1e-3)
    assert "'plastic'" in str(info.value) and "elastic" in str(info.value) and "rigid" in str(info.value)


def test_make_loading_builds_from_the_loadings_table(monkeypatch):
    """A mode added to ``LOADINGS`` is built by ``make_loading`` (the table is the one list of drives);
    elastic without ``mu`` takes the class default, rigid ignores ``mu``."""
    from dataclasses import dataclass

    from shearband.model import loading

    @dataclass(frozen=True)
    class Stiff(ElasticLoading):
        name = "stiff"

    monkeypatch.setitem(loading.LOADINGS, "stiff", Stiff)
    built = make_loading("stiff", 1e-3, 7.0)
    assert type(built) is Stiff and (built.q_b, built.mu) == (1e-3, 7.0)
    assert make_loading("elastic", 1e-3).mu == ElasticLoading.mu
    assert make_loading("rigid", 1e-3, 7.0) == RigidLoading(1e-3)


def test_one_hook_checks_that_a_layer_can_carry_the_rate():
    """``check`` (with the row's forcing as ``extra``) is the only capacity hook: rigid refuses a target
    at or above the capacity, elastic never."""
    rigid = RigidLoading(1e-3)
    capacity = rigid.capacity(CHI, SAND)
    rigid.check(CHI, SAND, extra=0.5 * capacity - 1e-3)
    with pytest.raises(StepFailed):
        rigid.check(CHI, SAND, extra=capacity)
    assert not hasattr(rigid, "check_target")


def test_layer_refuses_a_loading_that_is_not_a_loading():
    """``LayerModel`` takes a Loading object, not a mode string."""
    with pytest.raises(TypeError, match="loading must be a Loading"):
        LayerModel(SAND, GRID, "elastic")
