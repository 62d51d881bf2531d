"""Sweep expansion: axes as lists and ranges, extract strains, labels, and one-line errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from shearband.case.validation import load_case
from shearband.cli import main
from shearband.errors import InputError
from shearband.sweep.plan import load_sweep_plan

MINIMAL = """\
[loading]
q = 1e-3
strain = 1.0
"""


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def load_sweep(path, overrides=()) -> list:
    """``(label, case)`` per point."""
    return [(p.label, p.case) for p in load_sweep_plan(path, overrides).points]


def sweep_error(path: Path, overrides: list[str] = ()) -> str:
    with pytest.raises(InputError) as info:
        load_sweep_plan(path, overrides)
    message = str(info.value)
    assert "\n" not in message
    return message


# ---------------------------------------------------------------- lists


def test_product_of_lists_first_key_slowest(tmp_path: Path) -> None:
    text = MINIMAL + '[sweep]\n"loading.q" = [1e-4, 1e-3]\ninitial.chi = [0.1, 0.2, 0.25]\n'
    path = write(tmp_path, text)
    points = load_sweep(path)
    assert len(points) == 6
    assert points[0][0] == "loading.q=0.0001,initial.chi=0.1"
    assert points[-1][0] == "loading.q=0.001,initial.chi=0.25"
    assert points[0][1].loading.q == 1e-4 and points[-1][1].initial.chi == 0.25
    assert len({case.fingerprint() for _, case in points}) == 6
    with pytest.raises(InputError) as info:
        load_case(path)
    assert "use `shearband sweep`" in str(info.value)
    assert len(load_sweep(path, ["sweep.loading.q=[1e-4]"])) == 3
    with pytest.raises(InputError) as info:
        load_sweep(path, ["loading.q=2e-3"])
    assert str(info.value).startswith("--set: loading.q")


def test_invalid_point_and_bad_axes(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL + '[sweep]\n"loading.q" = [1e-4, 3.0]\n')
    message = sweep_error(path)
    assert message.startswith(f"{path}: sweep.loading.q: ") and "loading.q=3.0" in message
    for body, key in [
        ('"loading.qq" = [1]', "sweep.loading.qq"),
        ('"loading.q" = []', "sweep.loading.q"),
        ('"loading.q" = 1e-3', "sweep.loading.q"),
        ('"loading.q" = [1e-3, 1e-3]', "sweep.loading.q"),
        ('"nope.q" = [1]', "sweep.nope.q"),
    ]:
        assert key in sweep_error(write(tmp_path, MINIMAL + "[sweep]\n" + body + "\n", "s.toml"))
    with pytest.raises(InputError):
        load_sweep(write(tmp_path, MINIMAL, "plain.toml"))


def test_sweep_given_as_a_dict_omega() -> None:
    data = {"loading": {"q": 1e-3, "strain": 1.0}, "sweep": {"loading.omega": [1.0, 2.0]}}
    points = load_sweep(data)
    assert [case.q_source for _, case in points] == ["omega", "omega"]
    assert points[1][1].loading.q == pytest.approx(2 * points[0][1].loading.q)


# ---------------------------------------------------------------- ranges


def test_log_range_is_evenly_spaced_in_log_with_exact_ends(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL + '[sweep]\n"loading.q" = { log = [1e-5, 1e-1, 9] }\n')
    plan = load_sweep_plan(path)
    q = np.array([p.case.loading.q for p in plan.points])
    assert len(q) == 9 and q[0] == 1e-5 and q[-1] == 1e-1
    np.testing.assert_allclose(np.log10(q), np.linspace(-5.0, -1.0, 9), rtol=0, atol=1e-11)
    assert plan.points[4].label == "loading.q=0.001"  # rounded, not 0.0010000000000000002
    assert plan.keys == ("loading.q",)


def test_lin_range_and_integer_ranges(tmp_path: Path) -> None:
    text = MINIMAL + ('[sweep]\n"initial.chi" = { lin = [0.05, 0.2, 4] }\n"layer.cells" = { log = [50, 800, 5] }\n')
    plan = load_sweep_plan(write(tmp_path, text))
    chis = sorted({p.case.initial.chi for p in plan.points})
    np.testing.assert_allclose(chis, [0.05, 0.1, 0.15, 0.2], rtol=1e-12)
    cells = [p.values["layer.cells"] for p in plan.points[:5]]
    assert cells == [50, 100, 200, 400, 800] and all(type(c) is int for c in cells)
    assert len(plan.points) == 20


def test_ranges_beside_lists_and_nested_tables(tmp_path: Path) -> None:
    quoted = MINIMAL + ('[sweep]\n"loading.q" = { log = [1e-4, 1e-2, 3] }\n"tapping.preset" = ["off", "on"]\n')
    nested = MINIMAL + ('[sweep.loading.q]\nlog = [1e-4, 1e-2, 3]\n[sweep.tapping]\npreset = ["off", "on"]\n')
    a = load_sweep(write(tmp_path, quoted, "a.toml"))
    b = load_sweep(write(tmp_path, nested, "b.toml"))
    assert [label for label, _ in a] == [label for label, _ in b]
    assert [label for label, _ in a][:2] == [
        "loading.q=0.0001,tapping.preset=off",
        "loading.q=0.0001,tapping.preset=on",
    ]
    assert len(a) == 6


@pytest.mark.parametrize(
    "spec, words",
    [
        ("{ log = [] }", "empty range"),
        ("{ lin = [0.1, 0.2, 0] }", "n >= 1"),
        ("{ lin = [0.1, 0.2, -3] }", "n >= 1"),
        ("{ log = [0.0, 1e-2, 3] }", "first > 0"),
        ("{ log = [1e-4, -1e-2, 3] }", "first > 0"),
        ("{ log = [1e-4, 1e-2] }", "[first, last, n]"),
        ("{ log = [1e-4, 1e-2, 2.5] }", "integer n"),
        ("{ lin = ['a', 1e-2, 3] }", "finite numbers"),
        ("{ logg = [1e-4, 1e-2, 3] }", "one key"),
        ("{ log = [1e-4, 1e-2, 3], lin = [1e-4, 1e-2, 3] }", "one key"),
        ("{ lin = [1e-4, 1e-2, 1] }", "one value"),
        ("{ lin = [1e-3, 1e-3, 2] }", "listed twice"),
    ],
)
def test_bad_range_is_one_line_exit_2_nothing_created(tmp_path: Path, capsys, spec: str, words: str) -> None:
    path = write(tmp_path, MINIMAL + f'[sweep]\n"loading.q" = {spec}\n')
    message = sweep_error(path)
    assert message.startswith(f"{path}: sweep.loading.q: ") and words in message
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}: sweep.loading.q" in err[0]
    assert not out.exists()


def test_range_override_names_set(tmp_path: Path) -> None:
    path = write(tmp_path, MINIMAL + '[sweep]\n"loading.q" = [1e-4]\n')
    assert len(load_sweep(path, ["sweep.loading.q={ lin = [1e-3, 2e-3, 3] }"])) == 3
    assert len(load_sweep(path, ["sweep.loading.q.log=[1e-4, 1e-2, 5]"])) == 5
    message = sweep_error(path, ["sweep.loading.q={ log = [1e-4, 0.0, 3] }"])
    assert message.startswith("--set: sweep.loading.q: ")


# ---------------------------------------------------------------- extract strains


def test_extract_strains_become_output_strains(tmp_path: Path) -> None:
    text = MINIMAL.replace("strain = 1.0", "strain = 1.0\n") + (
        '[output]\nstrains = [0.75]\n[sweep]\n"loading.q" = [1e-4, 1e-3]\n[sweep.extract]\nstrains = [1.0, 0.2, 0.5]\n'
    )
    plan = load_sweep_plan(write(tmp_path, text))
    assert plan.extract == (0.2, 0.5, 1.0)
    for point in plan.points:
        assert point.case.output.strains == (0.2, 0.5, 0.75, 1.0)
    plain = load_sweep_plan(write(tmp_path, MINIMAL + '[sweep]\n"loading.q" = [1e-4]\n', "p.toml"))
    assert plain.extract == () and plain.points[0].case.output.strains == ()
    changed = load_sweep_plan(write(tmp_path, text), ["sweep.extract.strains=[0.3]"])
    assert changed.extract == (0.3,) and changed.points[0].case.output.strains == (0.3, 0.75)


@pytest.mark.parametrize(
    "extract, words",
    [
        ("strains = [0.5, 1.5]", "1.5 is outside (0, loading.strain = 1.0]"),
        ("strains = [0.0]", "0.0 is outside"),
        ("strains = []", "non-empty list"),
        ("strains = [true]", "finite numbers"),
        ("strain = [0.5]", "unknown key"),
    ],
)
def test_bad_extract_strains(tmp_path: Path, capsys, extract: str, words: str) -> None:
    path = write(tmp_path, MINIMAL + '[sweep]\n"loading.q" = [1e-4]\n[sweep.extract]\n' + extract + "\n")
    message = sweep_error(path)
    assert message.startswith(f"{path}: sweep.extract.") and words in message
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()


def test_extract_strain_checked_at_every_point(tmp_path: Path) -> None:
    """With loading.strain swept, the point whose strain is too short is named."""
    text = MINIMAL + ('[sweep]\n"loading.strain" = [1.0, 0.4]\n[sweep.extract]\nstrains = [0.5]\n')
    message = sweep_error(write(tmp_path, text))
    assert "sweep.extract.strains" in message and "loading.strain=0.4" in message
    assert "loading.strain = 0.4]" in message


def test_labels_read_back_the_values(tmp_path: Path) -> None:
    """Each label lists key=value for every axis, and the case holds that value."""
    text = MINIMAL + ('[sweep]\n"loading.q" = { log = [1e-4, 1e-2, 3] }\n"tapping.preset" = ["off", "on"]\n')
    for point in load_sweep_plan(write(tmp_path, text)).points:
        parts = dict(item.split("=") for item in point.label.split(","))
        assert math.isclose(float(parts["loading.q"]), point.case.loading.q, rel_tol=1e-15)
        assert parts["tapping.preset"] == point.case.params.tapping
