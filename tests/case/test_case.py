"""Tests of case files: loading, defaults, overrides, validation (sweeps: tests/io/test_sweep_expansion.py)."""

from __future__ import annotations

import json
import math
import string
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shearband.case.schema import SCHEMA
from shearband.case.validation import (
    Case,
    apply_changes,
    case_from_dict,
    load_case,
    parse_override,
)
from shearband.errors import InputError
from shearband.model.initial import initial_profile
from shearband.model.loading import ElasticLoading
from shearband.solvers.settings import SolverSettings, StepControl, Sweeps, Tolerances

MINIMAL = """\
[loading]
q = 1e-3
strain = 1.0
"""

FULL = """\
[material]
preset = "glass"
eps0 = 1.2
s0 = 0.45

[tapping]
preset = "on"
theta = 0.17

[layer]
width = 50
cells = 200
resolve = true

[loading]
q = 2e-4
mode = "elastic"
mu = 150.0
s_initial = 0.1
strain = 2.5

[initial]
chi = 0.12
perturbation = 0.05
center = 10.0
width = 3.0
noise = 0.01
seed = 7

[transport]
c0 = 2.0
ell = 0.5

[numerics]
backend = "native"
stepper = "crank_nicolson"
rtol = 1e-5
atol = 1e-9
dt_initial = 1e-3
dt_min = 1e-10
dt_max = 5.0
newton_tol = 1e-11
max_newton = 8
max_sweeps = 30
sweep_tol = 1e-7
sweep_fraction = 0.1
max_retries = 5

[output]
every = 0.05
checkpoint_every = 0.5
checkpoint_wall = 120.0
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(path: Path, overrides: list[str] = ()) -> InputError:
    with pytest.raises(InputError) as info:
        load_case(path, overrides)
    return info.value


# ---------------------------------------------------------------- valid cases


def test_full_case_values(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, FULL))
    p = case.params
    assert (p.material, p.tapping) == ("glass", "on")
    assert p.eps0 == 1.2 and p.s0 == 0.45 and p.theta == 0.17 and p.rho == 5e-4
    assert p.xi0 == 0.0 and not p.misalignment
    assert case.layer.width == 50.0 and isinstance(case.layer.width, float)
    assert case.layer.cells == 200 and case.layer.resolve is True
    assert case.loading.q == 2e-4 and case.loading.mu == 150.0 and case.loading.strain == 2.5
    assert case.loading.s_initial == 0.1 and case.loading.omega is None and case.q_source == "q"
    assert case.initial.chi == 0.12 and case.initial.center == 10.0 and case.initial.seed == 7
    assert case.transport.c0 == 2.0 and case.transport.ell == 0.5
    n = case.numerics
    assert n.stepper == "crank_nicolson" and n.rtol == 1e-5 and n.dt is None and n.adaptive
    assert n.dt_initial == 1e-3 and n.dt_max == 5.0 and n.max_newton == 8 and n.max_retries == 5
    assert (n.max_sweeps, n.sweep_tol, n.sweep_fraction) == (30, 1e-7, 0.1)
    assert case.output.every == 0.05 and case.output.checkpoint_every == 0.5
    assert case.output.checkpoint_wall == 120.0
    assert not case.is_uniform and case.effective_cells == 200
    assert case.source == str(tmp_path / "case.toml")
    assert case.raw["material"]["eps0"] == 1.2 and case.raw["tapping"]["theta"] == 0.17
    json.dumps(case.raw, allow_nan=False)


def test_defaults(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, MINIMAL))
    assert (case.params.material, case.params.tapping) == ("sand", "off")
    assert case.params.theta == 0.2 and case.params.rho == 0.0
    assert (case.layer.width, case.layer.cells, case.layer.resolve) == (100.0, 400, False)
    lo = case.loading
    assert (lo.mode, lo.mu, lo.s_initial) == ("elastic", 300.0, 0.0)
    ini = case.initial
    assert (ini.chi, ini.perturbation, ini.center, ini.width, ini.noise, ini.seed) == (0.1, 0.0, 0.0, 2.0, 0.0, 0)
    assert (case.transport.c0, case.transport.ell) == (1.0, 1.0)
    n = case.numerics
    assert (n.backend, n.stepper, n.rtol, n.atol) == ("native", "rodas4p", 1e-4, 1e-8)
    assert (n.dt, n.dt_initial, n.dt_min, n.dt_max) == (None, None, 1e-12, None)
    assert (n.newton_tol, n.max_newton, n.max_sweeps, n.sweep_tol, n.sweep_fraction, n.max_retries) == (
        1e-10,
        12,
        50,
        1e-8,
        0.2,
        20,
    )
    assert case.output.every == pytest.approx(1.0 / 50)
    assert case.output.checkpoint_every == case.output.every
    assert case.output.checkpoint_wall == 600.0
    assert case.is_uniform and case.effective_cells == 1
    assert case.raw["numerics"]["stepper"] == "rodas4p" and case.raw["loading"]["q"] == 1e-3
    assert "experiment" not in case.raw


def test_solver_settings_come_from_the_case_and_defaults_are_written_once(tmp_path: Path) -> None:
    """A case without [numerics] gives exactly the solver's default settings (the schema reads
    them from ``shearband.solvers.settings``); each numerics key reaches its settings object."""
    case = load_case(write(tmp_path, MINIMAL))
    assert case.numerics.settings() == SolverSettings()
    assert SCHEMA["loading"]["mu"].default == ElasticLoading.mu == case.loading.mu
    given = {
        "rtol": 1e-5,
        "atol": 1e-9,
        "newton_tol": 1e-11,
        "max_newton": 9,
        "dt_min": 1e-10,
        "dt_max": 2.0,
        "max_retries": 7,
        "max_sweeps": 11,
        "sweep_tol": 1e-7,
        "sweep_fraction": 0.1,
    }
    case = load_case(write(tmp_path, MINIMAL), [f"numerics.{k}={v}" for k, v in given.items()])
    settings = case.numerics.settings()
    assert settings == SolverSettings(
        Tolerances(1e-5, 1e-9, 1e-11, 9),
        StepControl(dt_min=1e-10, dt_max=2.0, max_retries=7),
        Sweeps(max_sweeps=11, sweep_tol=1e-7, sweep_fraction=0.1),
    )


def test_fipy_default_stepper(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, MINIMAL + '[numerics]\nbackend = "fipy"\n'))
    assert case.numerics.stepper == "bdf2"
    ok = load_case(write(tmp_path, MINIMAL + '[numerics]\nbackend = "fipy"\nstepper = "backward_euler"\n'))
    assert ok.numerics.stepper == "backward_euler"


def test_fipy_backend_without_fipy_is_refused_naming_the_extra(tmp_path: Path, monkeypatch) -> None:
    """Where FiPy is not installed, validation refuses the fipy backend in one line (not a
    traceback at run time); the native backend is unaffected."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "fipy" else real(name, *a))
    path = write(tmp_path, MINIMAL + '[numerics]\nbackend = "fipy"\n')
    with pytest.raises(InputError) as caught:
        load_case(path)
    message = str(caught.value)
    assert "numerics.backend" in message and "shearband[fipy]" in message and "\n" not in message
    assert load_case(write(tmp_path, MINIMAL)).numerics.backend == "native"


