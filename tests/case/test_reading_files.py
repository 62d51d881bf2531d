"""Case files that are no files: a FIFO (``check`` used to wait for a writer forever), a directory, a
socket, and an empty name (the error named no file).  Each is one line naming the file, exit 2."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from shearband.case.reading import read_toml
from shearband.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
CASE = ROOT / "cases" / "sand_localizing.toml"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``shearband ARGS`` in a child process: a regression that blocks fails by its timeout."""
    return subprocess.run(
        [sys.executable, "-m", "shearband", *args], cwd=cwd, capture_output=True, text=True, timeout=60
    )


@pytest.mark.system
@pytest.mark.parametrize("command", ["check", "run", "sweep"])
def test_a_fifo_is_refused_without_waiting(tmp_path, command):
    fifo = tmp_path / "f.toml"
    os.mkfifo(fifo)
    extra = ["--out", "out"] if command != "check" else []
    result = _cli(command, "f.toml", *extra, cwd=tmp_path)
    assert result.returncode == 2 and result.stderr.count("\n") == 1, result.stderr
    assert "f.toml: cannot read case file: it is a FIFO (named pipe), not a regular file" in result.stderr
    assert not (tmp_path / "out").exists()


def test_a_directory_and_a_socket_are_refused(tmp_path):
    with pytest.raises(InputError) as info:
        read_toml(tmp_path)
    assert str(info.value) == f"{tmp_path}: cannot read case file: it is a directory, not a regular file"
    path = tmp_path / "s.toml"
    server = socket.socket(socket.AF_UNIX)
    try:
        server.bind(str(path))
        with pytest.raises(InputError) as info:
            read_toml(path)
        assert str(info.value) == f"{path}: cannot read case file: it is a socket, not a regular file"
    finally:
        server.close()


def test_a_link_to_a_case_file_is_read(tmp_path):
    link = tmp_path / "link.toml"
    link.symlink_to(CASE)
    assert read_toml(link) == read_toml(CASE)


@pytest.mark.system
def test_an_empty_name_is_named(tmp_path):
    result = _cli("check", "", cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr == "shearband: error: '': no such file (the case file's name is empty)\n"
    with pytest.raises(InputError) as info:
        read_toml("")
    assert info.value.source == "''"
