"""The documented range of every material and tapping parameter (docs/model.md, "Parameter ranges").

Every bound is accepted and everything beyond it refused with a
ParameterError naming the key; docs/model.md's table states the same
bounds; ``shearband check`` turns a refusal into one line naming the
section and key; and the chihat table, the one set-up whose work depends
on the parameters, is built in bounded work and keeps its accuracy at the
corners of the ranges of the VFT constants.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from reference import physics as ref

from shearband import cli
from shearband.errors import ParameterError
from shearband.physics import cell, chihat_table
from shearband.physics.params import MIN_TAPPING, MIN_VFT_WIDTH, PARAMETER_NAMES, RANGES, make_parameters

ROOT = Path(__file__).resolve().parents[2]
#: Most nodes a table can hold: TABLE_SEGMENTS segments of at most 2^_MAX_LEVEL intervals.
MAX_NODES = chihat_table.TABLE_SEGMENTS * 2**chihat_table._MAX_LEVEL + 1


def _base(name: str, value: float) -> dict[str, float]:
    """Overrides that put ``name`` at ``value`` with its partners (theta < chihat0 < chihatA) valid."""
    if name == "chihat0":
        return {"chihat0": value, "theta": 0.5 * value, "chihatA": value + 0.1}
    if name == "chihatA":
        return {"chihatA": value, "chihat0": 0.01, "theta": 0.0}
    if name == "theta":
        return {"theta": value, "chihat0": 1.0, "chihatA": 1.1}
    if name == "eps1":  # the compaction rule needs eps1 chihat0 < 1 - eps_a
        return {"eps1": value, "chihat0": 0.01, "chihatA": 0.11, "theta": 0.005}
    return {name: value}


def _material(name: str) -> str:
    """eps_a's upper end 1 is reachable only without the misalignment term (the compaction rule)."""
    return "glass" if name == "eps_a" else "sand"


def test_every_parameter_has_a_range():
    assert set(RANGES) == set(PARAMETER_NAMES)


@pytest.mark.parametrize("name", PARAMETER_NAMES)
def test_range_ends_accepted_and_beyond_refused(name):
    """Both ends of each range are accepted; just beyond either end is refused naming the key
    (theta's upper end is chihat0, excluded)."""
    low, high = RANGES[name]
    if name == "chihatA":  # its lower end is chihat0 + MIN_VFT_WIDTH (chihat0 = 0.01 here)
        low = 0.01 + MIN_VFT_WIDTH
    accepted = [low, high] if name != "theta" else [low, 0.999]
    if name == "rho":
        accepted.append(MIN_TAPPING)
    for value in accepted:
        p = make_parameters(_material(name), "on", _base(name, value))
        assert getattr(p, name) == value
    beyond = [-1e-300 if low == 0.0 else low * (1.0 - 1e-12), high * (1.0 + 1e-12), 1e19, -1e19, 1e300]
    if name == "theta":
        beyond[1] = 1.0  # = chihat0 here
    for value in beyond:
        with pytest.raises(ParameterError) as info:
            make_parameters(_material(name), "on", _base(name, value))
        assert info.value.key == name, (name, value, info.value.key)


def test_vft_width_is_bounded():
    """chihatA must exceed chihat0 by MIN_VFT_WIDTH (named chihatA)."""
    make_parameters("sand", "off", chihatA=0.3 + MIN_VFT_WIDTH)
    with pytest.raises(ParameterError) as info:
        make_parameters("sand", "off", chihatA=0.3 + 0.5 * MIN_VFT_WIDTH)
    assert info.value.key == "chihatA"


@pytest.mark.parametrize("rho", [5e-324, 1e-320, 1e-310, 0.5 * MIN_TAPPING])
def test_subnormal_tapping_is_refused(rho):
    """0 < rho < 1e-300 is refused naming rho (with it a tapped run failed in m_eq near yield);
    rho = 0 and rho = 1e-300 are accepted."""
    with pytest.raises(ParameterError) as info:
        make_parameters("sand", "off", rho=rho)
    assert info.value.key == "rho"
    assert make_parameters("sand", "off", rho=MIN_TAPPING).rho == MIN_TAPPING
    assert make_parameters("sand", "off", rho=0.0).rho == 0.0


