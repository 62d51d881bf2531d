"""A sweep told to stop stops, whenever the stop comes: a point sees it however early it arrives.

SIGTERM 3.5-5.5 s after ``shearband sweep`` started (4 points of 1600 cells, 2 workers) used to
let the running points run to completion (13-18 s): each pool worker was in its warm-up run, whose
own handler took the signal and ended the warm-up, not the worker, which then ran its point to
the end.  A stop during a point's set-up (before its run loop watches for signals) was lost too.

Each test sends the signal at one such moment, from inside the process at the moment named
(never by timing); a stop must be seen there.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from sweep_helpers import BASE, point_dir, table, write

from shearband.io.layout import CHECKPOINT, SUMMARY
from shearband.run import simulation
from shearband.sweep.execute import run_sweep_file

ROOT = Path(__file__).resolve().parents[2]
#: A point of some seconds (401 frames on 100 cells): it cannot finish in the moments tested.
LONG = BASE.replace("cells = 40", "cells = 100").replace("strain = 0.004", "strain = 0.8")


def python(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter (a worker's own process), its temporary files in tmp_path."""
    env = {**os.environ, "TMPDIR": str(tmp_path)}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300
    )


#: A pool worker's life in one process: worker_init (signals, warm-up), then a point.
WORKER = """
import json, os, signal, sys
from pathlib import Path
from shearband.case.validation import load_case
from shearband.run import simulation, trackers
from shearband.sweep import point

case = load_case(sys.argv[1] if len(sys.argv) > 1 else {case!r})
moment = {moment!r}

def stop_now():
    os.kill(os.getpid(), signal.SIGTERM)  # the pool's SIGTERM, at this moment

if moment == "warm-up":  # the warm-up run is in its loop (its own handler installed)
    start = trackers.InterruptFlag.start
    def in_warm_up(self, sim, state, first):
        start(self, sim, state, first)
        if sim.case.source == "warm-up":
            stop_now()
    trackers.InterruptFlag.start = in_warm_up
point.worker_init(os.getppid(), [case])
print("worker ready", flush=True)
if moment == "set-up":  # the point builds its simulation: no run loop watches for signals yet
    init = simulation.Simulation.__init__
    def in_set_up(self, *args, **kwargs):
        init(self, *args, **kwargs)
        simulation.Simulation.__init__ = init
        stop_now()
    simulation.Simulation.__init__ = in_set_up
job = {{"case": case, "directory": {directory!r}, "action": "start", "stop_event": None}}
print(json.dumps(point.run_point(job)), flush=True)
"""


@pytest.mark.system
def test_a_pool_worker_told_to_stop_while_it_warms_up_runs_no_point(tmp_path: Path) -> None:
    """SIGTERM in the warm-up run: the worker ends at once, by the signal, and never starts its
    point (it used to take the point and run it to the end)."""
    case = write(tmp_path, LONG, "case.toml")
    out = tmp_path / "point"
    result = python(tmp_path, WORKER.format(case=str(case), moment="warm-up", directory=str(out)))
    assert result.returncode == -signal.SIGTERM, result.stdout + result.stderr
    assert "worker ready" not in result.stdout and result.stderr == ""
    assert not out.exists()


@pytest.mark.system
def test_a_pool_worker_told_to_stop_while_its_point_sets_up_checkpoints_it(tmp_path: Path) -> None:
    """SIGTERM while the point builds its simulation: the point checkpoints before its first step
    and ends interrupted, resumable (the worker used to die with it, leaving no checkpoint)."""
    case = write(tmp_path, LONG, "case.toml")
    out = tmp_path / "point"
    result = python(tmp_path, WORKER.format(case=str(case), moment="set-up", directory=str(out)))
    assert result.returncode == 0, result.stdout + result.stderr
    outcome = json.loads(result.stdout.splitlines()[-1])
    assert outcome["code"] == 128 + signal.SIGTERM, outcome
    summary = json.loads((out / SUMMARY).read_text())
    assert summary["status"] == "interrupted" and summary["final"]["strain"] == 0.0
    assert (out / CHECKPOINT).is_file()


@pytest.mark.system
def test_a_stop_while_a_point_of_the_sweep_s_process_sets_up_is_seen(tmp_path: Path, monkeypatch) -> None:
    """One worker (the points in the sweep's process): SIGTERM while the first point builds its
    simulation stops that point before its first step (it used to run to the end, 'finished')."""
    init = simulation.Simulation.__init__
    sent: list[int] = []

    def in_set_up(self, *args, **kwargs):
        init(self, *args, **kwargs)
        if not sent:
            sent.append(signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(simulation.Simulation, "__init__", in_set_up)
    path = write(tmp_path, LONG + '[sweep]\n"loading.q" = [1e-3, 2e-3]\n')
    out = tmp_path / "out"
    result = run_sweep_file(path, out)
    assert sent and result.signal == signal.SIGTERM and result.exit_code == 128 + signal.SIGTERM
    assert [r["status"] for r in table(out)] == ["interrupted", "pending"]
    first = json.loads((point_dir(out, "loading.q=0.001") / SUMMARY).read_text())
    assert first["status"] == "interrupted" and first["final"]["strain"] == 0.0


@pytest.mark.system
def test_a_stop_while_the_dask_cluster_starts_is_one_line(tmp_path: Path) -> None:
    """SIGTERM while the local Dask cluster starts (before any point): the sweep says so in one
    line, exit 143, and creates nothing (it used to die of the signal, silently)."""
    pytest.importorskip("distributed")
    path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-3, 2e-3]\n')
    out = tmp_path / "out"
    result = python(
        tmp_path,
        f"""
        import os, signal, sys
        import distributed
        from shearband.cli import main

        start = distributed.LocalCluster.__init__
        def starting(self, *args, **kwargs):
            os.kill(os.getpid(), signal.SIGTERM)  # the stop comes while the cluster starts
            start(self, *args, **kwargs)
        distributed.LocalCluster.__init__ = starting
        sys.exit(main(["sweep", {str(path)!r}, "--out", {str(out)!r}, "--scheduler", "local", "--workers", "1"]))
        """,
    )
    assert result.returncode == 128 + signal.SIGTERM, result.stderr
    assert (
        result.stderr
        == f"shearband: error: {out}: sweep interrupted by SIGTERM (0 of 2 points done); continue with --resume\n"
    )
    assert not out.exists()


@pytest.mark.system
def test_dask_s_own_warnings_are_not_shown(tmp_path: Path) -> None:
    """With port 8787 taken (another Dask cluster on the machine), the local cluster's scheduler
    warned on stderr ("UserWarning: Port 8787 is already in use"); a sweep shows no warning."""
    pytest.importorskip("distributed")
    import socket

    holder = socket.socket()
    try:
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            holder.bind(("", 8787))
            holder.listen()
        except OSError:
            pass  # taken already: as well
        path = write(tmp_path, BASE + '[sweep]\n"loading.q" = [1e-3, 2e-3]\n')
        command = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(tmp_path / "out")]
        result = subprocess.run(
            [*command, "--scheduler", "local", "--workers", "1"], cwd=ROOT, capture_output=True, text=True, timeout=300
        )
    finally:
        holder.close()
    assert result.returncode == 0, result.stderr
    assert result.stderr == "" and result.stdout.startswith("shearband: ")