def test_omega_conversion(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, "[loading]\nomega = 2.0\nstrain = 1.0\n"))
    assert case.loading.q == pytest.approx(1.59e-3 * 2.0, rel=5e-3)
    assert case.loading.omega == 2.0 and case.q_source == "omega"
    assert case.tau == pytest.approx(350e-6 * math.sqrt(1600 / 7e3))
    assert case.raw["loading"]["q_source"] == "omega"
    assert case.raw["experiment"]["tau"] == pytest.approx(case.tau)
    custom = load_case(
        write(
            tmp_path,
            "[loading]\nomega = 1.0\nstrain = 1.0\n[experiment]\n"
            "grain_size = 1e-4\ngrain_density = 2500\npressure = 1e4\n"
            "cell_radius = 0.02\nband_height = 2e-3\n",
        )
    )
    tau = 1e-4 * math.sqrt(2500 / 1e4)
    assert custom.loading.q == pytest.approx(tau * 0.02 / 2e-3)


def test_rigid_case_that_can_flow(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, "[loading]\nq = 1e-4\nstrain = 1\nmode = 'rigid'\n[initial]\nchi = 0.3\n"))
    assert case.loading.rigid
    # chi = 0.1: max rate 2*1.5*2*exp(-10) = 2.72e-4 > 1e-4, still fine
    load_case(write(tmp_path, "[loading]\nq = 1e-4\nstrain = 1\nmode = 'rigid'\n"))


