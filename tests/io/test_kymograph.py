"""``kymograph.vtr``: the frames' fields over (strain, y), read back with pyvista and meshio."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

from shearband.io import kymograph
from shearband.io.kymograph import KYMOGRAPH_FIELDS, columns, read_frame, write_kymograph
from shearband.io.vtk import FieldWriter

N = 7
Y_FACES = np.array([0.0, 0.3, 0.7, 1.2, 1.5, 2.2, 2.6, 3.0])  # uneven: centres are not a linspace
CENTRES = 0.5 * (Y_FACES[1:] + Y_FACES[:-1])


def frame_fields(k: int) -> dict[str, np.ndarray]:
    """Distinct, non-round arrays for frame ``k``."""
    cells = np.arange(N, dtype=np.float64)
    return {"chi": 0.1 + cells / 3.0 + k * 1e-3, "log10_q": -np.sqrt(cells + 2.0 + k), "q": cells + k}


def frame_scalars(k: int) -> tuple[float, float, float]:
    """``(time, strain, stress)`` of frame ``k``."""
    return 10.0 * k + 1.0 / 3.0, 0.01 * k + 1e-17 * k, 0.5 + k / 7.0


def write_series(directory: Path, count: int) -> FieldWriter:
    writer = FieldWriter(directory, Y_FACES)
    for k in range(count):
        writer.write_frame(k, *frame_scalars(k), frame_fields(k))
    return writer


def grid_values(grid: pv.RectilinearGrid, name: str) -> np.ndarray:
    """Point array ``name`` as ``[frame, cell]`` (VTK's order: x, the strain, fastest)."""
    return np.asarray(grid.point_data[name]).reshape(grid.dimensions[1], grid.dimensions[0]).T


def test_values_equal_the_frames(tmp_path: Path) -> None:
    write_series(tmp_path, 5)
    target = write_kymograph(tmp_path)
    assert target == tmp_path / "kymograph.vtr"
    grid = pv.read(target)
    assert isinstance(grid, pv.RectilinearGrid)
    assert tuple(grid.dimensions) == (5, N, 1)
    np.testing.assert_array_equal(grid.x, [frame_scalars(k)[1] for k in range(5)])
    np.testing.assert_array_equal(grid.y, CENTRES)
    for name in KYMOGRAPH_FIELDS:
        expected = np.array([frame_fields(k)[name] for k in range(5)])
        np.testing.assert_array_equal(grid_values(grid, name), expected)  # float64, unchanged
    np.testing.assert_array_equal(grid_values(grid, "time")[:, 0], [frame_scalars(k)[0] for k in range(5)])
    assert "q" not in grid.point_data
    assert int(np.asarray(grid.field_data["run_frames"])[0]) == 5


def test_columns_in_memory_give_the_same_file(tmp_path: Path) -> None:
    """Columns a run kept (``known``) and columns read back from the frames make the same bytes."""
    write_series(tmp_path, 4)
    from_files = write_kymograph(tmp_path).read_bytes()
    known = {k: (frame_scalars(k)[1], frame_scalars(k)[0], frame_fields(k)) for k in (1, 3)}
    assert write_kymograph(tmp_path, known, CENTRES).read_bytes() == from_files


def test_frames_thinned_above_max_values(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_series(tmp_path, 9)
    monkeypatch.setattr(kymograph, "MAX_VALUES", 4 * N)  # room for 4 frames
    grid = pv.read(write_kymograph(tmp_path))
    kept = columns(9, N)
    assert kept == [0, 3, 5, 8]  # evenly spread, first and last kept
    assert tuple(grid.dimensions) == (len(kept), N, 1)
    np.testing.assert_array_equal(grid.x, [frame_scalars(k)[1] for k in kept])
    np.testing.assert_array_equal(grid_values(grid, "chi"), [frame_fields(k)["chi"] for k in kept])
    assert int(np.asarray(grid.field_data["run_frames"])[0]) == 9


def test_columns() -> None:
    assert columns(3, 10) == [0, 1, 2]
    assert columns(0, 10) == []
    many = columns(10_000, 1000)
    assert len(many) == kymograph.MAX_VALUES // 1000 and many[0] == 0 and many[-1] == 9999
    assert np.all(np.diff(many) > 0)
    assert columns(10, 10 * kymograph.MAX_VALUES) == [0, 9]  # never fewer than the two ends


def test_no_frames_no_file(tmp_path: Path) -> None:
    FieldWriter(tmp_path, Y_FACES)
    assert write_kymograph(tmp_path) is None
    assert not (tmp_path / "kymograph.vtr").exists()


def test_a_missing_frame_is_an_error(tmp_path: Path) -> None:
    write_series(tmp_path, 3)
    (tmp_path / "frames" / "frame_00001.vtu").unlink()
    with pytest.raises(ValueError, match="frame_00001"):
        write_kymograph(tmp_path)
    assert not (tmp_path / "kymograph.vtr").exists()


def test_read_frame_reads_a_strip(tmp_path: Path) -> None:
    write_series(tmp_path, 1)
    faces, cells, scalars = read_frame(tmp_path / "frames" / "frame_00000.vtu")
    np.testing.assert_array_equal(faces, Y_FACES)
    np.testing.assert_array_equal(cells["chi"], frame_fields(0)["chi"])
    assert scalars == dict(zip(("time", "strain", "stress"), frame_scalars(0)))


def test_read_kymograph_round_trips(tmp_path: Path) -> None:
    from shearband.io.kymograph import read_kymograph

    write_series(tmp_path, 3)
    strains, y, fields, run_frames = read_kymograph(write_kymograph(tmp_path))
    np.testing.assert_array_equal(strains, [frame_scalars(k)[1] for k in range(3)])
    np.testing.assert_array_equal(y, CENTRES)
    np.testing.assert_array_equal(fields["log10_q"], [frame_fields(k)["log10_q"] for k in range(3)])
    assert run_frames == 3
    (tmp_path / "kymograph.vtr").write_text("<VTKFile>")
    with pytest.raises(ValueError, match="kymograph.vtr"):
        read_kymograph(tmp_path / "kymograph.vtr")
