"""``fields.nc``: what a run writes (CF layout, the same numbers as history.csv and the VTU
frames), appends that leave the bytes before them alone, exact resume, torn files refused."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import meshio
import numpy as np
import pytest
from run_helpers import (
    SMALL,
    STORE_COLUMNS,
    cli,
    pvd_entries,
    reference_run,
    small_store,
    store_fields,
    store_values,
    write_case,
)
from run_helpers import run_quiet as run

from shearband.io.checkpoint import read_checkpoint
from shearband.io.history import read_history
from shearband.io.layout import FIELDS_NC, HISTORY, frame_path
from shearband.io.netcdf import NUMRECS, FieldsDataset, Layout, check_fields, read_fields
from shearband.io.units import COLUMNS, FIELDS

xr = pytest.importorskip("xarray")

#: SMALL with a step cap: long enough for a kill to land between frames.
SLOW = SMALL.replace("[output]", "[numerics]\ndt_max = 0.005\n\n[output]")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return reference_run(tmp_path_factory.mktemp("ref"))


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("slow")
    assert run(write_case(base, SLOW), base / "run") == 0
    return base / "run"


def open_fields(out: Path):
    return xr.open_dataset(out / FIELDS_NC, decode_times=False).load()


# --- what a run writes ---------------------------------------------------------------
def test_xarray_opens_fields_nc_with_cf_attributes(reference: Path) -> None:
    ds = open_fields(reference)
    frames = len(pvd_entries(reference))
    assert dict(ds.sizes) == {"strain": frames, "y": 40, "nv": 2}
    assert ds.attrs["Conventions"].startswith("CF-")
    assert ds.encoding["unlimited_dims"] == {"strain"}
    for name in ("chi", "log10_q", "q"):
        assert ds[name].dims == ("strain", "y")
    for name, var in ds.variables.items():
        if name == "y_bounds":  # (a boundary variable: y's attributes are its own)
            assert not var.attrs, var.attrs
            continue
        assert 0 < len(var.attrs["long_name"]) <= 40, name  # a short label (xarray's axis label)
        assert var.attrs["comment"], name
        assert "axis" not in var.attrs, name  # strain is no time, y no latitude
        assert var.attrs["units"] == "1", name  # UDUNITS: the model's scales are written "1"
    assert ds["chi"].attrs["units"] == FIELDS["chi"].units == "1" and "model_units" not in ds["chi"].attrs
    assert ds["time"].attrs["model_units"] == COLUMNS["time"].units == "tau"
    assert ds["q"].attrs["model_units"] == "1/tau" and ds["y"].attrs["model_units"] == "grain_diameter"
    assert "grain diameters" in ds["y"].attrs["long_name"] and "tau" in ds["time"].attrs["long_name"]
    assert ds["y"].attrs["bounds"] == "y_bounds"
    assert ds.attrs["history"].startswith("shearband ") and "Phys. Rev. E 90, 032204" in ds.attrs["references"]
    case = json.loads(ds.attrs["case"])
    assert case["layer"]["cells"] == 40 and case["loading"]["q"] == 1e-3
    assert ds.attrs["q_b"] == 1e-3 and ds.attrs["cells"] == 40 and ds.attrs["layer_width"] == 20.0
    assert float(ds["y_bounds"][0, 0]) == 0.0 and float(ds["y_bounds"][-1, 1]) == 20.0
    np.testing.assert_array_equal(ds["y"], 0.5 * (ds["y_bounds"][:, 0] + ds["y_bounds"][:, 1]))


def test_values_equal_history_csv_and_the_vtu_frames(reference: Path) -> None:
    ds = open_fields(reference)
    history = read_history(reference / HISTORY)
    assert set(history) <= set(ds.variables)
    for name, column in history.items():
        values = ds[name].values
        if values.dtype == bool:  # flag columns come back as bool
            values = values.astype(np.float64)
        np.testing.assert_array_equal(values.astype(np.float64), column, err_msg=name)
    for k in range(ds.sizes["strain"]):
        mesh = meshio.read(frame_path(reference, k))
        assert set(mesh.cell_data) <= set(ds.data_vars)
        for name, arrays in mesh.cell_data.items():
            np.testing.assert_array_equal(ds[name].values[k], np.asarray(arrays[0]), err_msg=f"{name} {k}")
    # pandas sees the per-frame columns as a table indexed by strain
    table = ds.drop_dims("y").to_dataframe()
    np.testing.assert_array_equal(table.index.values, history["strain"])


# --- the writer ----------------------------------------------------------------------
def _layout(cells: int = 6) -> Layout:
    return Layout(
        np.linspace(0.0, 3.0, cells + 1),
        ("chi", "q"),
        {"frame": "i4", "time": "f8", "strain": "f8", "band": "i1", "steps": "f8", "band_width": "f8"},
        {"title": "test"},
    )


def _record(k: int, cells: int = 6) -> tuple[dict, dict]:
    rng = np.random.default_rng(k)
    values = {
        "frame": k,
        "time": 0.5 * k,
        "strain": 1e-3 * k,
        "band": k % 2 == 1,
        "steps": 10 * k,
        "band_width": np.nan if k == 0 else 0.1 * k,
    }
    return values, {"chi": rng.random(cells), "q": rng.random(cells)}


def test_an_append_leaves_every_byte_before_it_alone(tmp_path: Path) -> None:
    """O(1) append: each record goes at the end; only the record count (4 bytes) changes before it."""
    path = tmp_path / FIELDS_NC
    writer = FieldsDataset(path, _layout())
    sizes = [path.stat().st_size]
    before = path.read_bytes()
    for k in range(8):
        writer.append(*_record(k))
        after = path.read_bytes()
        sizes.append(len(after))
        assert after[: NUMRECS.start] == before[: NUMRECS.start]
        assert int.from_bytes(after[NUMRECS], "big") == k + 1
        assert after[NUMRECS.stop : len(before)] == before[NUMRECS.stop :], f"record {k} rewrote earlier bytes"
        before = after
    growth = np.diff(sizes)
    assert np.all(growth == growth[0]) and growth[0] == writer.digest()[2] > 0
    data = read_fields(path)
    assert data["band"].tolist() == [0, 1, 0, 1, 0, 1, 0, 1] and np.isnan(data["band_width"][0])
    np.testing.assert_array_equal(data["chi"][5], _record(5)[1]["chi"])
    ds = xr.open_dataset(path).load()
    assert ds["band"].dtype == bool and ds["band"].attrs["flag_meanings"] == "false true"
    assert ds["band_width"].isnull().values.tolist() == [True] + [False] * 7


@pytest.mark.parametrize("header", [1_000, 12_000, 16_000])
def test_a_large_header_where_the_library_pads_its_pages(tmp_path: Path, header: int) -> None:
    """A case of some kilobytes (a schedule) in the attributes: the library pads such files to a
    page (their size no longer tells where the records are); every record reads back."""
    base = _layout(50)
    layout = Layout(base.y_faces, base.fields, base.columns, {"case": "x" * header})
    path = tmp_path / FIELDS_NC
    writer = FieldsDataset(path, layout)
    for k in range(3):
        writer.append(*_record(k, 50))
        assert path.stat().st_size == writer.begin + (k + 1) * writer.record_size
    data = read_fields(path)
    assert data["frame"].tolist() == [0, 1, 2]
    for k in range(3):
        np.testing.assert_array_equal(data["chi"][k], _record(k, 50)[1]["chi"])
    assert xr.open_dataset(path).attrs["case"] == "x" * header


@pytest.mark.parametrize("cells", [1, 6, 203])
def test_a_record_read_back_is_the_one_stored(tmp_path: Path, cells: int) -> None:
    """int8, int32 and float64 columns, NaN, an integer count stored as a float, odd cell
    counts: a record read back (and the layout of the file) is what was stored."""
    path = tmp_path / FIELDS_NC
    faces = np.linspace(0.0, 3.0, cells + 1) ** 1.5
    writer = small_store(path, 0, faces)
    stored = [writer.append(store_values(k), store_fields(k, cells)) for k in range(4)]
    other = FieldsDataset.existing(path)
    assert other.records == 4
    assert other.layout.columns == STORE_COLUMNS and list(other.layout.columns) == list(STORE_COLUMNS)
    assert other.layout.fields == ("chi", "log10_q", "q") and np.array_equal(other.layout.y_faces, faces)
    for k, record in enumerate(stored):
        back = other.record(k)
        assert {n: type(v) for n, v in back.values.items()} == {n: type(v) for n, v in record.values.items()}
        assert str(back.values) == str(record.values)  # (NaN alike)
        assert type(back.values["steps"]) is int and type(back.values["band"]) is bool
        for name in record.fields:
            np.testing.assert_array_equal(back.fields[name], record.fields[name])
    assert [v["frame"] for v in other.values(4)] == [0, 1, 2, 3]
    np.testing.assert_array_equal(other.rows("chi", [1, 3]), [stored[1].fields["chi"], stored[3].fields["chi"]])
    with pytest.raises(ValueError, match="read"):
        other.append(store_values(4), store_fields(4, cells))


def _full_disk_in(monkeypatch, name: str, after: int, errno_: int = errno.ENOSPC) -> None:
    """``os.pwrite`` to a file called ``name`` past byte ``after`` writes what fits and then
    fails with ``errno_`` (ENOSPC: a full disk)."""
    original = os.pwrite

    def pwrite(fd, data, offset):
        if os.readlink(f"/proc/self/fd/{fd}").endswith(name) and offset + len(data) > after:
            if offset < after:
                return original(fd, bytes(data)[: after - offset], offset)
            raise OSError(errno_, os.strerror(errno_))
        return original(fd, data, offset)

    monkeypatch.setattr(os, "pwrite", pwrite)


@pytest.mark.parametrize("cause", [errno.ENOSPC, errno.EFBIG])
def test_a_failed_append_is_undone(tmp_path: Path, monkeypatch, cause: int) -> None:
    """The disk fills halfway through a record (part of it written, then ENOSPC; or the file
    size limit, EFBIG): the file is cut back, its count unchanged, byte for byte; the error
    names the file and its cause; the next append makes the file an uninterrupted writer makes."""
    path, whole = tmp_path / FIELDS_NC, tmp_path / "whole.nc"
    writer, other = FieldsDataset(path, _layout()), FieldsDataset(whole, _layout())
    for k in range(3):
        writer.append(*_record(k))
        other.append(*_record(k))
    before, digest = path.read_bytes(), writer.digest()
    with pytest.MonkeyPatch.context() as patch:
        _full_disk_in(patch, FIELDS_NC, len(before) + writer.record_size // 2, cause)
        with pytest.raises(OSError) as err:
            writer.append(*_record(3))
    assert err.value.errno == cause and err.value.filename == str(path)
    assert path.read_bytes() == before and int.from_bytes(before[NUMRECS], "big") == 3
    np.testing.assert_array_equal(writer.digest(), digest)
    assert read_fields(path)["frame"].tolist() == [0, 1, 2]
    for k in range(3, 5):
        writer.append(*_record(k))
        other.append(*_record(k))
    assert path.read_bytes() == whole.read_bytes()


def test_the_count_is_raised_only_after_the_record_is_on_disk(tmp_path: Path, monkeypatch) -> None:
    """An append's writes to the file, in order: the record's bytes, an fsync, then the record
    count (4 bytes at its place in the header), then an fsync: at no instant does the count
    cover bytes not yet written and synced."""
    path = tmp_path / FIELDS_NC
    writer = FieldsDataset(path, _layout())
    writer.append(*_record(0))
    calls: list[tuple] = []
    pwrite, fsync = os.pwrite, os.fsync

    def ours(fd: int) -> bool:
        return os.readlink(f"/proc/self/fd/{fd}") == str(path)

    def tracing_pwrite(fd, data, offset):
        if ours(fd):
            calls.append(("pwrite", offset, len(data)))
        return pwrite(fd, data, offset)

    def tracing_fsync(fd):
        if ours(fd):
            calls.append(("fsync",))
        return fsync(fd)

    monkeypatch.setattr(os, "pwrite", tracing_pwrite)
    monkeypatch.setattr(os, "fsync", tracing_fsync)
    writer.append(*_record(1))
    start = writer.begin + writer.record_size
    assert calls == [("pwrite", start, writer.record_size), ("fsync",), ("pwrite", NUMRECS.start, 4), ("fsync",)]


def test_a_record_is_the_library_s(tmp_path: Path) -> None:
    """The bytes an append writes are those the netCDF library writes for the same record (its
    padding aside, which it leaves as its buffer held it): records of every kind of column,
    NaN, odd cell counts."""
    from shearband.io.netcdf import FORMAT, _padding, define, netcdf4_module, put, record_bytes
    from shearband.io.record import make_record

    for cells in (1, 3, 40):
        path, library = tmp_path / f"ours{cells}.nc", tmp_path / f"library{cells}.nc"
        store = small_store(path, 4, np.linspace(0.0, 3.0, cells + 1))
        ds = netcdf4_module().Dataset(library, "w", format=FORMAT)
        define(ds, store.layout)
        records = [make_record(store.layout, store_values(k), store_fields(k, cells)) for k in range(4)]
        for k, record in enumerate(records):
            put(ds, store.layout, k, record)
        ds.close()
        ours, theirs = path.read_bytes(), bytearray(library.read_bytes())
        size = store.record_size
        assert len(ours) == store.begin + 4 * size and theirs[: store.begin] == ours[: store.begin]
        for k in range(4):
            for start, end in _padding(store.layout):
                at = store.begin + k * size
                theirs[at + start : at + end] = bytes(end - start)
            assert record_bytes(store.layout, records[k]) == ours[store.begin + k * size : store.begin + (k + 1) * size]
        assert bytes(theirs[: len(ours)]) == ours


@pytest.mark.system
def test_a_reader_never_sees_a_torn_record(tmp_path: Path) -> None:
    """xarray opening fields.nc again and again while a run appends to it: every record it
    sees is whole (chi > 0 in every cell, the strains increasing, the record's time and
    strain those of its frame)."""
    # (500 frames: the run appends for seconds after its first compile, whatever the machine)
    text = SMALL.replace("strain = 0.02", "strain = 0.25").replace("every = 0.002", "every = 0.0005")
    case = write_case(tmp_path, text.replace("cells = 40", "cells = 200"))
    out = tmp_path / "run"
    proc = _spawn(case, out)
    seen = 0
    try:
        deadline = time.monotonic() + 300  # (a first compile of the kernel included)
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                ds = xr.open_dataset(out / FIELDS_NC, decode_times=False, cache=False).load()
            except (OSError, ValueError, RuntimeError):  # not made yet, or mid-install
                time.sleep(0.01)
                continue
            n = ds.sizes["strain"]
            if n:
                chi = ds["chi"].values
                assert np.all(np.isfinite(chi)) and np.all(chi > 0.0), f"a torn record among {n}"
                assert np.all(np.diff(ds["strain"].values) > 0.0)
                np.testing.assert_array_equal(ds["frame"].values, np.arange(n))
                seen = max(seen, n)
            ds.close()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()
    assert proc.returncode == 0 and seen >= 10, (proc.returncode, seen)


def test_reopen_cuts_to_the_checkpoint_and_continues_byte_for_byte(tmp_path: Path) -> None:
    whole, cut = tmp_path / "whole.nc", tmp_path / "cut.nc"
    writer = FieldsDataset(whole, _layout())
    for k in range(6):
        writer.append(*_record(k))
    other = FieldsDataset(cut, _layout())
    for k in range(3):
        other.append(*_record(k))
    digest = other.digest()
    other.append(*_record(3))  # written after the checkpoint ...
    with open(cut, "ab") as handle:  # ... and a record torn by a kill
        handle.write(b"\x01\x02\x03")
    again = FieldsDataset.reopen(cut, _layout(), 3, digest)
    for k in range(3, 6):
        again.append(*_record(k))
    assert cut.read_bytes() == whole.read_bytes()
    np.testing.assert_array_equal(again.digest(), writer.digest())


@pytest.mark.parametrize("damage", ["truncate", "flip", "missing", "foreign", "count"])
def test_a_file_unlike_the_checkpoint_is_refused(tmp_path: Path, damage: str) -> None:
    path = tmp_path / FIELDS_NC
    writer = FieldsDataset(path, _layout())
    for k in range(4):
        writer.append(*_record(k))
    digest, data = writer.digest(), path.read_bytes()
    n = 4
    if damage == "truncate":
        path.write_bytes(data[:-5])
    elif damage == "flip":
        path.write_bytes(data[:-30] + bytes([data[-30] ^ 0xFF]) + data[-29:])
    elif damage == "missing":
        path.unlink()
    elif damage == "foreign":
        path.write_bytes(b"\x89HDF\r\n" + data[6:])
    else:
        n = 3
    with pytest.raises(ValueError, match=FIELDS_NC):
        check_fields(path, n, digest)
    if path.exists():
        before = path.read_bytes()
        with pytest.raises(ValueError):
            FieldsDataset.reopen(path, _layout(), n, digest)
        assert path.read_bytes() == before  # nothing written


# --- a run's resume --------------------------------------------------------------------
def _spawn(case: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _stop_after_frames(out: Path, proc: subprocess.Popen, signum: int, count: int = 3) -> None:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if len(pvd_entries(out)) >= count:
                break
        except (OSError, SyntaxError, AttributeError):
            pass
        time.sleep(0.02)
    else:
        raise AssertionError(f"the run made no frames (exit {proc.poll()})")
    proc.send_signal(signum)
    proc.communicate(timeout=120)


@pytest.mark.system
@pytest.mark.parametrize("signum", [signal.SIGKILL, pytest.param(signal.SIGINT, marks=pytest.mark.slow)])
def test_a_killed_or_interrupted_run_resumes_to_the_same_file(
    tmp_path: Path, slow_reference: Path, signum: int
) -> None:
    case = write_case(tmp_path, SLOW)
    out = tmp_path / "run"
    proc = _spawn(case, out)
    _stop_after_frames(out, proc, signum)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal")
    assert read_checkpoint(out).n_frames < len(pvd_entries(slow_reference))
    result = cli("run", case, "--out", out, "--resume", "--quiet")
    assert result.returncode == 0, result.stderr
    assert (out / FIELDS_NC).read_bytes() == (slow_reference / FIELDS_NC).read_bytes()
    resumed, whole = open_fields(out), open_fields(slow_reference)
    assert resumed.identical(whole)


@pytest.mark.system
def test_a_resume_refuses_a_torn_fields_nc_with_one_line(tmp_path: Path, slow_reference: Path) -> None:
    case = write_case(tmp_path, SLOW)
    out = tmp_path / "run"
    proc = _spawn(case, out)
    _stop_after_frames(out, proc, signal.SIGTERM, count=4)
    ck = read_checkpoint(out)
    if proc.returncode == 0 or ck.n_frames < 2:
        pytest.skip("the run finished before the signal, or checkpointed too few frames")
    path = out / FIELDS_NC
    begin, size = int(ck.trackers["netcdf.digest"][1]), int(ck.trackers["netcdf.digest"][2])
    os.truncate(path, begin + size + size // 2)  # torn inside what the checkpoint counts
    before = path.read_bytes()
    result = cli("run", case, "--out", out, "--resume")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and FIELDS_NC in result.stderr and "--force" in result.stderr
    assert path.read_bytes() == before
    assert cli("run", case, "--out", out, "--force", "--quiet").returncode == 0
    assert path.read_bytes() == (slow_reference / FIELDS_NC).read_bytes()


def test_force_removes_fields_nc_with_the_run(tmp_path: Path, reference: Path) -> None:
    out = tmp_path / "run"
    shutil.copytree(reference, out)
    (out / FIELDS_NC).write_bytes(b"stale")
    assert run(write_case(tmp_path), out, "--force") == 0
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()


def test_docs_data_md_holds_the_units_table() -> None:
    from shearband.io.units import markdown_table

    doc = (Path(__file__).resolve().parents[2] / "docs" / "data.md").read_text(encoding="utf-8")
    assert markdown_table() in doc