def test_int_accepted_for_float(tmp_path: Path) -> None:
    case = load_case(write(tmp_path, "[loading]\nq = 1e-3\nstrain = 2\n[transport]\nc0 = 3\n"))
    assert case.loading.strain == 2.0 and isinstance(case.transport.c0, float)


# ---------------------------------------------------------------- overrides


def test_parse_override_values() -> None:
    assert parse_override("loading.q=1e-3") == ("loading", "q", 1e-3)
    assert parse_override("layer.cells=64") == ("layer", "cells", 64)
    assert parse_override('loading.mode="rigid"') == ("loading", "mode", "rigid")
    assert parse_override("numerics.backend=fipy") == ("numerics", "backend", "fipy")
    assert parse_override(" layer.resolve = true ") == ("layer", "resolve", True)
    assert parse_override("layer.resolve=false") == ("layer", "resolve", False)
    assert parse_override("sweep.loading.q=[1e-4, 1e-3]") == ("sweep", "loading.q", [1e-4, 1e-3])
    assert parse_override("initial.chi=0.1.2") == ("initial", "chi", "0.1.2")


@pytest.mark.parametrize("text", ["loading.q", "loadingq=1", "=3", ".q=1", "loading.=1", "loading.q="])
def test_parse_override_malformed(text: str) -> None:
    with pytest.raises(InputError) as info:
        parse_override(text)
    assert info.value.source == "--set" and str(info.value).startswith("--set: ")


def test_overrides_apply(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL)
    case = load_case(
        path,
        ["loading.q=2e-3", "numerics.backend=fipy", "layer.resolve=true", 'loading.mode="elastic"', "layer.cells=50"],
    )
    assert case.loading.q == 2e-3 and case.numerics.backend == "fipy"
    assert case.numerics.stepper == "bdf2"  # the fipy default
    assert case.layer.resolve is True and case.layer.cells == 50
    # omega replaces q
    assert load_case(path, ["loading.omega=1"]).q_source == "omega"
    # an override can repair the file: it applies before validation
    broken = write(tmp_path, "[loading]\nq = 5.0\nstrain = 1\n", "broken.toml")
    assert load_case(broken, ["loading.q=1e-3"]).loading.q == 1e-3


def test_override_errors_name_set(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL)
    err = error_of(path, ["loading.q=-1"])
    assert str(err).startswith("--set: loading.q: ") and err.source == "--set"
    assert str(error_of(path, ["layer.widht=3"])).startswith("--set: layer.widht: ")
    assert str(error_of(path, ["numerics.backend=fast"])).startswith("--set: numerics.backend")
    # an error in the file itself still names the file
    bad = write(tmp_path, MINIMAL + "[layer]\ncells = 2\n", "bad.toml")
    assert str(error_of(bad, ["loading.q=1e-4"])).startswith(f"{bad}: layer.cells: ")


# ---------------------------------------------------------------- malformed files

OK_LOADING = "[loading]\nq = 1e-3\nstrain = 1.0\n"

