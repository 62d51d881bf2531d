"""The overburden ``p(y) = p_w [1 + G (L - y)/L]`` (docs/model.md, "Overburden").

* ``G = 0`` is the uniform model bit for bit: the rate, the Jacobian and the
  stress of a step equal (``==``) those of a layer that calls the physics
  functions with the wall stress directly (the model before the overburden
  existed), and so does a short run's whole history, on both backends.
* The scaling: a cell at depth is the paper's material at its own pressure.
  A uniform cell at the homogeneous steady state of a local rate ``q_loc``
  (``chi_ss``, ``s/p = s_ss``), placed at ``P = p/p_w`` under the wall stress
  ``P s_ss``, has no source (steady) and flows at ``sqrt(P) q_loc`` per tau_w.
* The profile and the case keys: ``P`` at the cell centres; ``layer.overburden``
  and ``experiment.gravity`` (``G = phi rho_G g L a / p``) refused together.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.case.validation import case_from_dict
from shearband.errors import InputError
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading, RigidLoading
from shearband.model.overburden import Overburden
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import make_parameters
from shearband.physics.rheology import LocalState, local_state
from shearband.physics.source import SourceTerms, chi_source
from shearband.solvers.registry import make_integrator

SAND = make_parameters("sand", "off")
GRID = Grid(20.0, 16)


class UniformLayer(LayerModel):
    """The layer as it was before the overburden: the physics at the wall stress itself."""

    def flow(self, s: float, chi: np.ndarray) -> LocalState:
        return local_state(s, chi, self.params)

    def source_terms(self, s: float, chi: np.ndarray) -> SourceTerms:
        src = chi_source(s, chi, self.params)
        if self.source_on:
            return src
        zero = np.zeros_like(chi)
        return SourceTerms(zero, zero, zero, src.chihat, src.local)

    def check(self, u: np.ndarray) -> None:
        if not np.all(np.isfinite(u)) or np.any(u[:-1] <= 0.0):
            super().check(u)
        self.loading.check(u[:-1], self.params)

    def stress_of_step(self, chi, s_old, s_guess, h, t):
        extra = float(self.forcing(t)[1]) if self.forcing is not None else 0.0
        return self.loading.stress(chi, self.params, s_old, s_guess, h if self.loading.mass else 1.0, extra)


def banded(grid: Grid) -> np.ndarray:
    return 0.1 + 0.12 * np.exp(-((grid.centres - 0.4 * grid.width) ** 2) / 8.0)


@pytest.mark.parametrize("tapping", ["off", "on"])
@pytest.mark.parametrize("loading", [ElasticLoading(1e-3, 300.0), RigidLoading(1e-3)], ids=["elastic", "rigid"])
def test_zero_overburden_is_the_uniform_model_bit_for_bit(tapping, loading):
    p = make_parameters("sand", tapping)
    new = LayerModel(p, GRID, loading, c0=1.3, ell=2.0, overburden=0.0)
    old = UniformLayer(p, GRID, loading, c0=1.3, ell=2.0)
    chi = banded(GRID)
    u = np.append(chi, 0.46)
    assert np.array_equal(new.rate(u, 0.0), old.rate(u, 0.0))
    (f_new, j_new), (f_old, j_old) = new.rate_and_jacobian(u, 0.0), old.rate_and_jacobian(u, 0.0)
    assert np.array_equal(f_new, f_old)
    for name in ("lower", "diag", "upper", "column", "row"):
        assert np.array_equal(getattr(j_new, name), getattr(j_old, name)), name
    assert j_new.corner == j_old.corner
    assert new.stress_of_step(chi, 0.46, 0.46, 0.1, 0.0) == old.stress_of_step(chi, 0.46, 0.46, 0.1, 0.0)


@pytest.mark.parametrize(
    "backend, stepper",
    [("native", "rodas4p"), ("native", "bdf2"), pytest.param("fipy", "bdf2", marks=pytest.mark.slow)],
)
def test_zero_overburden_runs_the_same_history(backend, stepper):
    """A short run from a seeded compact layer: every accepted step's ``t`` and ``u`` identical."""
    grid = Grid(20.0, 20)
    chi = 0.1 + 0.1 * np.exp(-((grid.centres - 10.0) ** 2) / 8.0)
    histories = []
    for cls, kw in ((LayerModel, {"overburden": 0.0}), (UniformLayer, {})):
        model = cls(SAND, grid, ElasticLoading(1e-3, 300.0), **kw)
        integrator = make_integrator(backend, stepper, model)
        state = integrator.initial_state(0.0, np.append(chi, 0.0), 1e-2)
        steps: list[tuple[float, np.ndarray]] = []
        integrator.advance_to(state, 60.0, lambda st, steps=steps: steps.append((st.t, st.u.copy())))
        histories.append(steps)
    assert len(histories[0]) == len(histories[1]) > 10
    for (t_new, u_new), (t_old, u_old) in zip(*histories, strict=True):
        assert t_new == t_old and np.array_equal(u_new, u_old)


