"""Tests of shearband.io (atomic, vtk, history): atomic writes, VTU/PVD series, history.csv."""

from __future__ import annotations

import json
import os
from pathlib import Path

import meshio
import numpy as np
import pytest
import pyvista as pv
from run_helpers import small_store, store_values

from shearband.io import atomic, vtk
from shearband.io.atomic import atomic_write_json, atomic_write_text
from shearband.io.history import HistoryWriter, read_history
from shearband.io.vtk import FieldWriter

N = 7
Y_FACES = np.linspace(0.0, 2.0, N + 1)


def frame_data(k: int) -> dict[str, np.ndarray]:
    """Distinct, non-round arrays for frame ``k``."""
    cells = np.arange(N, dtype=np.float64)
    return {"chi": 0.1 + cells / 3.0 + k * 1e-3, "q": np.sqrt(cells + 2.0 + k)}


def frame_scalars(k: int) -> tuple[float, float, float]:
    return 0.1 * k + 1.0 / 3.0, 0.01 * k + 1e-17, 1.0 + k / 7.0


def write_frames(writer: FieldWriter, count: int, start: int = 0) -> None:
    for k in range(start, start + count):
        writer.write_frame(k, *frame_scalars(k), frame_data(k))


def listing(directory: Path) -> list[str]:
    return sorted(os.listdir(directory))


def test_frames_read_back_with_meshio(tmp_path: Path) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    write_frames(writer, 3)
    assert writer.n_frames == 3
    assert listing(tmp_path / "frames") == [f"frame_{k:05d}.vtu" for k in range(3)]
    for k in range(3):
        mesh = meshio.read(tmp_path / "frames" / f"frame_{k:05d}.vtu")
        assert mesh.points.shape == (2 * (N + 1), 3)  # the strip: (0, y_j, 0), then (w, y_j, 0)
        np.testing.assert_array_equal(mesh.points[: N + 1, 1], Y_FACES)
        np.testing.assert_array_equal(mesh.points[N + 1 :, 1], Y_FACES)
        np.testing.assert_array_equal(mesh.points[: N + 1, 0], 0.0)
        np.testing.assert_array_equal(mesh.points[N + 1 :, 0], vtk.STRIP_WIDTH * 2.0)
        np.testing.assert_array_equal(mesh.points[:, 2], 0.0)
        assert len(mesh.cells) == 1 and mesh.cells[0].type == "quad"
        assert len(mesh.cells[0].data) == N
        for name, values in frame_data(k).items():
            assert mesh.cell_data[name][0].dtype == np.float64
            np.testing.assert_array_equal(mesh.cell_data[name][0], values)
        time, strain, stress = frame_scalars(k)
        assert mesh.field_data["time"].tolist() == [time]
        assert mesh.field_data["strain"].tolist() == [strain]
        assert mesh.field_data["stress"].tolist() == [stress]
        assert np.all(mesh.point_data["stress"] == stress)  # constant point arrays too


def test_pvd_series_read_back_with_pyvista(tmp_path: Path) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    write_frames(writer, 3)
    times = [frame_scalars(k)[1] for k in range(3)]  # the series' time value: the strain
    reader = pv.get_reader(tmp_path / "fields.pvd")
    assert list(reader.time_values) == times
    for k in (2, 0, 1):
        reader.set_active_time_value(times[k])
        data = reader.read()
        if isinstance(data, pv.MultiBlock):
            assert data.n_blocks == 1
            data = data[0]
        assert data.n_cells == N
        np.testing.assert_array_equal(data.cell_data["chi"], frame_data(k)["chi"])
        np.testing.assert_array_equal(data.cell_data["q"], frame_data(k)["q"])
        assert data.field_data["strain"][0] == times[k]
        assert data.field_data["time"][0] == frame_scalars(k)[0]
        assert data.field_data["stress"][0] == frame_scalars(k)[2]
    single = pv.read(tmp_path / "frames" / "frame_00001.vtu")
    assert single.field_data["strain"][0] == frame_scalars(1)[1]


def test_pvd_timestep_round_trips_exactly(tmp_path: Path) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    awkward = [0.1 + 0.2, 1e-300, 123456.789012345678]
    for k, t in enumerate(awkward):
        writer.write_frame(k, 0.0, t, 0.0, frame_data(k))
    entries, whole = vtk.read_pvd(tmp_path / "fields.pvd")
    assert whole and [float(t) for t, _ in entries] == awkward
    assert f'timestep="{awkward[0]!r}"' in (tmp_path / "fields.pvd").read_text()