MALFORMED: list[tuple[str, str, str]] = [
    ("syntax", "[loading\nq = 1\n", "TOML syntax error"),
    ("syntax_eof", OK_LOADING + 'mode = "rigid\n', "TOML syntax error"),
    ("unknown_section", OK_LOADING + "[layr]\nwidth = 3\n", "did you mean 'layer'"),
    ("unknown_key", OK_LOADING + "[layer]\nwidht = 5\n", "layer.widht"),
    ("key_other_section", OK_LOADING + "[material]\ntheta = 0.1\n", "material.theta"),
    ("section_not_table", "layer = 3\n" + OK_LOADING, ": layer: "),
    ("section_as_key", OK_LOADING + "layer = 3\n", "loading.layer"),
    ("no_loading", "[layer]\nwidth = 5\n", "loading"),
    ("no_strain", "[loading]\nq = 1e-3\n", "loading.strain"),
    ("no_rate", "[loading]\nstrain = 1\n", "loading.q"),
    ("q_and_omega", "[loading]\nq = 1e-3\nomega = 1\nstrain = 1\n", "loading.q"),
    ("experiment_without_omega", OK_LOADING + "[experiment]\npressure = 1e4\n", "experiment.pressure"),
    ("string_number", OK_LOADING + '[layer]\nwidth = "wide"\n', "layer.width"),
    ("float_int", OK_LOADING + "[layer]\ncells = 10.5\n", "layer.cells"),
    ("bool_number", "[loading]\nq = 1e-3\nstrain = 1\nmu = true\n", "loading.mu"),
    ("bool_int", OK_LOADING + "[layer]\ncells = true\n", "layer.cells"),
    ("int_bool", OK_LOADING + "[layer]\nresolve = 1\n", "layer.resolve"),
    ("list_scalar", OK_LOADING + "[initial]\nchi = [0.1, 0.2]\n", "initial.chi"),
    ("table_scalar", OK_LOADING + "[initial]\nchi = {a = 1}\n", "initial.chi"),
    ("datetime", "[loading]\nq = 1e-3\nstrain = 1979-05-27\n", "loading.strain"),
    ("nan", OK_LOADING + "[transport]\nc0 = nan\n", "transport.c0"),
    ("inf", "[loading]\nq = 1e-3\nstrain = inf\n", "loading.strain"),
    ("q_zero", "[loading]\nq = 0\nstrain = 1\n", "loading.q"),
    ("q_above_q0", "[loading]\nq = 2.0\nstrain = 1\n", "loading.q"),
    ("q_above_custom_q0", "[material]\nq0 = 0.5\n[loading]\nq = 0.6\nstrain = 1\n", "loading.q"),
    ("omega_negative", "[loading]\nomega = -1\nstrain = 1\n", "loading.omega"),
    ("omega_too_fast", "[loading]\nomega = 2000\nstrain = 1\n", "loading.omega"),
    ("experiment_range", "[loading]\nomega = 1\nstrain = 1\n[experiment]\npressure = 0\n", "experiment.pressure"),
    ("theta_too_big", OK_LOADING + "[tapping]\ntheta = 0.35\n", "tapping.theta"),
    ("rho_negative", OK_LOADING + "[tapping]\nrho = -1\n", "tapping.rho"),
    ("eps0_negative", OK_LOADING + "[material]\neps0 = -1\n", "material.eps0"),
    ("chihatA_below", OK_LOADING + "[material]\nchihatA = 0.2\n", "material.chihatA"),
    ("material_string", OK_LOADING + '[material]\nbeta = "x"\n', "material.beta"),
    ("material_preset", OK_LOADING + '[material]\npreset = "steel"\n', "material.preset"),
    ("tapping_preset", OK_LOADING + '[tapping]\npreset = "maybe"\n', "tapping.preset"),
    ("c0_zero", OK_LOADING + "[transport]\nc0 = 0\n", "transport.c0"),
    ("ell_negative", OK_LOADING + "[transport]\nell = -1\n", "transport.ell"),
    ("strain_zero", "[loading]\nq = 1e-3\nstrain = 0\n", "loading.strain"),
    ("mu_negative", "[loading]\nq = 1e-3\nstrain = 1\nmu = -5\n", "loading.mu"),
    ("s_initial_negative", "[loading]\nq = 1e-3\nstrain = 1\ns_initial = -0.1\n", "loading.s_initial"),
    ("mode_unknown", "[loading]\nq = 1e-3\nstrain = 1\nmode = 'plastic'\n", "loading.mode"),
    ("every_above_strain", OK_LOADING + "[output]\nevery = 2.0\n", "output.every"),
    ("checkpoint_wall_zero", OK_LOADING + "[output]\ncheckpoint_wall = 0\n", "output.checkpoint_wall"),
    ("checkpoint_every_negative", OK_LOADING + "[output]\ncheckpoint_every = -1\n", "output.checkpoint_every"),
    ("center_outside", OK_LOADING + "[layer]\nwidth = 10\n[initial]\ncenter = 11\n", "initial.center"),
    ("center_negative", OK_LOADING + "[initial]\ncenter = -1\n", "initial.center"),
    ("cells_two", OK_LOADING + "[layer]\ncells = 2\n", "layer.cells"),
    ("width_zero", OK_LOADING + "[layer]\nwidth = 0\n", "layer.width"),
    ("chi_one", OK_LOADING + "[initial]\nchi = 1.0\n", "initial.chi"),
    ("chi_zero", OK_LOADING + "[initial]\nchi = 0\n", "initial.chi"),
    ("chi_plus_perturbation", OK_LOADING + "[initial]\nchi = 0.6\nperturbation = 0.4\n", "initial.perturbation"),
    ("perturbation_negative", OK_LOADING + "[initial]\nperturbation = -0.1\n", "initial.perturbation"),
    ("seed_width_zero", OK_LOADING + "[initial]\nwidth = 0\n", "initial.width"),
    ("noise_negative", OK_LOADING + "[initial]\nnoise = -0.1\n", "initial.noise"),
    ("seed_float", OK_LOADING + "[initial]\nseed = 1.5\n", "initial.seed"),
    ("rigid_too_compact", "[loading]\nq = 1e-3\nstrain = 1\nmode = 'rigid'\n", "loading.mode"),
    ("dt_and_dt_initial", OK_LOADING + "[numerics]\ndt = 0.1\ndt_initial = 0.01\n", "numerics.dt_initial"),
    ("dt_max_below_min", OK_LOADING + "[numerics]\ndt_min = 1e-3\ndt_max = 1e-4\n", "numerics.dt_max"),
    (
        "scipy_bdf_rigid",
        "[loading]\nq = 1e-4\nstrain = 1\nmode = 'rigid'\n[initial]\nchi = 0.3\n[numerics]\nstepper = 'scipy_bdf'\n",
        "numerics.stepper",
    ),
    ("fipy_rodas4p", OK_LOADING + "[numerics]\nbackend = 'fipy'\nstepper = 'rodas4p'\n", "numerics.stepper"),
    ("stepper_unknown", OK_LOADING + "[numerics]\nstepper = 'rk45'\n", "numerics.stepper"),
    ("backend_unknown", OK_LOADING + "[numerics]\nbackend = 'gpu'\n", "numerics.backend"),
    ("rtol_one", OK_LOADING + "[numerics]\nrtol = 1\n", "numerics.rtol"),
    ("atol_zero", OK_LOADING + "[numerics]\natol = 0\n", "numerics.atol"),
    ("max_newton_zero", OK_LOADING + "[numerics]\nmax_newton = 0\n", "numerics.max_newton"),
    ("max_retries_negative", OK_LOADING + "[numerics]\nmax_retries = -1\n", "numerics.max_retries"),
    ("sweep_in_case", OK_LOADING + "[sweep]\n'loading.q' = [1e-3, 2e-3]\n", ": sweep: "),
]


