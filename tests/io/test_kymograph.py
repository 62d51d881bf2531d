"""``kymograph.vtr``: the store's fields over (strain, y), its strain axis scaled to the layer's aspect,
read back with pyvista and meshio."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from run_helpers import small_store, store_fields, store_values

from shearband.io import kymograph
from shearband.io.kymograph import KYMOGRAPH_FIELDS, KymographWriter, columns, read_frame, write_kymograph
from shearband.io.layout import FIELDS_NC
from shearband.io.vtk import FieldWriter

N = 7
Y_FACES = np.array([0.0, 0.3, 0.7, 1.2, 1.5, 2.2, 2.6, 3.0])  # uneven: centres are not a linspace
CENTRES = 0.5 * (Y_FACES[1:] + Y_FACES[:-1])


def run_dir(directory: Path, count: int, frames: int | None = None) -> Path:
    """A directory with a store of ``count`` records and the VTU series of the first ``frames``."""
    store = small_store(directory / FIELDS_NC, count, Y_FACES)
    writer = FieldWriter(directory, Y_FACES)
    for k in range(count if frames is None else frames):
        writer.append(store.record(k))
    return directory


def grid_values(grid: pv.RectilinearGrid, name: str) -> np.ndarray:
    """Point array ``name`` as ``[frame, cell]`` (VTK's order: x, the strain, fastest)."""
    return np.asarray(grid.point_data[name]).reshape(grid.dimensions[1], grid.dimensions[0]).T


def strains(frames) -> np.ndarray:
    return np.array([store_values(k)["strain"] for k in frames])


def test_values_equal_the_store(tmp_path: Path) -> None:
    target = write_kymograph(run_dir(tmp_path, 5))
    assert target == tmp_path / "kymograph.vtr"
    grid = pv.read(target)
    assert isinstance(grid, pv.RectilinearGrid)
    assert tuple(grid.dimensions) == (5, N, 1)
    np.testing.assert_array_equal(grid_values(grid, "strain")[:, 0], strains(range(5)))
    np.testing.assert_array_equal(grid.y, CENTRES)
    for name in KYMOGRAPH_FIELDS:
        expected = np.array([store_fields(k, N)[name] for k in range(5)])
        np.testing.assert_array_equal(grid_values(grid, name), expected)  # float64, unchanged
    np.testing.assert_array_equal(grid_values(grid, "time")[:, 0], [store_values(k)["time"] for k in range(5)])
    assert "q" not in grid.point_data
    assert int(np.asarray(grid.field_data["run_frames"])[0]) == 5
    assert grid.active_scalars_name == "chi"


def test_its_strain_axis_is_scaled_to_the_layer_s_aspect(tmp_path: Path) -> None:
    """Opened by hand, the image is ASPECT times as wide as the layer is thick (not a sliver of
    strain 0..0.04 against y = 0..3); field data strain_scale says x = strain_scale * strain."""
    grid = pv.read(write_kymograph(run_dir(tmp_path, 5)))
    scale = float(np.asarray(grid.field_data["strain_scale"])[0])
    thickness = Y_FACES[-1] - Y_FACES[0]
    assert scale == kymograph.strain_scale(strains(range(5)), thickness)
    np.testing.assert_array_equal(grid.x, strains(range(5)) * scale)
    assert (grid.x[-1] - grid.x[0]) == pytest.approx(kymograph.ASPECT * thickness, rel=1e-12)
    assert kymograph.kymograph_scale(tmp_path / "kymograph.vtr") == scale
    assert kymograph.strain_scale([0.5], thickness) == 1.0  # one frame: no span to scale
    assert kymograph.kymograph_scale(tmp_path / "missing.vtr") is None


def test_log10_q_is_nan_where_nothing_flows(tmp_path: Path) -> None:
    """A frame at rest (q = 0: log10_q NaN in the store) is NaN in the kymograph too, which
    ParaView draws in its NaN colour instead of stretching the colour range to a floor."""
    store = small_store(tmp_path / FIELDS_NC, 0, Y_FACES)
    fields = store_fields(0, N)
    store.append(store_values(0), {**fields, "q": np.zeros(N), "log10_q": np.full(N, np.nan)})
    store.append(store_values(1), store_fields(1, N))
    grid = pv.read(write_kymograph(tmp_path, store, 2))
    values = grid_values(grid, "log10_q")
    assert np.all(np.isnan(values[0])) and np.all(np.isfinite(values[1]))


def test_by_default_it_holds_the_frames_the_index_lists(tmp_path: Path) -> None:
    """A store one record ahead of fields.pvd (a kill between them): the kymograph of a run
    directory is the index's frames; the export of a given count, that count's."""
    directory = run_dir(tmp_path, 4, frames=3)
    assert kymograph.kymograph_frames(write_kymograph(directory)) == 3
    writer = KymographWriter(directory)
    assert writer.sync(writer_source(directory), 3) == []  # it already holds those
    assert writer.sync(writer_source(directory), 4) == ["kymograph.vtr"]
    assert kymograph.kymograph_frames(directory / "kymograph.vtr") == 4


def writer_source(directory: Path):
    from shearband.io.netcdf import FieldsDataset

    return FieldsDataset.existing(directory / FIELDS_NC)


def test_frames_thinned_above_max_values(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(kymograph, "MAX_VALUES", 4 * N)  # room for 4 frames
    grid = pv.read(write_kymograph(run_dir(tmp_path, 9)))
    kept = columns(9, N)
    assert kept == [0, 3, 5, 8]  # evenly spread, first and last kept
    assert tuple(grid.dimensions) == (len(kept), N, 1)
    np.testing.assert_array_equal(grid_values(grid, "strain")[:, 0], strains(kept))
    np.testing.assert_array_equal(grid_values(grid, "chi"), [store_fields(k, N)["chi"] for k in kept])
    assert int(np.asarray(grid.field_data["run_frames"])[0]) == 9


def test_columns() -> None:
    assert columns(3, 10) == [0, 1, 2]
    assert columns(0, 10) == []
    many = columns(10_000, 1000)
    assert len(many) == kymograph.MAX_VALUES // 1000 and many[0] == 0 and many[-1] == 9999
    assert np.all(np.diff(many) > 0)
    assert columns(10, 10 * kymograph.MAX_VALUES) == [0, 9]  # never fewer than the two ends


def test_no_frames_no_file(tmp_path: Path) -> None:
    assert write_kymograph(run_dir(tmp_path, 0)) is None
    assert not (tmp_path / "kymograph.vtr").exists()


def test_a_missing_store_is_an_error(tmp_path: Path) -> None:
    run_dir(tmp_path, 3)
    (tmp_path / FIELDS_NC).unlink()
    with pytest.raises(ValueError, match=FIELDS_NC):
        write_kymograph(tmp_path)
    assert not (tmp_path / "kymograph.vtr").exists()


def test_read_frame_reads_a_strip(tmp_path: Path) -> None:
    run_dir(tmp_path, 1)
    faces, cells, scalars = read_frame(tmp_path / "frames" / "frame_00000.vtu")
    np.testing.assert_array_equal(faces, Y_FACES)
    np.testing.assert_array_equal(cells["chi"], store_fields(0, N)["chi"])
    assert scalars == {k: store_values(0)[k] for k in ("time", "strain", "stress")}


def test_read_kymograph_round_trips(tmp_path: Path) -> None:
    from shearband.io.kymograph import read_kymograph

    strains, y, fields, run_frames = read_kymograph(write_kymograph(run_dir(tmp_path, 3)))
    np.testing.assert_array_equal(strains, [store_values(k)["strain"] for k in range(3)])
    np.testing.assert_array_equal(y, CENTRES)
    np.testing.assert_array_equal(fields["log10_q"], [store_fields(k, N)["log10_q"] for k in range(3)])
    assert set(fields) == {"time", *KYMOGRAPH_FIELDS} and run_frames == 3
    (tmp_path / "kymograph.vtr").write_text("<VTKFile>")
    with pytest.raises(ValueError, match="kymograph.vtr"):
        read_kymograph(tmp_path / "kymograph.vtr")