def test_the_profile_at_the_cell_centres():
    ob = Overburden.across(GRID, 2.0)
    y = GRID.centres
    np.testing.assert_allclose(ob.ratio, 1.0 + 2.0 * (20.0 - y) / 20.0, rtol=1e-15)
    assert ob.ratio[-1] == pytest.approx(1.0 + 2.0 * 0.625 / 20.0) and ob.ratio[0] > ob.ratio[-1]
    np.testing.assert_array_equal(ob.root, np.sqrt(ob.ratio))
    assert np.all(Overburden.across(GRID, 0.0).ratio == 1.0)
    for bad in (-1e-3, 1.1e3, np.inf, np.nan):
        with pytest.raises(ValueError):
            Overburden.across(GRID, bad)


@pytest.mark.parametrize("scene", [("sand", "off"), ("sand", "on"), ("glass", "off")])
@pytest.mark.parametrize("q_loc", [1e-4, 1e-2])
def test_a_cell_at_depth_is_the_material_at_its_own_pressure(scene, q_loc):
    """At ``P = p/p_w``: wall stress ``P s_ss(q_loc)`` and ``chi_ss(q_loc)`` give no source
    and the rate ``sqrt(P) q_loc`` in units of 1/tau_w (the homogeneous theory in local units)."""
    p = make_parameters(*scene)
    ss = steady_state(q_loc, p)
    grid = Grid(10.0, 5)
    ob = Overburden.across(grid, 3.0)
    for i, ratio in enumerate(ob.ratio):
        chi = np.full(grid.cells, ss.chi_ss)
        s = ratio * ss.s_over_p
        flow = ob.flow(s, chi, p)
        assert flow.q[i] == pytest.approx(np.sqrt(ratio) * q_loc, rel=1e-9)
        src = ob.source(s, chi, p)
        heating = np.sqrt(ratio) * s / ratio * q_loc / p.s0  # the plastic work per tau_w, sqrt(P) s_loc q / s0
        assert abs(src.value[i]) < 1e-7 * heating
        assert src.chihat[i] == pytest.approx(ss.chihat, rel=1e-12)
    # the other cells, at other pressures under the same wall stress, are not steady
    s = ob.ratio[0] * ss.s_over_p
    assert np.all(np.abs(ob.source(s, np.full(grid.cells, ss.chi_ss), p).value[1:]) > 1e-3 * q_loc)


def test_the_deeper_layer_is_stronger():
    """Under one wall stress a uniform layer flows fastest at the moving wall (lowest pressure),
    and jams below the depth where ``s/P`` falls under the yield stress (rho = 0)."""
    model = LayerModel(SAND, GRID, ElasticLoading(1e-3), overburden=0.5)
    chi = np.full(GRID.cells, 0.2)
    q = model.flow(0.5, chi).q
    assert np.all(np.diff(q[q > 0.0]) > 0.0) and q[0] == 0.0 < q[-1]


# --- the case keys ----------------------------------------------------------------------
def case(**sections):
    base = {"layer": {"width": 50.0, "cells": 50}, "loading": {"q": 1e-3, "strain": 0.1}}
    for name, table in sections.items():
        merged = {**base.get(name, {}), **table}
        base[name] = {k: v for k, v in merged.items() if v is not None}
    return case_from_dict(base)


