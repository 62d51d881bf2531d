"""The compaction rule (docs/model.md, "Parameter ranges"): V/V0 of eq:V4 stays positive in every
state the model can reach, ``eps_a + eps1 chihat0 < 1`` (sand) or ``eps1 chihat0 < 1`` (glass).

With ``eps_a = 5`` (then inside its range) a run finished with ``v = -4`` in every frame, and
``homogeneous`` printed ``v_over_v0 = -4.004``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from shearband import cli
from shearband.errors import ParameterError
from shearband.physics.homogeneous import steady_state
from shearband.physics.params import least_volume, make_parameters
from shearband.physics.volume import volume

ROOT = Path(__file__).resolve().parents[2]
CASE = str(ROOT / "cases" / "sand_localizing.toml")


def _reachable_chi(p) -> np.ndarray:
    """Compactivities from 1e-300 (far below reach: the source carries Lambda = 2 e^(-1/chi))
    up to past chi_c and chihat0."""
    return np.concatenate([[1e-300, 1e-100, 1e-12, 1e-3], np.geomspace(1e-3, 3.0 * max(p.chi_c, p.chihat0), 400)])


@pytest.mark.parametrize("material", ["sand", "glass"])
@pytest.mark.parametrize("eps1, chihat0", [(0.3, 0.3), (3.0, 0.3), (10.0, 0.01), (0.001, 1.0)])
def test_the_least_volume_bounds_every_computed_volume(material, eps1, chihat0):
    """At the edge of the rule (eps_a chosen so that the infimum is about 1e-9), every computed
    V/V0 over chi in (0, 3 chi_c] is at least least_volume(p) > 0; the infimum is approached as chi -> 0."""
    eps_a = (1.0 - eps1 * chihat0) - 1e-9 if material == "sand" else 0.1
    p = make_parameters(
        material, "off", eps1=eps1, chihat0=chihat0, chihatA=chihat0 + 0.03, theta=0.5 * chihat0, eps_a=max(eps_a, 1e-4)
    )
    floor = least_volume(p)
    assert floor > 0.0
    v = volume(_reachable_chi(p), p)
    assert np.all(v >= floor) and np.all(v > 0.0)
    assert v[0] == pytest.approx(floor, abs=1e-15)


@pytest.mark.parametrize(
    "material, overrides, key",
    [
        ("sand", {"eps_a": 0.91}, "eps_a"),  # 0.91 + 0.3 * 0.3 = 1
        ("sand", {"eps_a": 0.95}, "eps_a"),
        ("sand", {"eps1": 3.001}, "eps1"),  # 0.1 + 0.9003
        ("sand", {"eps1": 5.0}, "eps1"),
        ("sand", {"eps_a": 0.6, "eps1": 2.5}, "eps1"),  # the larger term (0.75) is named
        ("glass", {"eps1": 3.4}, "eps1"),  # 1.02
        ("glass", {"eps1": 10.0, "chihat0": 0.1, "chihatA": 0.2, "theta": 0.05}, "eps1"),
    ],
)
def test_violations_of_the_rule_are_refused_naming_the_key(material, overrides, key):
    with pytest.raises(ParameterError) as info:
        make_parameters(material, "off", overrides)
    assert info.value.key == key
    assert "positive volume" in info.value.message


@pytest.mark.parametrize(
    "material, overrides",
    [
        ("sand", {"eps_a": 0.9099}),
        ("sand", {"eps1": 2.99}),
        ("glass", {"eps1": 3.33, "eps_a": 1.0}),
        ("glass", {"eps1": 10.0, "chihat0": 0.0999, "chihatA": 0.2, "theta": 0.05}),
    ],
)
def test_just_inside_the_rule_is_accepted(material, overrides):
    p = make_parameters(material, "off", overrides)
    assert 0.0 < least_volume(p) < 0.01


def test_the_homogeneous_volume_is_positive_near_the_rule():
    """The steady state's V/V0 at the edge of the rule (infimum 1e-4) is positive at every rate."""
    p = make_parameters("sand", "off", eps_a=1.0 - 0.09 - 1e-4)
    for q in (1e-300, 1e-20, 1e-6, 1e-3, 1e-1):
        v = steady_state(q, p).v_over_v0
        assert math.isfinite(v) and v > 0.0, (q, v)


@pytest.mark.parametrize(
    "argv, named",
    [
        (["check", CASE, "--set", "material.eps_a=5"], "--set: material.eps_a: "),
        (["check", CASE, "--set", "material.eps_a=0.95"], "--set: material.eps_a: the packing must keep"),
        (["check", CASE, "--set", "material.eps1=5"], "--set: material.eps1: the packing must keep"),
        (["check", CASE, "--set", "material.eps1=100"], "--set: material.eps1: "),
        (["homogeneous", "--q", "1e-3", "--set", "eps_a=0.95"], "eps_a: the packing must keep"),
        (["homogeneous", "--q", "1e-3", "--set", "eps1=5"], "eps1: the packing must keep"),
    ],
)
def test_the_cli_refuses_with_one_line_naming_the_key(capsys, argv, named):
    """``check CASE --set material.eps_a=5`` (a run used to finish with v = -4) and
    ``homogeneous --set eps_a=...`` exit 2 with one line naming the key."""
    assert cli.main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and named in err, err


def test_a_case_file_refusal_names_the_file_and_key(capsys, tmp_path):
    case = tmp_path / "case.toml"
    case.write_text(Path(CASE).read_text().replace("[material]\n", "[material]\neps_a = 0.95\n", 1))
    assert cli.main(["check", str(case)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{case}: material.eps_a: the packing must keep" in err