@pytest.mark.parametrize("bad", ["cell", "time", "strain", "stress"])
def test_non_finite_refused_and_nothing_written(tmp_path: Path, bad: str) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    write_frames(writer, 1)
    pvd_before = (tmp_path / "fields.pvd").read_bytes()
    files_before = listing(tmp_path / "frames")
    scalars = dict(zip(("time", "strain", "stress"), frame_scalars(1)))
    data = frame_data(1)
    if bad == "cell":  # (NaN is a cell's "no value", as log10_q where q = 0; an infinity never is)
        data["q"][3] = np.inf
    else:
        scalars[bad] = float("inf")
    name = "'q'" if bad == "cell" else bad
    with pytest.raises(ValueError, match=name):
        writer.write_frame(1, scalars["time"], scalars["strain"], scalars["stress"], data)
    assert (tmp_path / "fields.pvd").read_bytes() == pvd_before
    assert listing(tmp_path / "frames") == files_before
    assert writer.n_frames == 1


def test_wrong_shape_refused(tmp_path: Path) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    with pytest.raises(ValueError, match="chi"):
        writer.write_frame(0, 0.0, 0.0, 0.0, {"chi": np.zeros(N + 1)})
    assert writer.n_frames == 0


def test_non_consecutive_index_refused(tmp_path: Path) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    with pytest.raises(ValueError, match="index"):
        writer.write_frame(1, 0.0, 0.0, 0.0, frame_data(0))
    write_frames(writer, 2)
    for index in (0, 1, 3):
        with pytest.raises(ValueError, match="index"):
            writer.write_frame(index, 9.0, 0.0, 0.0, frame_data(0))
    assert writer.n_frames == 2
    assert listing(tmp_path / "frames") == ["frame_00000.vtu", "frame_00001.vtu"]


@pytest.mark.parametrize("failing", ["vtu", "pvd"])
def test_failed_write_leaves_old_files_and_no_temp(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, failing: str
) -> None:
    """Fail the vtu rename or the in-place update of the pvd index for a new frame."""
    writer = FieldWriter(tmp_path, Y_FACES)
    write_frames(writer, 2)
    pvd_before = (tmp_path / "fields.pvd").read_bytes()
    real_replace, real_write_at = os.replace, atomic.write_at

    def broken(*args):
        raise OSError("disk went away")

    if failing == "vtu":
        monkeypatch.setattr(os, "replace", broken)
    else:
        monkeypatch.setattr(atomic, "write_at", broken)
    with pytest.raises(OSError, match="disk went away"):
        writer.write_frame(2, *frame_scalars(2), frame_data(2))
    monkeypatch.setattr(os, "replace", real_replace)
    monkeypatch.setattr(atomic, "write_at", real_write_at)
    assert (tmp_path / "fields.pvd").read_bytes() == pvd_before
    assert listing(tmp_path / "frames") == ["frame_00000.vtu", "frame_00001.vtu"]
    assert listing(tmp_path) == ["fields.pvd", "frames"]
    assert writer.n_frames == 2
    write_frames(writer, 1, start=2)
    assert len(pv.get_reader(tmp_path / "fields.pvd").time_values) == 3


def test_a_frame_costs_the_same_however_many_came_before(tmp_path: Path, monkeypatch) -> None:
    """After frame k the index grows by one entry, written in place: the bytes written for a
    frame's index update do not grow with k (history rows likewise)."""
    writer = FieldWriter(tmp_path, Y_FACES)
    history = HistoryWriter(tmp_path / "history.csv", ["frame", "time"])
    written: list[int] = []
    real = atomic.write_at

    def counting(target, data, offset):
        written.append(len(data))
        return real(target, data, offset)

    monkeypatch.setattr(atomic, "write_at", counting)
    for k in range(40):
        writer.write_frame(k, *frame_scalars(k), frame_data(k), timestep=frame_scalars(k)[0])
        history.append({"frame": k, "time": float(k)})
    pvd_sizes, row_sizes = written[0::2], written[1::2]
    assert max(pvd_sizes) - min(pvd_sizes) <= 4 and max(row_sizes) - min(row_sizes) <= 4
    assert len(pv.get_reader(tmp_path / "fields.pvd").time_values) == 40
    assert len(read_history(tmp_path / "history.csv")["frame"]) == 40


def test_a_torn_index_is_rebuilt_from_the_store(tmp_path: Path) -> None:
    """A kill during the in-place update leaves a torn fields.pvd; a sync from the store writes
    it again (the frames, whole, are left alone)."""
    store = small_store(tmp_path / "fields.nc", 3, Y_FACES)
    writer = FieldWriter(tmp_path, Y_FACES)
    for k in range(3):
        writer.append(store.record(k))
    pvd = tmp_path / "fields.pvd"
    whole = pvd.read_bytes()
    pvd.write_bytes(whole[:-30])  # torn: no closing tags
    assert not vtk.read_pvd(pvd)[1]
    assert FieldWriter.attach(tmp_path, Y_FACES).sync(store, 3) == ["fields.pvd"]
    assert pvd.read_bytes() == whole
    times = [store_values(k)["strain"] for k in range(3)]
    assert [float(v) for v in pv.get_reader(pvd).time_values] == times


