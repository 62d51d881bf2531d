"""What a sweep's tables cost as they grow: linear in their rows, and no more read than is kept.

A sweep with 20,000 extract strains (two points, ``numerics.max_wall = 5``) used to spend 30 s of
CPU after its points had stopped (some 80 s on a loaded machine; its 5 s budget was no bound on
the sweep): ``sweep.nc`` placed each sweep.csv row by a scan of every extract strain (rows x
strains), sweep.csv was rendered whole again after every point, and each point's whole
``fields.nc`` (every field at every frame) was read for two profiles.  ``check`` listed the
20,000 strains in its one line.

Work is counted in Python calls (deterministic), memory by tracemalloc; never by timing.
"""

from __future__ import annotations

import sys
import tracemalloc
from collections.abc import Callable
from pathlib import Path

import numpy as np
from sweep_helpers import BASE, write

from shearband.cli import main
from shearband.io.atomic import atomic_write_json
from shearband.io.layout import FIELDS_NC, SWEEP_POINTS, point_names
from shearband.io.netcdf import netcdf4_module
from shearband.sweep.dataset import PROFILE_FIELDS, sweep_dataset_bytes
from shearband.sweep.execute import _points_json
from shearband.sweep.plan import load_sweep_plan
from shearband.sweep.table import SweepTable


def calls(work: Callable[[], object]) -> int:
    """How many Python and C functions ``work`` calls (generator resumptions included)."""
    count = 0

    def profile(frame, event, arg):
        nonlocal count
        if event in ("call", "c_call"):
            count += 1

    sys.setprofile(profile)
    try:
        work()
    finally:
        sys.setprofile(None)
    return count


def sweep(tmp_path: Path, points: int, strains: int) -> tuple[Path, SweepTable]:
    """A sweep directory of ``points`` points and ``strains`` extract strains, not yet run."""
    extract = ", ".join(f"{0.004 * (k + 1) / strains:.9g}" for k in range(strains))
    rates = ", ".join(f"{1e-3 * (1 + k / points):.6g}" for k in range(points))
    tmp_path.mkdir(parents=True, exist_ok=True)
    plan = load_sweep_plan(
        write(tmp_path, BASE + f'[sweep]\n"loading.q" = [{rates}]\n[sweep.extract]\nstrains = [{extract}]\n')
    )
    out = tmp_path / "out"
    out.mkdir()
    names = point_names(plan.keys, [p.values for p in plan.points])
    atomic_write_json(out / SWEEP_POINTS, _points_json(plan, names))
    table = SweepTable(plan, out, names)
    table.write()
    return out, table


def test_sweep_nc_places_the_rows_in_linear_work(tmp_path: Path) -> None:
    small, _ = sweep(tmp_path / "a", 2, 1000)
    large, _ = sweep(tmp_path / "b", 2, 2000)
    ratio = calls(lambda: sweep_dataset_bytes(large)) / calls(lambda: sweep_dataset_bytes(small))
    assert ratio < 2.5, ratio  # twice the rows: twice the work (a scan per row made it 4)


def test_sweep_csv_renders_each_point_once(tmp_path: Path) -> None:
    def run_all(points: int) -> int:
        out, table = sweep(tmp_path / f"p{points}", points, 5)

        def every_point_ends() -> None:
            for index in range(points):
                table.record(index, 1, "failed", "no files")
                table.write()

        return calls(every_point_ends)

    ratio = run_all(40) / run_all(20)
    assert ratio < 2.5, ratio  # twice the points: twice the work (every write rendered every point)


def fake_fields(path: Path, fingerprint: str, frames: int, cells: int, strains: np.ndarray) -> None:
    """A fields.nc as a run writes it, as far as a sweep reads it: y, strain, the fields, the case."""
    netCDF4 = netcdf4_module()
    ds = netCDF4.Dataset(path, "w", format="NETCDF4")
    try:
        ds.setncattr("case_fingerprint", fingerprint)
        ds.createDimension("y", cells)
        ds.createDimension("strain", None)
        ds.createVariable("y", "f8", ("y",))[:] = np.linspace(0.5, 99.5, cells)
        ds.createVariable("strain", "f8", ("strain",))[:] = strains
        for name in ("chi", "q", "log10_q", "v", "eta", "m", "Lambda"):
            ds.createVariable(name, "f8", ("strain", "y"))[:] = np.full((frames, cells), 0.1)
    finally:
        ds.close()


def test_sweep_nc_reads_only_the_frames_it_keeps(tmp_path: Path) -> None:
    """Two extract strains of a point with 2001 frames of 400 cells: the profiles at those two
    frames are read, not the seven fields at every frame (one field alone is 6.4 MB)."""
    out, table = sweep(tmp_path, 1, 2)
    point = table.plan.points[0]
    directory = out / table.names[0]
    directory.mkdir()
    frames, cells = 2001, 400
    strains = np.linspace(0.0, 0.004, frames)
    fake_fields(directory / FIELDS_NC, point.case.fingerprint(), frames, cells, strains)
    tracemalloc.start()
    try:
        data = sweep_dataset_bytes(out)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert data is not None
    one_field = frames * cells * 8
    assert peak < one_field, (peak, one_field)
    netCDF4 = netcdf4_module()
    (tmp_path / "sweep.nc").write_bytes(data)
    ds = netCDF4.Dataset(tmp_path / "sweep.nc")
    try:
        for name in PROFILE_FIELDS:
            np.testing.assert_array_equal(ds.variables[name][0], np.full((2, cells), 0.1))
    finally:
        ds.close()


def test_check_names_many_extract_strains_in_a_short_line(tmp_path: Path, capsys) -> None:
    extract = ", ".join(f"{0.004 * (k + 1) / 20000:.9g}" for k in range(20000))
    path = write(tmp_path, BASE + f'[sweep]\n"loading.q" = [1e-3]\n[sweep.extract]\nstrains = [{extract}]\n')
    assert main(["check", str(path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert len(first) < 300 and first.endswith("..., 0.004 (20000 strains))"), first[:300]
