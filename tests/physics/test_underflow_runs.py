"""Runs whose flow underflows: legal physics that must run to the end with defined observables.

``tapping.rho = 1e-200`` (or 1e-300) lets a compact layer below its yield
stress creep at about 1e-205: every observable of such a state is defined
(docs/model.md, "Band observables"), so the run finishes (exit 0) with
finite numbers in history.csv and summary.json.  These used to stop with
exit 3 (0/0 in participation_width).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from run_helpers import history_cell_ok

from shearband import cli
from shearband.io import layout

ROOT = Path(__file__).resolve().parents[2]


def _finite(value) -> bool:
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


@pytest.mark.parametrize("rho", ["1e-200", "1e-300"])
def test_tiny_tapping_runs_to_the_end(tmp_path, capsys, rho):
    out = tmp_path / "run"
    code = cli.main(
        [
            "run",
            str(ROOT / "cases" / "sand_localizing.toml"),
            "--out",
            str(out),
            "--quiet",
            "--set",
            f"tapping.rho={rho}",
            "--set",
            "layer.cells=32",
            "--set",
            "loading.strain=0.02",
            "--set",
            "output.every=0.01",
        ]
    )
    err = capsys.readouterr().err
    assert code == 0, err
    with open(out / layout.HISTORY, newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 3
    assert all(history_cell_ok(k, v) for row in rows for k, v in row.items())
    summary = json.loads((out / layout.SUMMARY).read_text())
    assert _finite(summary)
    assert float(rows[-1]["participation_width"]) > 0.0
