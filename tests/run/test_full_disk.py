"""A disk that fills, or the file size limit, while a run appends to ``fields.nc``: the run stops
with one line naming the file and the cause, every record a reader sees is whole, the resume
makes the uninterrupted run's file byte for byte."""

from __future__ import annotations

import errno
import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, reference_run, write_case
from run_helpers import run_quiet as run

from shearband.io.checkpoint import read_checkpoint
from shearband.io.layout import FIELDS_NC, HISTORY
from shearband.io.netcdf import NUMRECS, read_fields


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    return reference_run(tmp_path_factory.mktemp("ref"))


def _store_shape(reference: Path) -> tuple[int, int]:
    """``(begin, record size)`` of the reference's ``fields.nc``."""
    digest = read_checkpoint(reference).trackers["netcdf.digest"]
    return int(digest[1]), int(digest[2])


def _whole_records(out: Path, reference: Path) -> int:
    """The records ``out``'s ``fields.nc`` counts, checked whole: its bytes are the reference's
    up to them (the count aside), and every value a reader gets is the reference's."""
    begin, size = _store_shape(reference)
    data, whole = (out / FIELDS_NC).read_bytes(), (reference / FIELDS_NC).read_bytes()
    count = int.from_bytes(data[NUMRECS], "big")
    assert len(data) >= begin + count * size
    assert data[NUMRECS.stop : begin + count * size] == whole[NUMRECS.stop : begin + count * size]
    seen, expected = read_fields(out / FIELDS_NC), read_fields(reference / FIELDS_NC)
    for name in ("chi", "stress", "mean_chi", "q"):
        np.testing.assert_array_equal(seen[name], expected[name][:count])
    return count


def _limit_file_size(limit: int):
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return apply


@pytest.mark.system
def test_the_file_size_limit_stops_the_run_with_one_line_and_whole_records(tmp_path: Path, reference: Path) -> None:
    """``ulimit -f`` below the store's final size (a real RLIMIT_FSIZE in the run's process, whose
    SIGXFSZ Python ignores): exit 4, one line naming fields.nc and the limit, no crash at exit;
    the file holds whole records only, and the resume (no limit) makes the reference's file."""
    begin, size = _store_shape(reference)
    limit = begin + 5 * size + size // 2
    case, out = write_case(tmp_path), tmp_path / "run"
    proc = subprocess.run(
        [sys.executable, "-m", "shearband", "run", str(case), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        preexec_fn=_limit_file_size(limit),
    )
    assert proc.returncode == 4, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and str(out / FIELDS_NC) in lines[0], proc.stderr
    assert "File too large" in lines[0] and "ulimit -f" in lines[0] and "grow" not in lines[0]
    assert _whole_records(out, reference) == 5
    assert (out / FIELDS_NC).stat().st_size == begin + 5 * size
    assert run(case, out, "--resume") == 0
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()
    assert (out / HISTORY).read_bytes() == (reference / HISTORY).read_bytes()


@pytest.mark.parametrize("records", [1, 4, 9])
def test_a_full_disk_inside_a_record_stops_with_one_line_and_resumes(
    tmp_path: Path, reference: Path, monkeypatch, capsys, records: int
) -> None:
    """ENOSPC in the middle of record ``records`` (part of it written): exit 4, one line naming
    fields.nc and the full disk; a reader sees the records before it, whole; the resume makes
    the reference's file byte for byte."""
    begin, size = _store_shape(reference)
    after = begin + records * size + size // 3
    original = os.pwrite

    def pwrite(fd, data, offset):
        if os.readlink(f"/proc/self/fd/{fd}").endswith(FIELDS_NC) and offset + len(data) > after:
            if offset < after:
                return original(fd, bytes(data)[: after - offset], offset)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(fd, data, offset)

    case, out = write_case(tmp_path), tmp_path / "run"
    capsys.readouterr()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "pwrite", pwrite)
        assert run(case, out) == 4
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and f"{out / FIELDS_NC}: No space left on device (the disk is full)" in lines[0], lines
    assert _whole_records(out, reference) == records
    assert run(case, out, "--resume") == 0
    assert (out / FIELDS_NC).read_bytes() == (reference / FIELDS_NC).read_bytes()


def test_a_failed_history_row_is_taken_back(tmp_path: Path, reference: Path, monkeypatch) -> None:
    """ENOSPC halfway through a history row: the file is left as it was (no torn row for a
    reader), the run stops with exit 4 and resumes to the reference's history.csv."""
    size = len((reference / HISTORY).read_text().splitlines()[0]) + 1
    rows = (reference / HISTORY).read_bytes().split(b"\n")
    after = size + len(rows[1]) + 1 + len(rows[2]) // 2
    original = os.pwrite

    def pwrite(fd, data, offset):
        if os.readlink(f"/proc/self/fd/{fd}").endswith(HISTORY) and offset + len(data) > after:
            if offset < after:
                original(fd, bytes(data)[: after - offset], offset)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return original(fd, data, offset)

    case, out = write_case(tmp_path, SMALL), tmp_path / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(os, "pwrite", pwrite)
        assert run(case, out) == 4
    assert (out / HISTORY).read_bytes() == b"\n".join(rows[:2]) + b"\n"
    assert run(case, out, "--resume") == 0
    assert (out / HISTORY).read_bytes() == (reference / HISTORY).read_bytes()