def test_failed_meshio_write_leaves_no_temp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    writer = FieldWriter(tmp_path, Y_FACES)
    write_frames(writer, 1)
    pvd_before = (tmp_path / "fields.pvd").read_bytes()

    def broken_write(path, *args, **kwargs):
        Path(path).write_bytes(b"<?xml half a file")
        raise RuntimeError("killed mid-write")

    monkeypatch.setattr(vtk.meshio, "write", broken_write)
    with pytest.raises(RuntimeError, match="mid-write"):
        writer.write_frame(1, *frame_scalars(1), frame_data(1))
    assert listing(tmp_path / "frames") == ["frame_00000.vtu"]
    assert (tmp_path / "fields.pvd").read_bytes() == pvd_before


def test_sync_cuts_the_series_to_the_store_and_keeps_what_is_not_the_run_s(tmp_path: Path) -> None:
    """Frames of the run past the records counted go, with temporary files of frames and of the
    index; a frame-named file past the run's frames (``limit``) and a user's files stay. The
    series then continues frame by frame."""
    store = small_store(tmp_path / "fields.nc", 5, Y_FACES)
    writer = FieldWriter(tmp_path, Y_FACES)
    for k in range(5):
        writer.append(store.record(k))
    frames = tmp_path / "frames"
    (frames / ".frame_00005.sb1-0123456789ab.tmp.vtu").write_text("half")
    (frames / "frame_00009.vtu").write_text("stray, past the run")
    (tmp_path / ".fields.pvd.sb1-0123456789ab.tmp").write_text("half")
    (tmp_path / ".notes.tmp").write_text("a user's")
    (frames / "notes.txt").write_text("keep me")
    before = {k: (frames / f"frame_{k:05d}.vtu").read_bytes() for k in range(3)}

    synced = FieldWriter.attach(tmp_path, Y_FACES, limit=8)
    assert synced.sync(store, 3) == ["fields.pvd"]
    assert listing(frames) == ["frame_00000.vtu", "frame_00001.vtu", "frame_00002.vtu", "frame_00009.vtu", "notes.txt"]
    assert listing(tmp_path) == [".notes.tmp", "fields.nc", "fields.pvd", "frames"]
    assert all((frames / f"frame_{k:05d}.vtu").read_bytes() == before[k] for k in range(3))
    reader = pv.get_reader(tmp_path / "fields.pvd")
    assert list(reader.time_values) == [store_values(k)["strain"] for k in range(3)]
    synced.append(store.record(3))
    assert synced.n_frames == 4 and len(pv.get_reader(tmp_path / "fields.pvd").time_values) == 4


@pytest.mark.parametrize("damage", ["missing", "torn", "another frame's", "a link"])
def test_sync_writes_a_damaged_frame_again_byte_for_byte(tmp_path: Path, damage: str) -> None:
    store = small_store(tmp_path / "fields.nc", 4, Y_FACES)
    writer = FieldWriter(tmp_path, Y_FACES)
    for k in range(4):
        writer.append(store.record(k))
    frames = tmp_path / "frames"
    expected = {name: (frames / name).read_bytes() for name in listing(frames)}
    target = frames / "frame_00002.vtu"
    if damage == "missing":
        target.unlink()
    elif damage == "torn":
        target.write_bytes(expected["frame_00002.vtu"][:-50])
    elif damage == "another frame's":
        target.write_bytes(expected["frame_00001.vtu"])
    else:
        (tmp_path / "elsewhere.vtu").write_bytes(expected["frame_00002.vtu"])
        target.unlink()
        target.symlink_to(tmp_path / "elsewhere.vtu")
    assert FieldWriter.attach(tmp_path, Y_FACES).sync(store, 4) == ["frames/frame_00002.vtu"]
    assert {name: (frames / name).read_bytes() for name in listing(frames)} == expected
    assert not target.is_symlink()
    if damage == "a link":  # the link replaced, its target left as it was
        assert (tmp_path / "elsewhere.vtu").read_bytes() == expected["frame_00002.vtu"]


def test_new_writer_starts_empty_series(tmp_path: Path) -> None:
    """An empty index; frame files are not its to delete (a run's --force deletes its own)."""
    write_frames(FieldWriter(tmp_path, Y_FACES), 2)
    (tmp_path / "frames" / ".frame_00002.sb1-0123456789ab.tmp.vtu").write_text("half")
    writer = FieldWriter(tmp_path, Y_FACES)
    assert writer.n_frames == 0
    assert listing(tmp_path / "frames") == ["frame_00000.vtu", "frame_00001.vtu"]
    assert "<DataSet" not in (tmp_path / "fields.pvd").read_text()


