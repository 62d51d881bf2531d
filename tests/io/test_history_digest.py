"""history.csv's running digest: every row a checkpoint counts is checked, and what may follow it."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from shearband.io.history import HistoryWriter, check_history

COLUMNS = ["frame", "time", "stress"]


def written(tmp_path: Path, rows: int) -> tuple[Path, HistoryWriter]:
    path = tmp_path / "history.csv"
    writer = HistoryWriter(path, COLUMNS)
    for k in range(rows):
        writer.append({"frame": k, "time": 0.5 * k, "stress": 0.25 + k})
    return path, writer


def test_the_digest_is_the_file_s_rows_size_and_crc(tmp_path: Path) -> None:
    path, writer = written(tmp_path, 4)
    data = path.read_bytes()
    assert writer.digest().tolist() == [4, len(data), zlib.crc32(data)]
    reopened = HistoryWriter.reopen(path, COLUMNS, 2)
    reopened.append({"frame": 2, "time": 1.0, "stress": 2.25})
    data = path.read_bytes()
    assert reopened.digest().tolist() == [3, len(data), zlib.crc32(data)]


@pytest.mark.parametrize("edit", [lambda t: t.replace("1.25", "1.5"), lambda t: t.replace("0.0,", "0.00,")])
def test_an_edited_early_row_fails_the_digest(tmp_path: Path, edit) -> None:
    path, writer = written(tmp_path, 4)
    digest = writer.digest()
    last = writer.last_values()
    path.write_text(edit(path.read_text()))
    check_history(path, COLUMNS, 4, last)  # the last row alone does not see it
    with pytest.raises(ValueError, match="not the ones the run wrote"):
        check_history(path, COLUMNS, 4, last, digest)


def test_what_may_follow_the_counted_rows(tmp_path: Path) -> None:
    path, writer = written(tmp_path, 2)
    digest = writer.digest()
    writer.append({"frame": 2, "time": 1.0, "stress": 2.25})  # after the checkpoint, before a kill
    with open(path, "a") as handle:
        handle.write("3,1.5,3.")  # a torn row
    assert len(check_history(path, COLUMNS, 2, None, digest, rows_max=5)) == 2
    with pytest.raises(ValueError, match="more than the run's 3 rows"):
        check_history(path, COLUMNS, 3, None, None, rows_max=3)
    path.write_text(path.read_text().replace("3,1.5,3.", "1,2,3\n"))
    with pytest.raises(ValueError, match="row 4 is not a row the run wrote"):
        check_history(path, COLUMNS, 2, None, digest, rows_max=5)


def test_a_finished_history_takes_nothing_after_its_rows(tmp_path: Path) -> None:
    path, writer = written(tmp_path, 3)
    digest = writer.digest()
    assert len(check_history(path, COLUMNS, 3, writer.last_values(), digest, rows_max=3)) == 3
    with open(path, "a") as handle:
        handle.write("\n")
    with pytest.raises(ValueError, match="more than"):
        check_history(path, COLUMNS, 3, None, digest, rows_max=3)
    assert np.array_equal(writer.digest(), digest)


# --- the missing-value convention -----------------------------------------------------------
MISSING_COLUMNS_ROW = ["frame", "time", "band", "band_width", "hom_chi_qband", "band_count"]


def test_missing_values_are_empty_cells_and_read_back_as_nan(tmp_path: Path) -> None:
    """NaN in a missing-value column is an empty cell, a boolean is true/false; read_history
    gives NaN and 1.0/0.0; a resume checks a last row that holds NaN; the digest still holds."""
    from shearband.io.history import read_history

    path = tmp_path / "history.csv"
    writer = HistoryWriter(path, MISSING_COLUMNS_ROW)
    writer.append(
        {
            "frame": 0,
            "time": 0.0,
            "band": False,
            "band_width": float("nan"),
            "hom_chi_qband": float("nan"),
            "band_count": 0,
        }
    )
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
        ",".join(MISSING_COLUMNS_ROW),
        "0,0.0,false,,,0",
        "1,0.5,true,2.5,0.25,1",
        "2,1.0,false,,,0",
    ]
    data = read_history(path)
    np.testing.assert_array_equal(data["band"], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(data["band_width"], [np.nan, 2.5, np.nan])
    last, digest = writer.last_values(), writer.digest()
    assert np.isnan(last[3])
    assert len(check_history(path, MISSING_COLUMNS_ROW, 3, last, digest, rows_max=3)) == 3
    reopened = HistoryWriter.reopen(path, MISSING_COLUMNS_ROW, 3, last)
    assert reopened.digest().tolist() == digest.tolist()
    with pytest.raises(ValueError, match="not the one the checkpoint recorded"):
        check_history(path, MISSING_COLUMNS_ROW, 3, np.where(np.isnan(last), 1.0, last))


@pytest.mark.parametrize("value", [float("inf"), -float("inf")])
def test_a_missing_value_column_still_refuses_infinity(tmp_path: Path, value: float) -> None:
    writer = HistoryWriter(tmp_path / "history.csv", MISSING_COLUMNS_ROW)
    with pytest.raises(ValueError, match="band_width"):
        writer.append(
            {
                "frame": 0,
                "time": 0.0,
                "band": False,
                "band_width": value,
                "hom_chi_qband": float("nan"),
                "band_count": 0,
            }
        )


def test_nan_outside_the_missing_value_columns_is_refused(tmp_path: Path) -> None:
    """NaN is a missing value only where a writer allows it (by default the observables'
    MISSING_COLUMNS; here none)."""
    writer = HistoryWriter(tmp_path / "history.csv", MISSING_COLUMNS_ROW, missing=())
    with pytest.raises(ValueError, match="band_width"):
        writer.append(
            {"frame": 0, "time": 0.0, "band": False, "band_width": float("nan"), "hom_chi_qband": 0.5, "band_count": 0}
        )
    with pytest.raises(ValueError, match="time"):
        HistoryWriter(tmp_path / "h2.csv", MISSING_COLUMNS_ROW).append(
            {
                "frame": 0,
                "time": float("nan"),
                "band": False,
                "band_width": float("nan"),
                "hom_chi_qband": float("nan"),
                "band_count": 0,
            }
        )