def test_overburden_key_defaults_to_zero_and_resolves():
    assert case().layer.overburden == 0.0
    assert "overburden" not in case().raw["layer"]  # a case without it keeps its fingerprint
    c = case(layer={"overburden": 2.5})
    assert c.layer.overburden == 2.5 and c.raw["layer"]["overburden"] == 2.5
    assert c.effective_cells == 50  # a uniform layer under an overburden is not uniform
    assert case().effective_cells == 1


@pytest.mark.parametrize("value", [-0.1, 1001.0, float("inf"), "1", True])
def test_a_bad_overburden_is_refused(value):
    with pytest.raises(InputError, match="layer.overburden"):
        case(layer={"overburden": value})


def test_gravity_gives_the_overburden():
    """G = phi rho_G g L a / p: 0.6 * 1600 * 9.81 * (50 * 350e-6) / 7e3 = 0.023544."""
    c = case(experiment={"gravity": 9.81})
    assert c.layer.overburden == pytest.approx(0.6 * 1600 * 9.81 * 50 * 350e-6 / 7e3, rel=1e-14)
    c = case(experiment={"gravity": 9.81, "packing_fraction": 0.5, "pressure": 1e3})
    assert c.layer.overburden == pytest.approx(0.5 * 1600 * 9.81 * 50 * 350e-6 / 1e3, rel=1e-14)
    c = case(loading={"q": None, "omega": 0.63}, experiment={"gravity": 9.81})
    assert c.layer.overburden > 0.0 and c.loading.q == pytest.approx(1.0015e-3, rel=1e-4)
    assert c.updated({"loading.q": 2e-3}).layer.overburden == pytest.approx(0.023544, rel=1e-14)


@pytest.mark.parametrize(
    "sections, key",
    [
        ({"layer": {"overburden": 1.0}, "experiment": {"gravity": 9.81}}, "layer.overburden"),
        ({"experiment": {"packing_fraction": 0.6}}, "experiment.packing_fraction"),
        ({"experiment": {"gravity": 9.81, "cell_radius": 0.01}}, "experiment.cell_radius"),
        ({"experiment": {"gravity": 1e4, "pressure": 1.0}}, "experiment.gravity"),
        ({"experiment": {"gravity": -1.0}}, "experiment.gravity"),
    ],
)
def test_conflicting_or_bad_gravity_keys_are_refused(sections, key):
    with pytest.raises(InputError, match=key.replace(".", r"\.")):
        case(**sections)


# --- a steady band ends where s/p(y) meets the bulk's yield stress -----------------------
def test_a_steady_band_ends_at_the_yield_stress_of_the_bulk():
    """Sand, no tapping, G = 1, a uniform compact layer (L = 50, N = 100): the band forms at the
    moving wall and settles; its lower edge (q extrapolated linearly to 0 from the two lowest
    flowing cells) lies where ``s/P(y) = s_y(chi_bulk)``, ``L - y_e = L (s/s_y - 1)/G``, from the
    run's stress and the chi of the first jammed cell: measured 0.08 cells apart at strain 1 (at
    strain 2: 0.14 cells at N = 100, 0.04 at N = 200, 0.01 at N = 400, docs/model.md "Overburden");
    required within a quarter of a cell."""
    from shearband.physics.rheology import yield_stress
    from shearband.run.simulation import Simulation

    c = case_from_dict(
        {
            "layer": {"width": 50.0, "cells": 100, "overburden": 1.0},
            "loading": {"q": 1e-3, "strain": 1.0},
            "initial": {"chi": 0.1},
            "output": {"every": 0.1},
        }
    )
    sim = Simulation(c)
    frames, result = sim.run_frames()
    assert result.finished
    assert abs(frames[-1].stress - frames[-3].stress) < 1e-4 * 0.2  # settled: < 1e-4 per unit strain
    q, chi, s = frames[-1].fields["q"], frames[-1].fields["chi"], frames[-1].stress
    y, dy = sim.grid.centres, sim.grid.dy
    lowest = int(np.nonzero(q > 0.0)[0][0])
    assert 0 < lowest and np.all(q[lowest:] > 0.0) and np.all(q[:lowest] == 0.0)  # jammed below
    predicted = 50.0 - 50.0 * (s / float(yield_stress(chi[lowest - 1], SAND)) - 1.0) / 1.0
    measured = y[lowest] - q[lowest] / ((q[lowest + 1] - q[lowest]) / dy)
    assert abs(measured - predicted) < 0.25 * dy, (measured, predicted)
    assert 5.0 < 50.0 - predicted < 12.0  # a band of a few grains, not the whole layer


