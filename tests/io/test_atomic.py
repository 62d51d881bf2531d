"""Atomic writes: only onto regular files or new paths; through symlinks; modes kept; user paths named."""

from __future__ import annotations

import errno
import os
import stat
from pathlib import Path

import pytest
from run_helpers import cli

from shearband.errors import InputError
from shearband.io import atomic


def test_a_special_file_is_refused_and_left_alone(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="named pipe") as info:
        atomic.atomic_write_text(fifo, "x")
    assert str(fifo) in str(info.value)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert os.listdir(tmp_path) == ["pipe"]  # no temporary file left


@pytest.mark.system
def test_homogeneous_out_onto_a_special_file_is_one_line_exit_2(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    result = cli("homogeneous", "--q", "1e-3", "--out", fifo)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and str(fifo) in result.stderr and "Traceback" not in result.stderr
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_a_symlink_is_written_through_at_its_target(tmp_path: Path) -> None:
    elsewhere = tmp_path / "data"
    elsewhere.mkdir()
    target = elsewhere / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    atomic.atomic_write_text(link, "new\n")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new\n"


def test_an_existing_file_keeps_its_mode(tmp_path: Path) -> None:
    path = tmp_path / "secret.json"
    path.write_text("{}")
    path.chmod(0o600)
    atomic.atomic_write_json(path, {"a": 1})
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    fresh = tmp_path / "fresh.json"
    atomic.atomic_write_json(fresh, {})
    assert stat.S_IMODE(fresh.stat().st_mode) == atomic._file_mode()


def test_a_failed_write_names_the_target_not_the_temporary_file(tmp_path: Path, monkeypatch) -> None:
    def full(tmp, data, target):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))

    monkeypatch.setattr(atomic, "write_and_replace", full)
    target = tmp_path / "summary.json"
    with pytest.raises(OSError) as info:
        atomic.atomic_write_text(target, "x")
    assert info.value.filename == str(target) and info.value.errno == errno.ENOSPC
    assert os.listdir(tmp_path) == []


def test_a_directory_that_refuses_files_is_named(tmp_path: Path, monkeypatch) -> None:
    real_open = os.open

    def refused(path, *args, **kwargs):
        if ".tmp" in str(path):
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", refused)
    with pytest.raises(PermissionError) as info:
        atomic.atomic_write_text(tmp_path / "x.json", "x")
    assert info.value.filename == str(tmp_path)


@pytest.mark.parametrize(
    "temp, user",
    [
        ("/r/.summary.json.sb123-0123456789ab.tmp", "/r/summary.json"),
        ("/r/frames/.frame_00003.sb9-abcdef012345.tmp.vtu", "/r/frames/frame_00003.vtu"),
        ("/r/.notes.tmp", "/r/.notes.tmp"),
        ("/r/.summary.json.k2j4_x9a.tmp", "/r/.summary.json.k2j4_x9a.tmp"),
        ("/r/history.csv", "/r/history.csv"),
    ],
)
def test_user_path_of_a_temporary_name(temp: str, user: str) -> None:
    assert atomic.user_path(temp) == user


def test_temporary_names_carry_the_pid_and_round_trip() -> None:
    names = {atomic.temp_name("summary.json") for _ in range(50)}
    assert len(names) == 50 and all(f".sb{os.getpid()}-" in n for n in names)
    assert {atomic.temp_target(n) for n in names} == {"summary.json"}
    frame = atomic.temp_name("frame_00002.vtu", ".vtu")
    assert frame.endswith(".tmp.vtu") and atomic.temp_target(frame) == "frame_00002.vtu"


def test_a_run_file_is_never_written_through_a_link(tmp_path: Path) -> None:
    """``follow=False`` (a run directory's files): a link is refused, its target untouched."""
    precious = tmp_path / "precious"
    precious.write_text("mine\n")
    link = tmp_path / "summary.json"
    link.symlink_to(precious)
    for write in (
        lambda: atomic.atomic_write_text(link, "x", follow=False),
        lambda: atomic.durable_write_at(link, b"x", 0, follow=False),
        lambda: atomic.read_own_bytes(link),
    ):
        with pytest.raises(OSError) as info:
            write()
        assert info.value.errno == errno.ELOOP and str(link) in str(info.value)
    assert precious.read_text() == "mine\n" and link.is_symlink()
    assert sorted(os.listdir(tmp_path)) == ["precious", "summary.json"]


def test_only_shearband_temporaries_of_the_named_files_are_removed(tmp_path: Path) -> None:
    mine = [".notes.tmp", ".mine.tmp", ".summary.json.abcdefgh.tmp", ".other.csv.sb1-0123456789ab.tmp"]
    for name in mine:
        (tmp_path / name).write_text("user")
    target = tmp_path / "elsewhere"
    target.write_text("keep")
    (tmp_path / ".history.csv.sb2-0123456789ab.tmp").symlink_to(target)
    left = tmp_path / ".summary.json.sb1-0123456789ab.tmp"
    left.write_text("half")
    atomic.remove_temp_files(tmp_path, ["summary.json", "history.csv"])
    assert not left.exists()
    assert sorted(os.listdir(tmp_path)) == sorted([*mine, "elsewhere", ".history.csv.sb2-0123456789ab.tmp"])
    assert target.read_text() == "keep"


def test_own_temporaries_are_removed_at_exit(tmp_path: Path) -> None:
    fd, tmp = atomic.make_temp(tmp_path / "summary.json")
    os.close(fd)
    (tmp_path / ".notes.tmp").write_text("user")
    atomic.remove_own_temps()
    assert os.listdir(tmp_path) == [".notes.tmp"]


def test_streamed_text_replaces_only_when_complete(tmp_path: Path) -> None:
    path = tmp_path / "rows.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError), atomic.atomic_text_stream(path) as handle:
        handle.write("half")
        raise RuntimeError("cut")
    assert path.read_text() == "old\n" and os.listdir(tmp_path) == ["rows.csv"]
    with atomic.atomic_text_stream(path) as handle:
        handle.write("a\n")
        handle.write("b\n")
    assert path.read_text() == "a\nb\n"