@pytest.mark.parametrize("name,text,expected", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed(tmp_path: Path, name: str, text: str, expected: str) -> None:
    path = write(tmp_path, text, f"{name}.toml")
    message = str(error_of(path))
    assert message.startswith(f"{path}: ")
    assert expected in message
    assert "\n" not in message
    if name.startswith("syntax"):
        assert "line" in message


def test_messages_are_specific(tmp_path: Path) -> None:
    text = OK_LOADING + "[layer]\nwidht = 5\n"
    assert "unknown key 'widht' (did you mean 'width'?)" in str(error_of(write(tmp_path, text)))
    msg = str(error_of(write(tmp_path, OK_LOADING + "[experiment]\npressure = 1e4\n")))
    assert "loading.omega" in msg
    msg = str(error_of(write(tmp_path, "[loading]\nq = 1e-3\nstrain = 1\nmode = 'rigid'\n")))
    assert "2.724e-04" in msg or "0.0002724" in msg  # the maximum rate is given
    msg = str(error_of(write(tmp_path, OK_LOADING + "[tapping]\ntheta = 0.35\n")))
    assert msg.startswith(f"{tmp_path / 'case.toml'}: tapping.theta: ")
    msg = str(error_of(write(tmp_path, OK_LOADING + "[layer]\ncells = true\n")))
    assert "boolean" in msg


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    message = str(error_of(path))
    assert message.startswith(f"{path}: cannot read case file: ") and "\n" not in message
    assert str(error_of(tmp_path)).startswith(f"{tmp_path}: cannot read case file")


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "bin.toml"
    path.write_bytes(b"[loading]\nq = 1e-3\nstrain = 1\n# \xff\xfe\n")
    assert str(error_of(path)).startswith(f"{path}: cannot read case file")


def test_one_line_with_newline_in_key(tmp_path: Path) -> None:
    path = write(tmp_path, OK_LOADING + '[layer]\n"wid\\nth" = 3\n')
    message = str(error_of(path))
    assert "\n" not in message and message.startswith(f"{path}: layer.")


# ---------------------------------------------------------------- Case helpers


def test_fingerprint_and_updated(tmp_path: Path) -> None:
    a = load_case(write(tmp_path, MINIMAL))
    b = load_case(write(tmp_path, MINIMAL, "other.toml"))
    assert a.fingerprint() == b.fingerprint() and len(a.fingerprint()) == 64
    c = a.updated({"numerics.dt": 0.1})
    assert c.numerics.dt == 0.1 and not c.numerics.adaptive
    assert c.fingerprint() != a.fingerprint() and c.source == a.source
    assert a.numerics.dt is None  # the original is unchanged
    assert c.updated({"numerics.dt": None}).fingerprint() == a.fingerprint()
    with pytest.raises(InputError) as info:
        a.updated({"layer.cells": 1})
    assert "layer.cells" in str(info.value) and str(info.value).startswith(a.source)
    omega = a.updated({"loading.omega": 1.0})
    assert omega.q_source == "omega"
    assert omega.updated({"loading.q": 1e-3}).q_source == "q"


def test_apply_changes_does_not_mutate() -> None:
    data = {"loading": {"q": 1e-3, "strain": 1.0}}
    out = apply_changes(data, {"loading.q": 2e-3, "layer.cells": 10})
    assert data == {"loading": {"q": 1e-3, "strain": 1.0}}
    assert out == {"loading": {"q": 2e-3, "strain": 1.0}, "layer": {"cells": 10}}


def test_initial_profile() -> None:
    case = case_from_dict(
        {
            "loading": {"q": 1e-3, "strain": 1.0},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": 20.0, "width": 2.0},
        }
    )
    y = np.linspace(0.0, 100.0, 1001)
    chi = initial_profile(case.initial, y)
    assert chi[200] == pytest.approx(0.2)
    assert chi[0] == pytest.approx(0.1) and chi[-1] == pytest.approx(0.1)
    # one width from the centre: exp(-1/2)
    assert chi[220] == pytest.approx(0.1 + 0.1 * math.exp(-0.5))
    noisy = case.updated({"initial.noise": 0.05, "initial.seed": 3})
    n1, n2 = initial_profile(noisy.initial, y), initial_profile(noisy.initial, y)
    assert np.array_equal(n1, n2) and not np.array_equal(n1, chi)
    assert np.all(np.abs(n1 - chi) <= 0.05 + 1e-15)
    other = initial_profile(noisy.updated({"initial.seed": 4}).initial, y)
    assert not np.array_equal(n1, other)
    clipped = initial_profile(case.updated({"initial.chi": 0.01, "initial.noise": 0.5}).initial, y)
    assert np.all(clipped > 0.0)


def test_case_from_dict_same_validation() -> None:
    with pytest.raises(InputError) as info:
        case_from_dict({"loading": {"q": 1e-3, "strain": 1.0}, "layer": {"cells": 2}})
    assert str(info.value) == "<dict>: layer.cells: must be >= 3, got 2"
    assert isinstance(case_from_dict({"loading": {"q": 1e-3, "strain": 1.0}}), Case)


# ---------------------------------------------------------------- property test

#: The test's own view of each key's kind (an independent oracle).
KINDS: dict[str, dict[str, str]] = {
    "material": {
        "preset": "str",
        **{
            k: "float"
            for k in (
                "s0",
                "C0",
                "xi0",
                "beta",
                "chihat0",
                "chihat1",
                "chihatA",
                "A",
                "q0",
                "eps0",
                "epsZ",
                "eps1",
                "eps_a",
            )
        },
    },
    "tapping": {"preset": "str", "rho": "float", "theta": "float"},
    "layer": {"width": "float", "cells": "int", "resolve": "bool"},
    "loading": {"q": "float", "mode": "str", "mu": "float", "s_initial": "float", "strain": "float"},
    "initial": {
        "chi": "float",
        "perturbation": "float",
        "center": "float",
        "width": "float",
        "noise": "float",
        "seed": "int",
    },
    "transport": {"c0": "float", "ell": "float"},
    "numerics": {
        "backend": "str",
        "stepper": "str",
        "rtol": "float",
        "atol": "float",
        "dt": "float",
        "dt_min": "float",
        "dt_max": "float",
        "newton_tol": "float",
        "max_newton": "int",
        "max_sweeps": "int",
        "sweep_tol": "float",
        "sweep_fraction": "float",
        "max_retries": "int",
    },
    "output": {"every": "float", "checkpoint_every": "float", "checkpoint_wall": "float"},
}

BASE: dict[str, dict[str, Any]] = {
    "material": {"preset": "sand", "eps0": 1.5},
    "tapping": {"preset": "on", "theta": 0.18},
    "layer": {"width": 50.0, "cells": 60, "resolve": True},
    "loading": {"q": 1e-3, "mode": "elastic", "mu": 300.0, "s_initial": 0.0, "strain": 0.5},
    "initial": {"chi": 0.15, "perturbation": 0.05, "center": 0.0, "width": 2.0, "noise": 0.0, "seed": 1},
    "transport": {"c0": 1.0, "ell": 1.0},
    "numerics": {"backend": "native", "stepper": "bdf2", "rtol": 1e-4, "atol": 1e-8},
    "output": {"every": 0.01, "checkpoint_wall": 600.0},
}


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def to_toml(data: dict[str, dict[str, Any]]) -> str:
    lines = []
    for section, table in data.items():
        lines.append(f"[{json.dumps(section)}]")
        lines.extend(f"{json.dumps(k, ensure_ascii=False)} = {toml_value(v)}" for k, v in table.items())
    return "\n".join(lines) + "\n"


NAME_CHARS = string.ascii_letters + string.digits + "_-. é\n"
scalars = st.one_of(
    st.text(NAME_CHARS, max_size=8),
    st.sampled_from(["sand", "glass", "on", "off", "rigid", "fipy", "bdf2", "backward_euler"]),
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1.0, 0.5, 1e-12, 3.0, 1e300]),
    st.booleans(),
)
values = st.one_of(scalars, st.lists(scalars, max_size=3))
mutation = st.one_of(
    st.tuples(st.just("replace"), st.sampled_from([(s, k) for s, keys in KINDS.items() for k in keys]), values),
    st.tuples(st.just("unknown_key"), st.sampled_from(list(KINDS)), st.text(NAME_CHARS, min_size=1, max_size=8)),
    st.tuples(st.just("unknown_section"), st.text(NAME_CHARS, min_size=1, max_size=8), values),
)