def test_check_prints_the_overburden(tmp_path, capsys):
    """``shearband check`` prints the G that results (from gravity here), and nothing new without one."""
    from shearband.cli import main

    path = tmp_path / "g.toml"
    path.write_text(
        "[layer]\nwidth = 50.0\ncells = 50\n[loading]\nq = 1e-3\nstrain = 0.1\n[experiment]\ngravity = 9.81\n"
    )
    assert main(["check", str(path)]) == 0
    assert "overburden G = 0.023544" in capsys.readouterr().out
    path.write_text("[layer]\nwidth = 50.0\ncells = 50\n[loading]\nq = 1e-3\nstrain = 0.1\n")
    assert main(["check", str(path)]) == 0
    assert "overburden" not in capsys.readouterr().out


def test_rigid_capacity_counts_the_deeper_cells_faster():
    """The rigid drive's capacity is ``<sqrt(P) 2 eps0 C0 Lambda>`` per tau_w: a rate between the
    uniform layer's capacity and that one is refused without the overburden, carried with it."""
    uniform = 2.0 * SAND.eps0 * SAND.C0 * 2.0 * np.exp(-1.0 / 0.1)  # chi = 0.1 everywhere
    q = 1.1 * uniform  # G = 1: <sqrt(P)> = 1.22
    base = {
        "layer": {"width": 50.0, "cells": 50},
        "initial": {"chi": 0.1},
        "loading": {"q": q, "strain": 0.1, "mode": "rigid"},
    }
    with pytest.raises(InputError, match="loading.mode"):
        case_from_dict(base)
    loaded = case_from_dict({**base, "layer": {**base["layer"], "overburden": 1.0}})
    model = LayerModel(SAND, Grid(50.0, 50), RigidLoading(q), overburden=1.0)
    chi = np.full(50, 0.1)
    s = model.stress_of_step(chi, 0.0, 0.5, 1.0, 0.0)
    assert loaded.layer.overburden == 1.0
    assert np.mean(model.flow(s, chi).q) == pytest.approx(q, rel=1e-12)


def test_the_source_is_the_plastic_work_per_wall_time():
    """Glass without tapping (``xi = rho = theta = 0``): ``S = (s q / s0)(1 - chi/chihat) / P`` with
    the wall-unit ``q``: the local heating ``s_loc q_loc / s0`` per ``tau(y)`` is ``sqrt(P)`` times
    that per ``tau_w`` (docs/model.md, "Overburden"). Pins the source's ``sqrt(P)``, which a
    steady cell cannot show."""
    glass = make_parameters("glass", "off", {"theta": 0.0})
    ob = Overburden.across(GRID, 3.0)
    chi = banded(GRID) + 0.1
    s = 2.0  # s/P from 1.83 in the top cell to 0.51 in the bottom one: every cell above yield
    src, q = ob.source(s, chi, glass), ob.flow(s, chi, glass).q
    assert np.all(q > 0.0)
    expected = (s * q / glass.s0) * (1.0 - chi / src.chihat) / ob.ratio
    np.testing.assert_allclose(src.value, expected, rtol=1e-12)
    assert np.max(np.abs(src.value - expected * ob.root)) > 0.1 * np.max(np.abs(expected))


@pytest.mark.parametrize("overburden", [0.0, 0.5])
@pytest.mark.parametrize("material", ["sand", "glass"])
def test_value_only_rates_are_the_flow_rates_bit_for_bit(material, overburden):
    """``LayerModel.rates`` (what the steady tracker samples every step) is ``flow(s, chi).q``
    to the last bit: flowing, jammed, reversed and at rest, at every depth."""
    m = LayerModel(
        make_parameters(material, "on" if material == "glass" else "off"),
        Grid(20.0, 40),
        ElasticLoading(1e-3, 100.0),
        overburden=overburden,
    )
    chi = 0.08 + 0.5 * np.exp(-((m.grid.centres - 8.0) ** 2) / 4.0)
    for s in (0.0, 0.3, 0.46, -0.46, 3.0):
        np.testing.assert_array_equal(m.rates(s, chi), m.flow(s, chi).q)
