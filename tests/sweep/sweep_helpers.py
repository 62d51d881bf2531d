"""What the sweep tests share: a tiny case, its files, and the processes of a sweep."""

from __future__ import annotations

import csv
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from shearband.io.layout import HISTORY, SWEEP_TABLE, read_sweep_points

#: A case of two frames on 40 cells (a point runs in well under a second).
BASE = """\
[layer]
width = 100.0
cells = 40
[loading]
q = 1e-3
strain = 0.004
[initial]
chi = 0.1
perturbation = 0.1
center = 50.0
width = 2.0
[output]
every = 0.002
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def table(out: Path) -> list[dict[str, str]]:
    """The rows of ``out/sweep.csv``."""
    with open(out / SWEEP_TABLE, newline="") as handle:
        return list(csv.DictReader(handle))


def point_dir(out: Path, label: str) -> Path:
    """The directory of the point labelled ``label``, as ``out/points.json`` maps it."""
    points = read_sweep_points(out)
    assert points is not None, f"{out} has no points.json"
    return out / points.by_label()[label].directory


def history(directory: Path) -> list[dict[str, str]]:
    with open(directory / HISTORY, newline="") as handle:
        return list(csv.DictReader(handle))


def children(pid: int) -> set[int]:
    """The processes whose parent is ``pid`` (read from /proc)."""
    found = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(stat.parent.name))
    return found


def descendants(pid: int) -> set[int]:
    found, frontier = set(), [pid]
    while frontier:
        for child in children(frontier.pop()) - found:
            found.add(child)
            frontier.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(condition: Callable[[], object], seconds: float) -> bool:
    """Poll ``condition`` until it holds (True) or ``seconds`` pass (False)."""
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def setup_counts() -> dict[str, Any]:
    """What this process has set up so far: the modules it imported, the chihat tables it built
    (cache misses), the compiled kernel's specializations (and how many numba compiled instead
    of loading from its cache), the homogeneous tables it keeps."""
    from shearband.physics import chihat_table

    counts: dict[str, Any] = {
        "pid": os.getpid(),
        "modules": set(sys.modules),
        "chihat_tables": chihat_table._build_table.cache_info().misses,
    }
    kernel = sys.modules.get("shearband.model.kernel")
    if kernel is not None:
        dispatchers = [f for f in vars(kernel).values() if hasattr(f, "signatures") and hasattr(f, "stats")]
        counts["kernel_signatures"] = sum(len(f.signatures) for f in dispatchers)
        counts["kernel_compiled"] = sum(sum(f.stats.cache_misses.values()) for f in dispatchers)
    theory = sys.modules.get("shearband.physics.theory_table")
    if theory is not None:
        counts["steady_tables"] = len(theory._TABLES)
    return counts


def run_point_counted(job: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """:func:`shearband.sweep.point.run_point` in a worker, with :func:`setup_counts` before and after."""
    from shearband.sweep.point import run_point

    before = setup_counts()
    result = run_point(job)
    return before, result, setup_counts()
