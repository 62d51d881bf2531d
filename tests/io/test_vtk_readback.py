"""The files of ``shearband run`` read back with meshio and pyvista.

A short seeded run (40 cells, 5 frames) is written by
``shearband.run.directory.run_case``; every ``frames/*.vtu`` is read with meshio, the
time series ``fields.pvd`` with ``pyvista.get_reader``, and both are checked
against ``history.csv`` and against each other.
"""

from __future__ import annotations

import os
from pathlib import Path

import meshio
import numpy as np
import pytest
import pyvista

from shearband.case.validation import case_from_dict
from shearband.io.history import read_history
from shearband.io.vtk import STRIP_WIDTH
from shearband.run.directory import run_case
from shearband.run.simulation import Simulation

CELLS = 40
WIDTH = 20.0
ARRAYS = ("chi", "q", "log10_q", "v", "eta", "m", "Lambda")
CASE = {
    "material": {"preset": "sand"},
    "layer": {"width": WIDTH, "cells": CELLS},
    "loading": {"q": 1e-3, "strain": 0.01},
    "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0, "width": 2.0},
    "output": {"every": 0.0025},
}


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    """The output directory of the short run (fsync skipped: durability is not under test)."""
    directory = tmp_path_factory.mktemp("vtk") / "out"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "fsync", lambda fd: None)
        outcome = run_case(case_from_dict(CASE), directory)
    assert (outcome.status, outcome.exit_code, outcome.message) == ("finished", 0, None)
    return directory


@pytest.fixture(scope="module")
def history(out) -> list[dict[str, float]]:
    columns = read_history(out / "history.csv")  # empty cells (no band) as NaN, the band as 1/0
    return [{k: float(v[i]) for k, v in columns.items()} for i in range(len(columns["frame"]))]


@pytest.fixture(scope="module")
def vtus(out) -> list[meshio.Mesh]:
    return [meshio.read(path) for path in sorted((out / "frames").glob("*.vtu"))]


def test_one_vtu_per_history_row(out, history, vtus):
    assert len(history) == 5  # strains 0, 0.0025, ..., 0.01
    assert len(vtus) == len(history)
    assert [p.name for p in sorted((out / "frames").glob("*.vtu"))] == [
        f"frame_{i:05d}.vtu" for i in range(len(history))
    ]


def test_vtu_is_a_strip_across_the_layer(vtus):
    """N quads on 2 (N + 1) points: (0, y_j, 0) then (w, y_j, 0), w = STRIP_WIDTH L, normal +z."""
    faces = np.linspace(0.0, WIDTH, CELLS + 1)
    for mesh in vtus:
        assert mesh.points.shape == (2 * (CELLS + 1), 3)
        np.testing.assert_allclose(mesh.points[: CELLS + 1, 1], faces, rtol=0, atol=1e-12)
        np.testing.assert_allclose(mesh.points[CELLS + 1 :, 1], faces, rtol=0, atol=1e-12)
        assert np.all(mesh.points[: CELLS + 1, 0] == 0.0)
        assert np.all(mesh.points[CELLS + 1 :, 0] == STRIP_WIDTH * WIDTH)
        assert np.all(mesh.points[:, 2] == 0.0)
        assert [block.type for block in mesh.cells] == ["quad"]
        quads = mesh.cells[0].data
        assert quads.shape == (CELLS, 4)
        corners = mesh.points[quads]  # (cells, 4, 3)
        np.testing.assert_allclose(corners[:, :, 1].min(axis=1), faces[:-1], atol=1e-12)
        np.testing.assert_allclose(corners[:, :, 1].max(axis=1), faces[1:], atol=1e-12)
        edge1, edge2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 1]
        assert np.all(np.cross(edge1, edge2)[:, 2] > 0.0)  # counter-clockwise seen from +z


def test_vtu_frame_scalars_are_constant_point_arrays(vtus, history):
    """time, strain, stress as point arrays (what Plot Data Over Time selects), equal to history.csv."""
    for mesh, row in zip(vtus, history):
        for name in ("time", "strain", "stress"):
            values = mesh.point_data[name]
            assert values.shape == (mesh.points.shape[0],)
            assert np.all(values == row[name])


def test_vtu_holds_the_cell_arrays_and_field_data_of_its_history_row(vtus, history):
    for mesh, row in zip(vtus, history):
        assert set(ARRAYS) <= set(mesh.cell_data)
        q = mesh.cell_data["q"][0]
        for name in ARRAYS:
            values = mesh.cell_data[name][0]
            assert values.shape == (CELLS,) and np.all(np.isfinite(values) | ((name == "log10_q") & (q == 0.0)))
        for name in ("time", "strain", "stress"):
            assert mesh.field_data[name].size == 1
            assert float(mesh.field_data[name][0]) == row[name]  # written with repr: exact
        chi = mesh.cell_data["chi"][0]
        assert float(np.mean(chi)) == pytest.approx(row["mean_chi"], rel=1e-12)
        flowing = q != 0.0  # log10_q is NaN where q = 0 (nothing flows: no rate to take the log of)
        np.testing.assert_allclose(mesh.cell_data["log10_q"][0][flowing], np.log10(np.abs(q[flowing])), rtol=1e-12)
        assert np.all(np.isnan(mesh.cell_data["log10_q"][0][~flowing]))