COLUMNS = ["frame", "time", "stress"]


def test_history_append_exact(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    history = HistoryWriter(path, COLUMNS)
    assert path.read_text() == "frame,time,stress\n"
    rows = [{"frame": k, "time": 0.1 * k + 0.2, "stress": 1.0 / (k + 3)} for k in range(4)]
    for row in rows:
        history.append(row)
        assert path.read_text().endswith("\n")
    expected = ["frame,time,stress"] + [f"{r['frame']},{r['time']!r},{r['stress']!r}" for r in rows]
    assert path.read_text() == "\n".join(expected) + "\n"
    read = read_history(path)
    assert [{c: read[c][k] for c in COLUMNS} for k in range(4)] == rows
    history.append({"frame": np.int64(7), "time": np.float64(1e-310), "stress": 2})
    assert path.read_text().splitlines()[-1] == "7,1e-310,2"
    data = read_history(path)
    assert list(data) == COLUMNS
    np.testing.assert_array_equal(data["frame"], [0.0, 1.0, 2.0, 3.0, 7.0])


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -np.inf])
def test_history_refuses_non_finite(tmp_path: Path, value: float) -> None:
    path = tmp_path / "history.csv"
    history = HistoryWriter(path, COLUMNS)
    history.append({"frame": 0, "time": 0.0, "stress": 1.5})
    before = path.read_bytes()
    with pytest.raises(ValueError, match="stress"):
        history.append({"frame": 1, "time": 0.5, "stress": value})
    assert path.read_bytes() == before
    history.append({"frame": 1, "time": 0.5, "stress": 2.0})  # the refused row left no trace
    assert read_history(path)["stress"].tolist() == [1.5, 2.0]


def test_history_missing_or_unknown_column(tmp_path: Path) -> None:
    path = tmp_path / "history.csv"
    history = HistoryWriter(path, COLUMNS)
    with pytest.raises(KeyError, match="stress"):
        history.append({"frame": 0, "time": 0.0})
    with pytest.raises(KeyError, match="extra"):
        history.append({"frame": 0, "time": 0.0, "stress": 1.0, "extra": 2.0})
    assert path.read_text() == "frame,time,stress\n"
    assert listing(tmp_path) == ["history.csv"]


def test_atomic_write_json_and_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "state.json"
    atomic_write_json(path, {"b": 1.5, "a": [1, 2]})
    assert path.read_text() == '{\n  "b": 1.5,\n  "a": [\n    1,\n    2\n  ]\n}\n'
    assert json.loads(path.read_text()) == {"b": 1.5, "a": [1, 2]}
    before = path.read_bytes()
    with pytest.raises(ValueError, match="NaN"):
        atomic_write_json(path, {"x": float("nan")})
    assert path.read_bytes() == before

    def failing_fsync(fd):
        raise OSError("no space")

    monkeypatch.setattr(os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="no space"):
        atomic_write_text(path, "new content")
    assert path.read_bytes() == before
    assert listing(tmp_path) == ["state.json"]


@pytest.mark.parametrize("known", [True, False])
def test_sync_finds_a_byte_flipped_anywhere_in_a_frame(tmp_path: Path, monkeypatch, known: bool) -> None:
    """A byte flipped in the middle of frame 1 (its head and end intact): found with the writer's
    state (the CRC-32 of its files' CRC-32s, as a checkpoint holds it) or without, by making
    each frame again from its record; only that frame is written again.  With the state and no
    damage, no frame is made again."""
    store = small_store(tmp_path / "fields.nc", 4, Y_FACES)
    writer = FieldWriter(tmp_path, Y_FACES)
    for k in range(4):
        writer.append(store.record(k))
    state = writer.state()
    assert state.dtype == np.int64 and state.shape == (2,) and state[0] == 4
    frames = tmp_path / "frames"
    expected = {name: (frames / name).read_bytes() for name in listing(frames)}
    data = bytearray(expected["frame_00001.vtu"])
    data[len(data) // 2] ^= 0x04
    (frames / "frame_00001.vtu").write_bytes(bytes(data))
    again = FieldWriter.attach(tmp_path, Y_FACES)
    assert again.sync(store, 4, known=state if known else None) == ["frames/frame_00001.vtu"]
    assert {name: (frames / name).read_bytes() for name in listing(frames)} == expected
    np.testing.assert_array_equal(again.state(), state)
    if known:
        made: list[int] = []
        original = FieldWriter._frame_bytes
        monkeypatch.setattr(
            FieldWriter, "_frame_bytes", lambda self, *args: made.append(args[0]) or original(self, *args)
        )
        assert FieldWriter.attach(tmp_path, Y_FACES).sync(store, 4, known=state) == []
        assert made == []
