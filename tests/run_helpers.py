"""Shared pieces of the run tests: a small case, the CLI in a fresh process, file readers."""

from __future__ import annotations

import copy
import csv
import hashlib
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any


def resume_between_frames(case: Any, after_steps: int, directory: Path) -> tuple[Any, Any, Any]:
    """An uninterrupted run of ``case`` and the same run resumed from its state after ``after_steps``.

    The state after step ``after_steps`` (between frames: asserted) goes
    through ``save_checkpoint``/``read_checkpoint`` in ``directory``, and a
    new Simulation (a fresh stepper) continues it to the end.  Returns the
    uninterrupted final state, the state taken and the resumed final state.
    """
    from shearband.io.checkpoint import read_checkpoint, save_checkpoint
    from shearband.run.simulation import Simulation

    sim = Simulation(case)
    taken: dict[str, Any] = {}

    def grab(state):
        if state.steps == after_steps:
            taken["state"] = copy.deepcopy(state)
            taken["index"] = next(i for i, t in enumerate(sim.times) if t > state.t)

    state = sim.initial_state()
    for index in range(1, len(sim.times)):
        state = sim.advance(state, index, grab)
    mid = taken["state"]
    assert mid.t not in sim.times
    save_checkpoint(directory, mid, int(taken["index"]), "fingerprint", 0.0)
    resumed = read_checkpoint(directory).state
    other = Simulation(case)
    for index in range(int(taken["index"]), len(other.times)):
        resumed = other.advance(resumed, index)
    return state, mid, resumed


#: 11 frames of a localizing layer of 40 cells.
SMALL = """\
[layer]
width = 20.0
cells = 40

[loading]
q = 1e-3
strain = 0.02

[initial]
chi = 0.1
perturbation = 0.1
center = 10.0

[output]
every = 0.002
"""


def write_case(directory: Path, text: str = SMALL, name: str = "case.toml") -> Path:
    path = directory / name
    path.write_text(text)
    return path


def cli(*args: str | Path) -> subprocess.CompletedProcess:
    """``shearband ARGS`` in a fresh interpreter (to see stderr and the exit code)."""
    return subprocess.run(
        [sys.executable, "-m", "shearband", *map(str, args)], capture_output=True, text=True, timeout=120
    )


def tree(directory: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file below ``directory``."""
    return {
        str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


def pvd_entries(out: Path) -> list[tuple[float, str]]:
    """(timestep, file) of every frame listed in ``fields.pvd`` (the timestep is the frame's strain)."""
    root = ET.parse(out / "fields.pvd").getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.find("Collection").findall("DataSet")]


def frame_times(out: Path) -> list[float]:
    """The time (tau) of every frame listed in ``fields.pvd``, from the frame's field data."""
    import meshio

    return [float(meshio.read(out / name).field_data["time"][0]) for _, name in pvd_entries(out)]


def history_rows(out: Path) -> list[list[str]]:
    with open(out / "history.csv", newline="") as handle:
        return list(csv.reader(handle))


def on_a_terminal(argv: list[str], stdout: bool = True) -> tuple[int, str]:
    """``argv`` with stderr (and stdout, unless ``stdout`` is false: then it is discarded) on a
    pseudo-terminal of 80 columns (tqdm draws nothing at 0 columns): its exit code and what
    the terminal showed."""
    import fcntl
    import os
    import pty
    import struct
    import termios

    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    with os.fdopen(leader, "rb", buffering=0) as terminal:
        proc = subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=follower if stdout else subprocess.DEVNULL, stderr=follower
        )
        os.close(follower)
        seen = b""
        while True:
            try:
                chunk = terminal.read(4096)
            except OSError:  # the process closed its end of the terminal
                break
            if not chunk:
                break
            seen += chunk
        return proc.wait(timeout=120), seen.decode("utf-8", "replace")


def history_cell_ok(column: str, value: str | None) -> bool:
    """A ``history.csv`` cell as the convention has it: ``band`` true/false, an empty cell only
    in a column whose value may be missing (no band, no theory), every other cell finite."""
    from shearband.physics.observables import MISSING_COLUMNS

    if column == "band":
        return value in ("true", "false")
    if value == "":
        return column in MISSING_COLUMNS
    try:
        return value is not None and math.isfinite(float(value))
    except ValueError:
        return False


#: The columns of the small stores of :func:`small_store` (LEAD first, as a run's).
STORE_COLUMNS = {
    "frame": "i4",
    "time": "f8",
    "strain": "f8",
    "stress": "f8",
    "band": "i1",
    "band_width": "f8",
    "steps": "f8",
}


def store_values(k: int) -> dict[str, Any]:
    """Distinct, non-round columns of record ``k`` (a missing band width at 0)."""
    return {
        "frame": k,
        "time": 10.0 * k + 1.0 / 3.0,
        "strain": 0.01 * k + 1e-17 * k,
        "stress": 0.5 + k / 7.0,
        "band": k % 2 == 1,
        "band_width": math.nan if k == 0 else 0.1 * k + 1e-13,
        "steps": 10 * k,
    }


def store_fields(k: int, cells: int) -> dict[str, Any]:
    """Distinct, non-round fields of record ``k`` (``log10_q`` for the kymograph)."""
    import numpy as np

    c = np.arange(cells, dtype=np.float64)
    return {"chi": 0.1 + c / 3.0 + k * 1e-3, "log10_q": -np.sqrt(c + 2.0 + k), "q": c + k}


def small_store(path: Path, records: int, y_faces: Any = None, attributes: dict | None = None) -> Any:
    """A ``fields.nc`` at ``path`` with ``records`` records of :func:`store_values` and
    :func:`store_fields` (cells from ``y_faces``, default 6 equal cells)."""
    import numpy as np

    from shearband.io.netcdf import FieldsDataset
    from shearband.io.record import Layout

    faces = np.linspace(0.0, 3.0, 7) if y_faces is None else np.asarray(y_faces, dtype=np.float64)
    layout = Layout(faces, ("chi", "log10_q", "q"), dict(STORE_COLUMNS), attributes or {"title": "test"})
    store = FieldsDataset(path, layout)
    for k in range(records):
        store.append(store_values(k), store_fields(k, layout.cells))
    return store


def run_quiet(case: Path, out: Path, *extra: str) -> int:
    """``shearband run CASE --out OUT --quiet EXTRA...`` in this process; its exit code."""
    from shearband.cli import main

    return main(["run", str(case), "--out", str(out), "--quiet", *extra])


def reference_run(base: Path) -> Path:
    """SMALL run whole into ``base/run`` (the run every resume is compared with)."""
    out = base / "run"
    assert run_quiet(write_case(base), out) == 0
    return out
