"""Sweep plans: the point cap before any value is made, and duplicates refused by what they mean."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from shearband.errors import InputError
from shearband.sweep import axes as sweep_axes
from shearband.sweep.plan import MAX_SWEEP_POINTS, load_sweep_plan

MINIMAL = """\
[loading]
q = 1e-3
strain = 1.0
"""


def error(tmp_path: Path, sweep: str) -> str:
    path = tmp_path / "case.toml"
    path.write_text(MINIMAL + "[sweep]\n" + sweep + "\n", encoding="utf-8")
    with pytest.raises(InputError) as info:
        load_sweep_plan(path)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: ")
    return message


def _no_values_made(monkeypatch) -> None:
    """Make every making of an axis's values (a range's or a list's) fail the test."""

    def made(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("an axis's values were made")

    monkeypatch.setattr(sweep_axes.Axis, "values", made)
    monkeypatch.setattr(sweep_axes.Range, "values", made)


@pytest.mark.parametrize(
    "axes",
    [
        '"initial.chi" = { lin = [0.05, 0.2, 1000000] }',
        '"initial.chi" = { lin = [0.05, 0.2, 1000000000000] }',
        '"initial.chi" = { lin = [0.05, 0.2, 1000] }\n"loading.q" = { log = [1e-5, 1e-2, 1000] }',
    ],
)
def test_point_cap_is_checked_from_the_axis_lengths_first(tmp_path: Path, axes: str, monkeypatch) -> None:
    """A huge range is refused from its length alone: no value is made (nor checked for duplicates)."""
    _no_values_made(monkeypatch)
    message = error(tmp_path, axes)
    assert "sweep: expands to" in message and f"(at most {MAX_SWEEP_POINTS})" in message


def test_long_lists_are_checked_in_one_pass(tmp_path: Path, monkeypatch) -> None:
    """A list at the cap whose last value repeats the first is named after one look at each value;
    a longer one is counted without a look at any."""
    looks = []
    canonical = sweep_axes._canonical

    def counted(value: Any) -> Any:
        looks.append(value)
        return canonical(value)

    monkeypatch.setattr(sweep_axes, "_canonical", counted)
    values = ", ".join(repr(0.1 + 1e-7 * k) for k in range(MAX_SWEEP_POINTS - 1)) + ", 0.1"
    message = error(tmp_path, f'"initial.chi" = [{values}]')
    assert "sweep.initial.chi: value 0.1 is listed twice" in message
    assert len(looks) == MAX_SWEEP_POINTS  # each value once: no pairwise comparison
    _no_values_made(monkeypatch)
    data = {"loading": {"q": 1e-3, "strain": 1.0}, "sweep": {"initial.chi": [0.1 + 1e-9 * k for k in range(1_000_000)]}}
    with pytest.raises(InputError, match="expands to 1000000 points"):
        load_sweep_plan(data)
    assert len(looks) == MAX_SWEEP_POINTS


@pytest.mark.parametrize(
    "axes, words",
    [
        ('"loading.mu" = [20, 20.0]', "sweep.loading.mu: value 20.0 is listed twice (as 20 and 20.0)"),
        ('"layer.cells" = [40, 40.0]', "sweep.layer.cells: value 40.0 is listed twice (as 40 and 40.0)"),
        ('"loading.mu" = [20, 30, 20]', "sweep.loading.mu: value 20 is listed twice"),
        ('"tapping.preset" = ["on", "on"]', "sweep.tapping.preset: value on is listed twice"),
        (
            '"loading.q" = [1e-3]\n[sweep.loading]\nq = [2e-3]',
            'sweep.loading.q: is given twice ("loading.q" and [sweep.loading] q)',
        ),
        (
            '"loading.q" = { log = [1e-4, 1e-2, 3] }\n[sweep.loading.q]\nlin = [1e-4, 1e-2, 3]',
            "sweep.loading.q: is given twice",
        ),
    ],
)
def test_duplicates_are_refused_naming_the_key(tmp_path: Path, axes: str, words: str) -> None:
    assert words in error(tmp_path, axes)


def test_integer_range_names_the_value_that_is_not_whole(tmp_path: Path) -> None:
    message = error(tmp_path, '"layer.cells" = { lin = [40, 41, 3] }')
    assert "sweep.layer.cells: lin = [40, 41, 3] gives 40.5, not an integer" in message
    assert "40.0" not in message
    path = tmp_path / "ok.toml"
    path.write_text(MINIMAL + '[sweep]\n"layer.cells" = { lin = [40.0, 60.0, 3] }\n', encoding="utf-8")
    cells = [p.values["layer.cells"] for p in load_sweep_plan(path).points]
    assert cells == [40, 50, 60] and all(type(c) is int for c in cells)
    path.write_text(MINIMAL + '[sweep]\n"loading.strain" = { lin = [1, 2, 3] }\n', encoding="utf-8")
    assert [p.values["loading.strain"] for p in load_sweep_plan(path).points] == [1.0, 1.5, 2.0]