def surely_wrong(kind: str, value: Any) -> bool:
    """Independent oracle: values that can never be valid for this kind."""
    if isinstance(value, list) or (kind != "str" and isinstance(value, str)):
        return True
    if kind in ("float", "int") and isinstance(value, bool):
        return True
    if kind == "int" and isinstance(value, float):
        return True
    if kind == "bool" and not isinstance(value, bool):
        return True
    return isinstance(value, float) and not math.isfinite(value)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(mutation, min_size=1, max_size=3))
def test_mutated_cases(tmp_path: Path, mutations: list[tuple]) -> None:
    data = json.loads(json.dumps(BASE))
    for m in mutations:
        if m[0] == "replace":
            (section, key), value = m[1], m[2]
            data[section][key] = value
        elif m[0] == "unknown_key":
            section, key = m[1], m[2]
            if key not in KINDS[section] and key not in ("omega", "dt_initial"):
                data[section][key] = 1
        elif m[1] not in KINDS and m[1] not in ("experiment", "sweep"):
            data[m[1]] = {"x": m[2]}
    # the oracle looks at the final dict only
    must_fail: list[str] = []
    for section, table in data.items():
        if section not in KINDS:
            must_fail.append("unknown section")
            continue
        for key, value in table.items():
            if key not in KINDS[section]:
                must_fail.append("unknown key")
            elif surely_wrong(KINDS[section][key], value):
                must_fail.append(f"{section}.{key}")
    path = tmp_path / "mutated.toml"
    path.write_text(to_toml(data), encoding="utf-8")
    try:
        load_case(path)
    except InputError as err:
        message = str(err)
        assert message.startswith(f"{path}: ")
        assert "\n" not in message
        if len(mutations) == 1 and len(must_fail) == 1:
            expected = must_fail[0]
            assert expected in message
        return
    assert not must_fail, f"should have failed: {must_fail}"


