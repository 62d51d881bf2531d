"""A sweep's processes: workers that outlive a killed sweep, Ctrl-C on a local Dask cluster,
and points that never started."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import Future
from pathlib import Path

import pytest
from sweep_helpers import alive, children, point_dir, table, wait_for

from shearband.io.layout import CHECKPOINT, LOCK
from shearband.sweep.execute import _record_stopped
from shearband.sweep.plan import load_sweep_plan
from shearband.sweep.table import SweepTable

ROOT = Path(__file__).resolve().parents[2]
#: Points long enough to be caught running (41 frames, about 0.7 s each on an idle core with
#: the compiled kernel).
SLOW = """\
[layer]
width = 100.0
cells = 100
[loading]
q = 1e-3
strain = 0.2
[initial]
chi = 0.1
perturbation = 0.1
center = 50.0
width = 2.0
[output]
every = 0.005
"""


def statuses(out: Path) -> list[str]:
    return [r["status"] for r in table(out)]


def start_sweep(tmp_path: Path, axis: str, *options: str) -> tuple[subprocess.Popen, Path, list[str]]:
    path = tmp_path / "sweep.toml"
    path.write_text(SLOW + "[sweep]\n" + axis + "\n", encoding="utf-8")
    out = tmp_path / "out"
    command = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(out), *options]
    proc = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: list(out.glob(f"*/{CHECKPOINT}")) or proc.poll() is not None, 120)
    assert proc.poll() is None, "the sweep ended before its first point started"
    return proc, out, command


def test_workers_end_with_a_killed_sweep_and_resume_finishes(tmp_path: Path) -> None:
    """kill -9 of the sweep: its pool workers checkpoint their points and exit (they used to
    finish their point and wait forever); --resume then finishes every point."""
    proc, out, command = start_sweep(tmp_path, '"loading.q" = [1e-4, 1e-3]', "--workers", "2")
    workers = children(proc.pid)
    assert len(workers) >= 2
    proc.kill()
    proc.communicate(timeout=30)
    assert wait_for(lambda: not any(alive(pid) for pid in workers), 30), [pid for pid in workers if alive(pid)]
    resumed = subprocess.run(command + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert statuses(out) == ["finished"] * 2


@pytest.mark.slow  # 20 s: a Dask cluster started and stopped twice
def test_sigint_on_a_local_dask_cluster_checkpoints_the_running_point(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the whole process group) of a --scheduler local sweep: the running
    point checkpoints (interrupted), the others never started (pending); --resume finishes."""
    pytest.importorskip("distributed")
    path = tmp_path / "sweep.toml"
    # 601 frames, some 7 s on an idle core: the half second before the signal leaves the point running
    path.write_text(
        SLOW.replace("strain = 0.2", "strain = 3.0") + '[sweep]\n"loading.q" = [1e-4, 1e-3]\n', encoding="utf-8"
    )
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "shearband",
        "sweep",
        str(path),
        "--out",
        str(out),
        "--scheduler",
        "local",
        "--workers",
        "1",
    ]
    proc = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True, start_new_session=True)
    assert wait_for(lambda: list(out.glob(f"*/{CHECKPOINT}")) or proc.poll() is not None, 120)
    assert proc.poll() is None, "the sweep ended before its first point started"
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGINT, err
    assert "interrupted by SIGINT" in err
    assert statuses(out) == ["interrupted", "pending"]
    summary = (point_dir(out, "loading.q=0.0001") / "summary.json").read_text()
    assert '"interrupted"' in summary
    resumed = subprocess.run(command + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert statuses(out) == ["finished"] * 2


def test_a_point_that_never_started_stays_pending(tmp_path: Path) -> None:
    """A point submitted but not begun when the sweep stops has no files: pending, not interrupted."""
    path = tmp_path / "sweep.toml"
    path.write_text(SLOW + '[sweep]\n"loading.q" = [1e-4, 1e-3]\n', encoding="utf-8")
    plan = load_sweep_plan(path)
    table = SweepTable(plan, tmp_path, ["a", "b"])
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / CHECKPOINT).write_bytes(b"")  # begun: it has a checkpoint
    for index in (0, 1):
        _record_stopped(table, index, Future(), signal.SIGTERM)
    assert [table.outcome(i).status for i in (0, 1)] == ["pending", "interrupted"]
    assert table.outcome(1).code == 128 + signal.SIGTERM and table.outcome(1).resumable


@pytest.mark.system
def test_a_point_stopped_with_its_pool_continues_when_another_worker_dies(tmp_path: Path) -> None:
    """kill -9 of the worker running point 0: the pool stops its other worker, whose point 1
    checkpoints cleanly; that point continues in the next pool and finishes (it used to be
    reported failed, "worker process died", with the killed one), point 0 alone fails."""
    long = SLOW.replace("strain = 0.2", "strain = 0.8")  # some seconds a point: both run at the kill
    path = tmp_path / "sweep.toml"
    path.write_text(long + '[sweep]\n"loading.q" = [1e-3, 2e-3, 3e-3]\n', encoding="utf-8")
    out = tmp_path / "out"
    command = [sys.executable, "-m", "shearband", "sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]
    proc = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    locks = [out / f"p00{k}_q-{k + 1}e-3" / LOCK for k in (0, 1)]
    assert wait_for(lambda: all(lock.is_file() for lock in locks) or proc.poll() is not None, 120)
    assert wait_for(lambda: all(lock.read_text().strip() for lock in locks) or proc.poll() is not None, 30)
    assert proc.poll() is None, "the sweep ended before its points ran"
    os.kill(int(locks[0].read_text()), signal.SIGKILL)  # the worker running point 0
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 3, err
    rows = table(out)
    assert [r["status"] for r in rows] == ["failed", "finished", "finished"], err
    assert rows[0]["reason"].startswith("worker process died")
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("shearband: error: sweep point loading.q=0.001 failed: worker process died")
