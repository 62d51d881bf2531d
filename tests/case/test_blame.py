"""Which input a rule between keys blames: ``--set`` when a key the rule reads was given there.

A rule between keys (:class:`~shearband.errors.CrossKeyError`) names every key it reads, so that
an error caused by an override names ``--set`` and the overridden key, then the rule's own key
from the file: ``--set: material.eps0: loading.mode (from case.toml): rigid loading cannot ...``.
These overrides used to be blamed on the case file, which does not hold them.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from shearband import cli
from shearband.case.validation import load_case
from shearband.errors import InputError
from shearband.sweep.plan import load_sweep_plan

ROOT = Path(__file__).resolve().parents[2]
RIGID = ROOT / "cases" / "sand_rigid.toml"


@pytest.mark.parametrize(
    "setting, rule",
    [
        ("material.eps0=0.1", "loading.mode"),  # the rigid drive's capacity reads the material
        ("initial.width=0.1", "loading.mode"),  # ... the seed's width
        ("initial.center=0", "loading.mode"),  # ... and where it sits
        ("layer.width=1000", "loading.mode"),  # ... and the layer
        ("material.chihat0=0.1", "tapping.theta"),  # theta < chihat0: theta is the preset's
    ],
)
def test_a_rule_broken_by_an_override_names_set_and_the_key(capsys, setting: str, rule: str) -> None:
    assert load_case(RIGID)  # the file alone is a valid case
    assert cli.main(["check", str(RIGID), "--set", setting]) == 2
    err = capsys.readouterr().err
    key = setting.partition("=")[0]
    assert err.startswith(f"shearband: error: --set: {key}: {rule} (from {RIGID}): "), err
    assert err.count("\n") == 1


def test_a_rule_the_file_breaks_alone_names_the_file(tmp_path: Path) -> None:
    """The same rule broken by the file's own values, with an override of an unrelated key."""
    case = tmp_path / "case.toml"
    case.write_text(RIGID.read_text().replace("perturbation = 0.1 ", "perturbation = 0.0 "))
    with pytest.raises(InputError) as caught:
        load_case(case, ["output.every=0.01"])
    assert str(caught.value).startswith(f"{case}: loading.mode: rigid loading cannot carry")


def test_a_single_parameter_out_of_range_names_its_source(tmp_path: Path) -> None:
    """theta above the preset chihat0 is theta's own fault: the file or --set that gave it."""
    case = tmp_path / "case.toml"
    case.write_text(RIGID.read_text().replace('preset = "off"', 'preset = "off"\ntheta = 0.35'))
    with pytest.raises(InputError) as caught:
        load_case(case, ["material.eps0=1.0"])
    assert str(caught.value).startswith(f"{case}: tapping.theta: must satisfy")
    with pytest.raises(InputError) as caught:
        load_case(RIGID, ["tapping.theta=0.35", "material.eps0=1.0"])
    assert str(caught.value).startswith("--set: tapping.theta: must satisfy")


def test_extra_frames_given_by_set_are_named(tmp_path: Path) -> None:
    """layer.cells x frames counts output.strains too."""
    many = "[" + ", ".join(f"{(k + 1) * 1e-5:.5f}" for k in range(5000)) + "]"
    with pytest.raises(InputError) as caught:
        load_case(RIGID, ["layer.cells=400000", "output.every=1.0", f"output.strains={many}"])
    assert str(caught.value).startswith("--set: ")  # every key of the rule was given by --set here
    case = tmp_path / "case.toml"
    case.write_text(RIGID.read_text().replace("cells = 400 ", "cells = 400000 "))
    with pytest.raises(InputError) as caught:
        load_case(case, [f"output.strains={many}"])
    assert str(caught.value).startswith("--set: output.strains: layer.cells (from "), str(caught.value)


def test_a_sweep_point_keeps_the_rule_s_keys(tmp_path: Path) -> None:
    """A sweep point's error names --set as the single case does (the rule's keys are kept)."""
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(RIGID.read_text() + '\n[sweep]\n"initial.chi" = [0.1, 0.12]\n')
    with pytest.raises(InputError) as caught:
        load_sweep_plan(sweep, ["material.eps0=0.1"])
    text = str(caught.value)
    assert text.startswith(f"--set: material.eps0: loading.mode (from {sweep}): at sweep point initial.chi=0.1: "), text