def test_numpy_scalars_in_dicts() -> None:
    case = case_from_dict(
        {"loading": {"q": np.float64(1e-3), "strain": 1.0}, "layer": {"cells": np.int64(16), "resolve": np.bool_(True)}}
    )
    assert case.layer.cells == 16 and type(case.layer.cells) is int
    assert case.layer.resolve is True
    json.dumps(case.raw)
    with pytest.raises(InputError) as info:
        case_from_dict({"loading": {"q": 1e-3, "strain": np.bool_(True)}})
    assert "loading.strain" in str(info.value)


def test_key_in_other_section_hint(tmp_path: Path) -> None:
    msg = str(error_of(write(tmp_path, OK_LOADING + "[material]\ntheta = 0.1\n")))
    assert "belongs in [tapping]" in msg


def test_every_registered_integrator_is_a_valid_stepper_and_no_other():
    """Each registered (backend, stepper) validates and resolves to itself; an unregistered name is refused."""
    from shearband.solvers import registry

    for (backend, name), entry in registry.REGISTRY.items():
        mode = entry.loadings[0]
        case = case_from_dict(
            {"loading": {"q": 1e-3, "strain": 1.0, "mode": mode}, "numerics": {"backend": backend, "stepper": name}}
        )
        assert (case.numerics.backend, case.numerics.stepper) == (backend, name)
    with pytest.raises(InputError) as info:
        case_from_dict({"loading": {"q": 1e-3, "strain": 1.0}, "numerics": {"stepper": "rk45"}})
    assert "numerics.stepper" in str(info.value)
    for backend in registry.backends():
        case = case_from_dict({"loading": {"q": 1e-3, "strain": 1.0}, "numerics": {"backend": backend}})
        assert registry.entry(backend, case.numerics.stepper).default
