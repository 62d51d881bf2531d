"""``shearband sweep``: runs per point, sweep.csv, failures, resume, force, workers, Dask, signals."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from run_helpers import on_a_terminal
from sweep_helpers import BASE, alive, descendants, history, point_dir, table, write

from shearband.cli import main
from shearband.io.layout import POINT_NAME_MAX, point_names, read_sweep_points
from shearband.run import directory as run_directory
from shearband.sweep import backend as sweep_module
from shearband.sweep.table import OBSERVABLES

ROOT = Path(__file__).resolve().parents[2]
RATE_SWEEP = ROOT / "cases" / "sweeps" / "sand_rate_sweep.toml"
SHORT = ["--set", "loading.strain=0.004", "--set", "output.every=0.002", "--set", "layer.cells=40"]


def summaries(out: Path) -> dict[str, bytes]:
    """Each point's ``summary.json`` by the point's label (points.json maps labels to directories)."""
    points = read_sweep_points(out)
    assert points is not None
    return {
        p.label: (out / p.directory / "summary.json").read_bytes()
        for p in points.points
        if (out / p.directory / "summary.json").is_file()
    }


def test_two_workers_run_every_point(tmp_path: Path) -> None:
    """The 6-point rate x tapping sweep (shortened) on two workers: each point's summary
    records its own q_b and tapping state, and sweep.csv has a finished row per point."""
    out = tmp_path / "sweep"
    assert main(["sweep", str(RATE_SWEEP), "--out", str(out), "--workers", "2", *SHORT]) == 0
    dirs = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(dirs) == 6
    seen = set()
    for d in dirs:
        summary = json.loads((d / "summary.json").read_text())
        assert summary["status"] == "finished"
        seen.add((summary["q_b"], summary["case"]["tapping"]["preset"]))
        assert (d / "fields.pvd").is_file() and (d / "history.csv").is_file()
    assert seen == {(q, t) for q in (1e-4, 1e-3, 1e-2) for t in ("off", "on")}
    rows = table(out)
    assert list(rows[0])[:2] == ["loading.q", "tapping.preset"]
    assert list(rows[0])[2 : 2 + len(OBSERVABLES)] == OBSERVABLES
    assert {(float(r["loading.q"]), r["tapping.preset"]) for r in rows} == seen
    for row in rows:
        assert row["status"] == "finished" and float(row["strain"]) == 0.004
        final = history(out / row["directory"])[-1]
        assert float(row["stress"]) == float(final["stress"])
        assert float(row["wall_time"]) > 0.0


def test_extract_strains_rows_from_history(tmp_path: Path) -> None:
    """Extract strains off the regular frames get frames of their own, and one row each."""
    path = write(
        tmp_path, BASE + '[sweep]\n"loading.q" = { log = [1e-4, 1e-2, 2] }\n[sweep.extract]\nstrains = [0.003, 0.001]\n'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    rows = table(out)
    assert [(r["loading.q"], r["strain"]) for r in rows] == [
        ("0.0001", "0.001"),
        ("0.0001", "0.003"),
        ("0.01", "0.001"),
        ("0.01", "0.003"),
    ]
    for row in rows:
        frames = {float(h["strain"]): h for h in history(out / row["directory"])}
        frame = frames[float(row["strain"])]  # a frame exactly at the extract strain
        for column in ("stress", "band_width", "dilation"):
            if column in frame:
                assert row[column] == frame[column]  # the same text; empty where missing
        summary = json.loads((out / row["directory"] / "summary.json").read_text())
        theory = summary["homogeneous_theory"]["at_q_b"]
        assert float(row["hom_chi_qb"]) == theory["chi_ss"]
        assert float(row["hom_s_qb"]) == theory["s_over_p"]


def test_failing_points_are_named_and_the_others_go_on(tmp_path: Path, capsys, monkeypatch) -> None:
    """One point stops in its first step (exit 3), one raises inside the worker; the
    third finishes; each failure is one stderr line with label and reason; exit 3."""
    path = write(tmp_path, BASE + '[sweep]\n"numerics.dt_min" = [1e-12, 2.0, 1e-11]\n')
    real = run_directory.run_case

    def flaky(case, out_dir, **kwargs):
        if case.numerics.dt_min == 1e-11:
            raise RuntimeError("disk on fire")
        return real(case, out_dir, **kwargs)

    monkeypatch.setattr(run_directory, "run_case", flaky)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "Traceback" not in "".join(err)
    assert "numerics.dt_min=2.0 failed" in err[0] and "dt_min" in err[0]
    assert "numerics.dt_min=1e-11 failed" in err[1] and "RuntimeError: disk on fire" in err[1]
    rows = {r["numerics.dt_min"]: r for r in table(out)}
    assert rows["1e-12"]["status"] == "finished" and rows["1e-12"]["reason"] == ""
    assert rows["2.0"]["status"] == "stopped" and "dt_min" in rows["2.0"]["reason"]
    assert rows["1e-11"]["status"] == "failed" and "disk on fire" in rows["1e-11"]["reason"]
    assert rows["1e-11"]["stress"] == ""  # no run: the cell stays empty
    # --resume: the stopped point is not rerun (it would stop again) but still counts as failed
    before = summaries(out)
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "numerics.dt_min=2.0 failed" in err[0] and "disk on fire" in err[1]
    assert summaries(out) == before


def test_resume_reruns_only_what_is_missing(tmp_path: Path, capsys) -> None:
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-4, 1e-3, 1e-2]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    before = summaries(out)
    assert main(["sweep", str(path), "--out", str(out)]) == 2  # neither --force nor --resume
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--resume" in err[0]
    assert summaries(out) == before
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 0
    assert summaries(out) == before  # nothing rerun
    victim = "loading.q=0.001"
    for entry in sorted(point_dir(out, victim).rglob("*"), reverse=True):
        entry.rmdir() if entry.is_dir() else entry.unlink()
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 0
    after = summaries(out)
    assert {k: v for k, v in after.items() if k != victim} == {k: v for k, v in before.items() if k != victim}
    assert json.loads(after[victim])["status"] == "finished"
    assert all(r["status"] == "finished" for r in table(out))
    other = write(
        tmp_path, BASE.replace("cells = 40", "cells = 41") + '[sweep]\n"loading.q" = [1e-4, 1e-3, 1e-2]\n', "other.toml"
    )
    capsys.readouterr()
    assert main(["sweep", str(other), "--out", str(out), "--resume"]) == 2
    assert "another case" in capsys.readouterr().err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGUSR2])
def test_force_replaces_a_point_only_when_it_starts(tmp_path: Path, monkeypatch, signum: int) -> None:
    """A --force sweep stopped by a signal (SIGTERM, or any other that would end the process)
    as its first point starts keeps the finished points it had not reached, and the first point
    stops at once (checkpointed, interrupted: it used to run to its end); --resume then continues
    it and reruns nothing that is finished."""
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-4, 1e-3, 1e-2]\n')
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 0
    before = summaries(out)
    real = run_directory.run_case

    def terminated(case, out_dir, **kwargs):
        os.kill(os.getpid(), signum)  # arrives while the first point starts
        return real(case, out_dir, **kwargs)

    monkeypatch.setattr(run_directory, "run_case", terminated)
    assert main(["sweep", str(path), "--out", str(out), "--force"]) == 128 + signum
    after = summaries(out)
    assert after["loading.q=0.001"] == before["loading.q=0.001"]
    assert after["loading.q=0.01"] == before["loading.q=0.01"]
    assert json.loads(after["loading.q=0.0001"])["status"] == "interrupted"  # started over, stopped at once
    monkeypatch.setattr(run_directory, "run_case", real)
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 0
    resumed = summaries(out)
    assert {k: v for k, v in resumed.items() if k != "loading.q=0.0001"} == {
        k: v for k, v in after.items() if k != "loading.q=0.0001"
    }
    assert json.loads(resumed["loading.q=0.0001"])["status"] == "finished"


#: Twelve one-value axes, each value a long decimal: the label is longer than a file name may be.
LONG_AXES = {
    "loading.q": "0.00100000000000001",
    "loading.mu": "300.000000000001",
    "loading.strain": "0.00400000000000001",
    "initial.chi": "0.100000000000001",
    "initial.perturbation": "0.100000000000001",
    "initial.center": "50.0000000000001",
    "initial.width": "2.00000000000001",
    "layer.width": "100.000000000001",
    "transport.c0": "1.00000000000001",
    "transport.ell": "1.00000000000001",
    "numerics.rtol": "0.000100000000000001",
    "numerics.newton_tol": "1.00000000000001e-10",
}


def test_long_labels_get_numbered_directories(tmp_path: Path) -> None:
    """A label too long for a directory name: every point is pNNN alone, mapped in points.json."""
    text = BASE + "[sweep]\n" + "".join(f'"{k}" = [{v}]\n' for k, v in LONG_AXES.items())
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out)]) == 0
    points = json.loads((out / "points.json").read_text())["points"]
    assert len(points) == 1 and points[0]["directory"] == "p000"
    assert len(points[0]["label"]) > POINT_NAME_MAX
    assert points[0]["values"]["initial.chi"] == float(LONG_AXES["initial.chi"])
    assert json.loads((out / "p000" / "summary.json").read_text())["status"] == "finished"
    row = table(out)[0]
    assert row["directory"] == "p000" and row["initial.chi"] == LONG_AXES["initial.chi"]


def test_directory_names_of_values_that_clean_alike_stay_distinct() -> None:
    """Text values that read alike once cleaned (a/b, a_b) keep distinct names by their index."""
    names = point_names(["tapping.preset"], [{"tapping.preset": "a/b"}, {"tapping.preset": "a_b"}])
    assert names == ["p000_tapping-a-b", "p001_tapping-a-b"]
    assert point_names(["loading.q"], [{"loading.q": 0.1}, {"loading.q": 0.2}]) == ["p000_q-0.1", "p001_q-0.2"]


def test_workers_capped_at_the_cores(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setattr(sweep_module, "cores_available", lambda: 1)
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-3]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "8"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["shearband: --workers 8 capped at 1, the cores available"]


def test_dask_local_cluster(tmp_path: Path) -> None:
    """The same points on a one-worker Dask LocalCluster give the same results as in-process."""
    pytest.importorskip("distributed")
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-4, 1e-2]\n')
    serial, dask = tmp_path / "serial", tmp_path / "dask"
    assert main(["sweep", str(path), "--out", str(serial)]) == 0
    assert main(["sweep", str(path), "--out", str(dask), "--scheduler", "local", "--workers", "1"]) == 0
    drop = ("wall_time",)
    assert [{k: v for k, v in r.items() if k not in drop} for r in table(dask)] == [
        {k: v for k, v in r.items() if k not in drop} for r in table(serial)
    ]


def test_unreachable_scheduler(tmp_path: Path, capsys, monkeypatch) -> None:
    pytest.importorskip("distributed")
    monkeypatch.setattr(sweep_module, "CONNECT_TIMEOUT_S", 1.0)
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-3]\n')
    out = tmp_path / "out"
    address = "tcp://127.0.0.1:9"
    assert main(["sweep", str(path), "--out", str(out), "--scheduler", address]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and address in err[0] and "--scheduler" in err[0]
    assert not out.exists()


# ---------------------------------------------------------------- signals (a real process)


def test_sigterm_stops_the_workers_and_resume_finishes(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        BASE.replace("cells = 40", "cells = 100")
        .replace("strain = 0.004", "strain = 0.05")
        .replace("every = 0.002", "every = 0.005")
        + '[sweep]\n"loading.q" = [1e-4, 1e-3, 1e-2, 2e-2]\n',
    )
    out = tmp_path / "out"
    command = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(out), "--workers", "2"]
    proc = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60.0
    while not list(out.glob("*/checkpoint.npz")) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before its first point started"
    children = descendants(proc.pid)
    assert len(children) >= 2
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "interrupted by SIGTERM" in lines[0] and "--resume" in lines[0]
    deadline = time.monotonic() + 10.0
    while any(alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [pid for pid in children if alive(pid)]
    statuses = [r["status"] for r in table(out)]
    assert "finished" not in statuses[2:] and "interrupted" in statuses
    resumed = subprocess.run(command + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert [r["status"] for r in table(out)] == ["finished"] * 4


@pytest.mark.parametrize("quiet", [False, True])
def test_progress_bar_on_a_terminal_unless_quiet(tmp_path: Path, quiet: bool) -> None:
    """On a terminal the sweep shows a progress bar (tqdm, unit "point"); ``--quiet`` turns it off."""
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-3, 2e-3]\n')
    argv = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(tmp_path / "out")]
    code, seen = on_a_terminal(argv + (["--quiet"] if quiet else []), stdout=False)
    assert code == 0
    assert ("point" in seen) != quiet, seen
