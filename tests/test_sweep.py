"""``shearband sweep``: a product sweep writes one complete run per point."""
from __future__ import annotations

import json
from pathlib import Path

from shearband.cli import main

SWEEP = Path(__file__).resolve().parents[1] / "cases" / "sweeps" / "sand_rate_sweep.toml"


def test_sweep_runs_every_point(tmp_path, capsys):
    """Two workers run the 6-point rate x tapping sweep (shortened); each point's
    summary records its own q_b and tapping state, and every run finished."""
    out = tmp_path / "sweep"
    code = main(["sweep", str(SWEEP), "--out", str(out), "--workers", "2",
                 "--set", "loading.strain=0.004", "--set", "output.every=0.002", "--set", "layer.cells=40"])
    assert code == 0
    dirs = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(dirs) == 6
    seen = set()
    for d in dirs:
        summary = json.loads((d / "summary.json").read_text())
        assert summary["status"] == "finished"
        seen.add((summary["q_b"], summary["case"]["tapping"]["preset"]))
        assert (d / "fields.pvd").is_file() and (d / "history.csv").is_file()
    assert seen == {(q, t) for q in (1e-4, 1e-3, 1e-2) for t in ("off", "on")}


def test_sweep_with_a_bad_point_runs_nothing(tmp_path, capsys):
    """A sweep value out of range is reported (exit 2, one line) before any run starts."""
    out = tmp_path / "sweep"
    code = main(["sweep", str(SWEEP), "--out", str(out), "--set", "sweep.loading.q=[1e-3, 5.0]"])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "loading.q" in err
    assert not out.exists()