def test_docs_table_states_the_ranges():
    """docs/model.md's "Parameter ranges" table gives each parameter the bounds of RANGES."""
    text = (ROOT / "docs" / "model.md").read_text()
    section = text.split("## Parameter ranges", 1)[1].split("\n## ", 1)[0]
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| (.+?) \|", section, re.M)}
    assert set(rows) == set(PARAMETER_NAMES)
    for name, (low, high) in RANGES.items():
        if name == "theta":
            assert rows[name] == f"`[{low:g}, chihat0)`"
        elif name == "chihatA":
            assert rows[name] == f"`[chihat0 + {MIN_VFT_WIDTH:g}, {high:g}]`"
        elif name == "rho":
            assert rows[name] == f"`{low:g}` or `[{MIN_TAPPING:g}, {high:g}]`"
        else:
            assert rows[name] == f"`[{low:g}, {high:g}]`", name


@pytest.mark.parametrize(
    "setting", ["material.A=1e19", "material.C0=1e-300", "material.q0=1e30", "material.chihat1=0", "tapping.rho=20"]
)
def test_check_refuses_with_one_line_naming_the_key(capsys, setting):
    """``shearband check CASE --set material.A=1e19`` (which used to pass, then hang building
    the chihat table) exits 2 with one line naming the key."""
    code = cli.main(["check", str(ROOT / "cases" / "sand_localizing.toml"), "--set", setting])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert setting.split("=")[0] + ": must lie in" in err


def test_case_file_refusal_names_the_file_and_key(capsys, tmp_path):
    """The same refusal from a case file is one line ``FILE: material.A: ...``."""
    text = (ROOT / "cases" / "sand_localizing.toml").read_text()
    case = tmp_path / "case.toml"
    case.write_text(text.replace("[material]\n", "[material]\nA = 1e19\n", 1))
    assert cli.main(["check", str(case)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{case}: material.A: must lie in" in err


@pytest.mark.parametrize(
    "chihat0, chihat1, width, a",
    [
        (0.3, 0.02, 0.03, 2.0),  # Table I
        (0.01, 1e-6, 1e-4, 1e-3),  # narrowest alpha_eff, weakest A: one segment left to Newton
        (1.0, 1e-6, 1e-4, 1e-3),
        (1.0, 1.0, 9.0, 1e3),
        (0.01, 1.0, 1e-4, 1e3),
    ],
)
def test_table_at_the_corners_is_bounded_and_accurate(chihat0, chihat1, width, a):
    """At corners of the VFT constants' ranges the table holds at most MAX_NODES nodes (its
    build does bounded work: at most 2.8 s measured over the ranges, docs/model.md) and chihat
    from it is within 1e-13 of the Newton inversion in ln(chihat - chihat0), over every
    u = ln ln(q0/q) of its range; segments the table cannot resolve go to Newton."""
    p = make_parameters(
        "sand", "off", chihat0=chihat0, chihat1=chihat1, chihatA=chihat0 + width, A=a, theta=0.5 * chihat0
    )
    table = chihat_table.chihat_table(p)
    assert table.nodes <= MAX_NODES
    u = np.random.default_rng(5).uniform(*chihat_table.TABLE_U_RANGE, 4000)
    c, arrays = cell.constants(p), (table.rows, table.seg_scale, table.seg_base, table.exact)
    x = np.array([cell.excess(lr, c, *arrays)[0] for lr in np.exp(u)])
    x_ref = cell.run(cell.NEWTON, c, cell.column(np.exp(u)))[cell.NEWTON_X]
    assert np.all(np.abs(np.log(x) - np.log(x_ref)) <= 1.2e-13)
    g = ref._g(x_ref, p)[0]
    np.testing.assert_allclose(g, np.exp(u), rtol=1e-13)