def test_vtu_fields_are_those_of_the_in_memory_run(vtus):
    """Writing files does not change the solution: the VTU arrays equal run_in_memory's."""
    frames = Simulation(case_from_dict(CASE)).run_in_memory()
    assert len(frames) == len(vtus)
    for frame, mesh in zip(frames, vtus):
        for name in ARRAYS:
            np.testing.assert_array_equal(mesh.cell_data[name][0], frame.fields[name])
        assert float(mesh.field_data["stress"][0]) == frame.stress


def test_pvd_time_series_reads_in_pyvista(out, history, vtus):
    """time_values = history strains (tau kept as the time array); each time step is a MultiBlock
    of one block equal to the VTU."""
    reader = pyvista.get_reader(str(out / "fields.pvd"))
    strains = [row["strain"] for row in history]
    assert strains[-1] == pytest.approx(0.01) and strains != [row["time"] for row in history]
    assert reader.number_time_points == len(history)
    np.testing.assert_array_equal(np.asarray(reader.time_values), strains)
    for strain, mesh, row in zip(strains, vtus, history):
        reader.set_active_time_value(strain)
        data = reader.read()
        assert isinstance(data, pyvista.MultiBlock) and data.n_blocks == 1
        block = data[0]
        assert block.n_cells == CELLS and block.n_points == 2 * (CELLS + 1)
        for name in ARRAYS:
            np.testing.assert_array_equal(np.asarray(block.cell_data[name]), mesh.cell_data[name][0])
        assert float(np.asarray(block.field_data["time"])[0]) == row["time"]
        assert float(np.asarray(block.point_data["stress"])[0]) == row["stress"]
        assert block.bounds[1] - block.bounds[0] == pytest.approx(STRIP_WIDTH * WIDTH)


def test_frame_scalars_and_timestep_of_a_writer(tmp_path):
    """``scalars`` become point arrays only (NaN kept: 'none'); ``timestep`` overrides the strain."""
    from shearband.io.vtk import FieldWriter

    faces = np.linspace(0.0, 2.0, 4)
    writer = FieldWriter(tmp_path, faces)
    writer.write_frame(
        0,
        5.0,
        0.005,
        0.5,
        {"chi": np.array([0.1, 0.2, 0.3])},
        scalars={"band_width": 0.75, "hom_s_qband": float("nan"), "steps": 7},
    )
    writer.write_frame(1, 6.0, 0.006, 0.6, {"chi": np.array([0.1, 0.2, 0.3])}, timestep=2.5)
    mesh = meshio.read(tmp_path / "frames" / "frame_00000.vtu")
    assert np.all(mesh.point_data["band_width"] == 0.75) and np.all(mesh.point_data["steps"] == 7.0)
    assert np.all(np.isnan(mesh.point_data["hom_s_qband"]))
    assert set(mesh.field_data) == {"time", "strain", "stress"}
    assert [t for _, t, _ in writer.frames] == [0.005, 2.5]
    for bad in ({"stress": 1.0}, {"1x": 1.0}, {"a b": 1.0}):
        with pytest.raises(ValueError, match="bad scalar name"):
            writer.write_frame(2, 7.0, 0.007, 0.7, {"chi": np.zeros(3)}, scalars=bad)
    with pytest.raises(ValueError, match="timestep"):
        writer.write_frame(2, 7.0, 0.007, 0.7, {"chi": np.zeros(3)}, timestep=float("inf"))
    assert writer.n_frames == 2


#: Opens a file in pvbatch as a user does (File > Open, Apply) and says what it is coloured by.
APPLY = """
import sys
from paraview import simple as pv
for path in sys.argv[1:]:
    reader = pv.OpenDataFile(path)
    view = pv.CreateRenderView()
    display = pv.Show(reader, view)  # what Apply does: show with the file's active scalars
    print("COLOUR", path, repr(list(display.ColorArrayName)))
    print("BOUNDS", path, repr(reader.GetDataInformation().GetBounds()))
"""


def _pvbatch() -> list[str] | None:
    from shearband.cli.view import display_prefix, paraview_tools

    tools = paraview_tools()
    prefix = display_prefix(tools) if tools["pvbatch"] else None
    return None if prefix is None else [*prefix, str(tools["pvbatch"])]


@pytest.mark.system
@pytest.mark.skipif(_pvbatch() is None, reason="ParaView's pvbatch (and a display or xvfb-run) not installed")
def test_paraview_colours_the_frames_and_the_kymograph_on_apply(out, tmp_path):
    """Opened in ParaView and applied, fields.pvd is coloured by chi (not Solid Color), and so is
    kymograph.vtr, whose x spans 0.8 times the layer's thickness (not a sliver of strain)."""
    from shearband.cli.view import run_batch

    script = tmp_path / "apply.py"
    script.write_text(APPLY)
    command = [*(_pvbatch() or []), str(script), str(out / "fields.pvd"), str(out / "kymograph.vtr")]
    done = run_batch(command, timeout=300)  # (started twice if it aborts opening its window)
    assert done.returncode == 0, done.stderr[-2000:]
    said = {tuple(line.split(" ", 2)[:2]): eval(line.split(" ", 2)[2]) for line in done.stdout.splitlines()}
    assert said[("COLOUR", str(out / "fields.pvd"))] == ["CELLS", "chi"]
    assert said[("COLOUR", str(out / "kymograph.vtr"))] == ["POINTS", "chi"]
    x0, x1, y0, y1 = said[("BOUNDS", str(out / "kymograph.vtr"))][:4]
    assert x1 - x0 == pytest.approx(0.8 * WIDTH, rel=1e-12) and (y0, y1) == pytest.approx((0.25, WIDTH - 0.25))
