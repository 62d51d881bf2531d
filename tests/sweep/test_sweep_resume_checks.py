"""``sweep --resume`` brings a finished point's outputs to its store as ``run --resume`` does.

After a finished sweep, one point's ``history.csv`` deleted and another's
``frames/frame_00001.vtu``: ``--resume`` writes both again from the points'
``fields.nc`` (the points stay finished, their summaries untouched); a point
whose ``fields.nc`` no longer matches its checkpoint fails, with a reason.
"""

from __future__ import annotations

import json
from pathlib import Path

from sweep_helpers import BASE, point_dir, table, write

from shearband.cli import main
from shearband.io.layout import FIELDS_NC, FRAMES_DIR, HISTORY, SUMMARY

AXIS = '[sweep]\n"loading.q" = [1e-4, 1e-3, 1e-2]\n'


def _summaries(out: Path) -> dict[str, bytes]:
    return {p.parent.name: p.read_bytes() for p in out.glob(f"*/{SUMMARY}")}


def test_resume_rebuilds_the_exports_of_finished_points_and_refuses_a_torn_store(tmp_path: Path, capsys) -> None:
    path = write(tmp_path, BASE + AXIS)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    before = _summaries(out)
    history = point_dir(out, "loading.q=0.0001") / HISTORY
    frame = point_dir(out, "loading.q=0.001") / FRAMES_DIR / "frame_00001.vtu"
    kept = {history: history.read_bytes(), frame: frame.read_bytes()}
    history.unlink()
    frame.unlink()
    assert main(["sweep", str(path), "--out", str(out), "--resume", "--quiet"]) == 0
    assert {p: p.read_bytes() for p in kept} == kept
    assert all(r["status"] == "finished" for r in table(out))
    assert _summaries(out) == before  # nothing is said finished anew
    store = point_dir(out, "loading.q=0.01") / FIELDS_NC
    store.write_bytes(store.read_bytes()[:-8])  # a counted record cut
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--resume", "--quiet"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "loading.q=0.01 failed" in err[0] and "cannot resume" in err[0] and FIELDS_NC in err[0]
    rows = {r["loading.q"]: r for r in table(out)}
    assert rows["0.01"]["status"] == "failed" and FIELDS_NC in rows["0.01"]["reason"]
    assert rows["0.0001"]["status"] == rows["0.001"]["status"] == "finished"
    # --force starts the broken point over; then every point is whole and finished
    assert main(["sweep", str(path), "--out", str(out), "--force", "--quiet"]) == 0
    assert main(["sweep", str(path), "--out", str(out), "--resume", "--quiet"]) == 0
    assert all(r["status"] == "finished" for r in table(out))


def test_resume_of_a_whole_finished_sweep_reruns_nothing(tmp_path: Path) -> None:
    """Points whose outputs match their checkpoints: nothing to do, their files unchanged."""
    path = write(tmp_path, BASE + AXIS)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    files = {
        p: p.read_bytes()
        for p in out.rglob("*")
        if p.is_file() and p.name != "sweep.csv" and not p.name.startswith(".")
    }
    assert main(["sweep", str(path), "--out", str(out), "--resume", "--quiet"]) == 0
    assert {p: p.read_bytes() for p in files} == files
    assert all(json.loads(v)["status"] == "finished" for v in _summaries(out).values())


def test_resume_with_another_sweep_file_is_refused_and_changes_nothing(tmp_path: Path, capsys) -> None:
    """Another sweep file (or --set of the axes) that lacks points the directory holds: --resume
    used to re-index the directory silently, dropping the earlier points from points.json."""
    first = write(tmp_path, BASE + AXIS)
    out = tmp_path / "out"
    assert main(["sweep", str(first), "--out", str(out), "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    other = write(tmp_path, BASE + '[sweep]\n"initial.chi" = [0.1, 0.12]\n', "other.toml")
    capsys.readouterr()
    for argv in (
        ["sweep", str(other), "--out", str(out), "--resume"],
        ["sweep", str(first), "--out", str(out), "--resume", "--set", "sweep.loading.q=[1e-4, 1e-3]"],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        assert f"{out}: --resume: points.json lists " in err and f"(started from {first})" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == ["p000_q-1e-4", "p001_q-1e-3", "p002_q-0.01"]
    # a sweep extended by a value resumes: its earlier points are kept, the new one runs
    wider = ["--set", "sweep.loading.q=[1e-4, 1e-3, 1e-2, 2e-2]"]
    assert main(["sweep", str(first), "--out", str(out), "--resume", "--quiet", *wider]) == 0
    points = json.loads((out / "points.json").read_text())["points"]
    assert [p["label"] for p in points][:3] == ["loading.q=0.0001", "loading.q=0.001", "loading.q=0.01"]
    assert [r["status"] for r in table(out)] == ["finished"] * 4
