"""history.csv: its cells (missing values, booleans), and the file as an export of the store."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from run_helpers import STORE_COLUMNS, small_store, store_values

from shearband.io.history import HistoryWriter, read_history

COLUMNS = list(STORE_COLUMNS)


def test_sync_writes_the_store_s_rows_as_appends_would(tmp_path: Path) -> None:
    """The file synced from the store is byte for byte the one appended frame by frame; a file
    that already holds the rows is left alone (nothing written, nothing said)."""
    store = small_store(tmp_path / "fields.nc", 5)
    appended = HistoryWriter(tmp_path / "appended.csv", COLUMNS)
    for k in range(5):
        appended.append(store.record(k))
    synced = HistoryWriter.attach(tmp_path / "history.csv", COLUMNS)
    assert synced.sync(store, 5) == ["history.csv"]
    assert (tmp_path / "history.csv").read_bytes() == (tmp_path / "appended.csv").read_bytes()
    stamp = os.stat(tmp_path / "history.csv").st_mtime_ns
    assert HistoryWriter.attach(tmp_path / "history.csv", COLUMNS).sync(store, 5) == []
    assert os.stat(tmp_path / "history.csv").st_mtime_ns == stamp
    lines = (tmp_path / "history.csv").read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    assert lines[1].split(",")[4:] == ["false", "", "0"] and lines[2].split(",")[4] == "true"
    assert lines[3].split(",")[0] == "2" and lines[3].split(",")[-1] == "20"  # integers stay integers


@pytest.mark.parametrize("damage", ["missing", "cut", "edited", "longer", "torn row"])
def test_sync_rebuilds_a_damaged_file_and_appends_continue(tmp_path: Path, damage: str) -> None:
    store = small_store(tmp_path / "fields.nc", 6)
    path = tmp_path / "history.csv"
    whole = HistoryWriter(path, COLUMNS)
    for k in range(6):
        whole.append(store.record(k))
    expected = path.read_bytes()
    text = path.read_text()
    if damage == "missing":
        path.unlink()
    elif damage == "cut":
        path.write_text("\n".join(text.splitlines()[:3]) + "\n")
    elif damage == "edited":
        path.write_text(text.replace(repr(store_values(2)["stress"]), "0.5"))
    elif damage == "longer":
        path.write_text(text + text.splitlines()[-1] + "\n")
    else:
        path.write_text(text + "6,1.5,0.0")
    cut = expected[: expected.index(b"\n5,")]  # the first 5 rows, then the 6th appended
    writer = HistoryWriter.attach(path, COLUMNS)
    assert writer.sync(store, 5) == ["history.csv"]
    assert path.read_bytes() == cut + b"\n"
    writer.append(store.record(5))
    assert path.read_bytes() == expected


def test_missing_values_are_empty_cells_and_read_back_as_nan(tmp_path: Path) -> None:
    """NaN in a missing-value column is an empty cell, a boolean is true/false; read_history
    gives NaN and 1.0/0.0."""
    columns = ["frame", "time", "band", "band_width", "hom_chi_qband", "band_count"]
    path = tmp_path / "history.csv"
    writer = HistoryWriter(path, columns)
    nan = float("nan")
    writer.append({"frame": 0, "time": 0.0, "band": False, "band_width": nan, "hom_chi_qband": nan, "band_count": 0})
    writer.append({"frame": 1, "time": 0.5, "band": True, "band_width": 2.5, "hom_chi_qband": 0.25, "band_count": 1})
    writer.append(
        {
            "frame": 2,
            "time": 1.0,
            "band": np.bool_(False),
            "band_width": np.nan,
            "hom_chi_qband": np.nan,
            "band_count": 0,
        }
    )
    assert path.read_text().splitlines() == [
        ",".join(columns),
        "0,0.0,false,,,0",
        "1,0.5,true,2.5,0.25,1",
        "2,1.0,false,,,0",
    ]
    data = read_history(path)
    np.testing.assert_array_equal(data["band"], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(data["band_width"], [np.nan, 2.5, np.nan])


@pytest.mark.parametrize("value", [float("inf"), -float("inf")])
def test_a_missing_value_column_still_refuses_infinity(tmp_path: Path, value: float) -> None:
    writer = HistoryWriter(tmp_path / "history.csv", ["frame", "band_width"])
    with pytest.raises(ValueError, match="band_width"):
        writer.append({"frame": 0, "band_width": value})


def test_nan_outside_the_missing_value_columns_is_refused(tmp_path: Path) -> None:
    """NaN is a missing value only where a writer allows it (by default the observables'
    MISSING_COLUMNS; here none)."""
    writer = HistoryWriter(tmp_path / "history.csv", ["frame", "band_width"], missing=())
    with pytest.raises(ValueError, match="band_width"):
        writer.append({"frame": 0, "band_width": float("nan")})
    with pytest.raises(ValueError, match="time"):
        HistoryWriter(tmp_path / "h2.csv", ["frame", "time"]).append({"frame": 0, "time": float("nan")})
