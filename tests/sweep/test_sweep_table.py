"""sweep.csv follows history.csv's missing-value convention: empty cells, a true/false band column."""

from __future__ import annotations

import math
from pathlib import Path

from sweep_helpers import BASE, history, table, write

from shearband.cli import main
from shearband.physics.observables import MISSING_COLUMNS, UNDEFINED_AT_REST
from shearband.sweep.table import HISTORY_OBSERVABLES, OBSERVABLES, _cell, _history_cell


def test_history_cells_become_sweep_cells() -> None:
    """NaN (missing) is an empty cell, band true/false, band_count an integer, numbers by repr."""
    assert _cell(_history_cell("band_width", math.nan)) == ""
    assert _cell(_history_cell("hom_chi_qband", math.nan)) == ""
    assert _cell(_history_cell("band_width", None)) == ""
    assert _cell(_history_cell("band", 1.0)) == "true" and _cell(_history_cell("band", 0.0)) == "false"
    assert _cell(_history_cell("band_count", 2.0)) == "2"
    assert _cell(_history_cell("band_width", 0.1 + 0.2)) == repr(0.1 + 0.2)
    assert {"band", "band_extent", "band_count"} <= set(HISTORY_OBSERVABLES) <= set(OBSERVABLES)


def test_sweep_rows_with_and_without_a_band(tmp_path: Path) -> None:
    """A uniform layer (perturbation 0: no band) and a seeded one (a band) at strain 0.004: the
    first row has band false and empty band measures and theory, the second band true and
    every band measure; each cell is the text of its point's history.csv row."""
    path = write(tmp_path, BASE + '[sweep]\n"initial.perturbation" = [0.0, 0.1]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    uniform, banded = table(out)
    assert uniform["band"] == "false" and uniform["band_count"] == "0"
    for column in (MISSING_COLUMNS - set(UNDEFINED_AT_REST)) & set(uniform):
        assert uniform[column] == "", column
    assert float(uniform["band_contrast"]) == 1.0  # (it flows: contrast and participation are defined)
    assert float(uniform["participation_width"]) == 100.0
    assert banded["band"] == "true" and int(banded["band_count"]) >= 1
    assert all(banded[c] != "" for c in MISSING_COLUMNS if c in banded)
    for row in (uniform, banded):
        last = history(out / row["directory"])[-1]
        assert float(last["strain"]) == float(row["strain"]) == 0.004
        for column in HISTORY_OBSERVABLES + ["hom_chi_qband", "hom_s_qband", "hom_v_qband"]:
            assert row[column] == last[column], column
