"""The compiled kernel cannot end a run: an unwritable or damaged cache, numba's thread settings.

Problem (each a ``shearband run`` in a fresh process, as a user starts it):

* no place numba may write its cache (no writable HOME, a read-only
  site-packages: every cache location refuses, as on a read-only file
  system): the run finishes, compiled in memory, with one line saying so and
  the numbers of a run with a cache;
* every cache file cut to 100 bytes (``truncate -s 100``): the run finishes
  with one line saying the cache was rebuilt, its numbers those of the run
  that wrote the cache; the next run loads the rebuilt cache (says nothing);
* ``NUMBA_NUM_THREADS`` 0, -1 or ``abc``, ``NUMBA_THREADING_LAYER=bogus``: one
  line naming the variable, exit 2, nothing run.

Never a traceback, never "numerical failure".  The file reads only the
standard library and pytest, so it runs against any version of the package.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

CASE = """\
[layer]
width = 20.0
cells = 40

[loading]
q = 1e-3
strain = 0.01

[initial]
chi = 0.1
perturbation = 0.1
center = 10.0

[output]
every = 0.005
"""

#: ``shearband`` with every cache location of numba refusing to be written (a read-only file system).
READ_ONLY = """\
import errno, sys
import numba.core.caching as caching

def read_only(self):
    raise OSError(errno.EROFS, "Read-only file system", self.get_cache_path())

caching._CacheLocator.ensure_cache_path = read_only
from shearband.cli import main
sys.exit(main(sys.argv[1:]))
"""


def shearband(
    tmp: Path, out: str, env: dict[str, str], driver: str | None = None, *extra: str
) -> subprocess.CompletedProcess:
    case = tmp / "case.toml"
    case.write_text(CASE)
    head = [sys.executable, "-c", driver] if driver else [sys.executable, "-m", "shearband"]
    return subprocess.run(
        [*head, "run", str(case), "--out", str(tmp / out), *extra],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **env},
    )


def final(tmp: Path, out: str) -> dict:
    return json.loads((tmp / out / "summary.json").read_text())["final"]


def lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.strip()]


@pytest.mark.system
def test_a_cache_nobody_may_write_compiles_in_memory_with_one_line(tmp_path: Path) -> None:
    home = tmp_path / "no-home"  # does not exist: no ~/.cache either
    unwritable = shearband(tmp_path, "memory", {"HOME": str(home), "XDG_CACHE_HOME": str(home)}, READ_ONLY)
    assert unwritable.returncode == 0, unwritable.stderr
    assert "Traceback" not in unwritable.stderr
    said = [line for line in lines(unwritable.stderr) if "finished" not in line]
    assert len(said) == 1 and "cache" in said[0] and "NUMBA_CACHE_DIR" in said[0], said
    cached = shearband(tmp_path, "cached", {"NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    assert cached.returncode == 0, cached.stderr
    assert final(tmp_path, "memory") == final(tmp_path, "cached")


@pytest.mark.system
def test_a_damaged_cache_is_rebuilt_and_the_numbers_stay(tmp_path: Path) -> None:
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    first = shearband(tmp_path, "first", env)
    assert first.returncode == 0, first.stderr
    files = [f for f in (tmp_path / "cache").rglob("*") if f.suffix in (".nbi", ".nbc")]
    assert files, "the first run wrote no cache"
    for f in files:
        os.truncate(f, 100)
    damaged = shearband(tmp_path, "damaged", env)
    assert damaged.returncode == 0, damaged.stderr
    assert "Traceback" not in damaged.stderr
    said = [line for line in lines(damaged.stderr) if "finished" not in line]
    assert len(said) == 1 and "cache" in said[0], said
    assert final(tmp_path, "damaged") == final(tmp_path, "first")
    assert all(f.stat().st_size > 100 for f in files if f.exists())
    after = shearband(tmp_path, "after", env)
    assert after.returncode == 0 and [line for line in lines(after.stderr) if "finished" not in line] == []
    assert final(tmp_path, "after") == final(tmp_path, "first")


@pytest.mark.system
@pytest.mark.parametrize(
    "variable, value",
    [
        ("NUMBA_NUM_THREADS", "0"),
        ("NUMBA_NUM_THREADS", "-1"),
        ("NUMBA_NUM_THREADS", "abc"),
        ("NUMBA_THREADING_LAYER", "bogus"),
    ],
)
def test_numba_thread_settings_it_cannot_use_are_one_line_naming_the_variable(
    tmp_path: Path, variable: str, value: str
) -> None:
    result = shearband(tmp_path, "run", {variable: value})
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "numerical failure" not in result.stderr
    said = lines(result.stderr)
    assert len(said) == 1 and variable in said[0] and repr(value) in said[0], said
    assert not (tmp_path / "run").exists()


def test_only_the_compiler_module_imports_numba() -> None:
    """numba reads its thread settings on import, so only :mod:`shearband.physics.jit`, which
    checks them first, may import it (no marker: no process is started)."""
    import ast

    package = Path(__file__).resolve().parents[2] / "shearband"
    importers = set()
    for path in package.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            module = node.module if isinstance(node, ast.ImportFrom) and node.level == 0 else None
            if any(n.split(".")[0] == "numba" for n in names) or (module or "").split(".")[0] == "numba":
                importers.add(path.relative_to(package).as_posix())
    assert importers == {"physics/jit.py"}


def test_a_function_s_cache_is_stamped_with_the_files_it_inlines(tmp_path: Path) -> None:
    """The face pass reads the cell pass's rows by the indices of another file, so its cache must
    go stale when that file changes (numba stamps the function's own file only); no process is
    started."""
    from shearband.model import kernel
    from shearband.physics import jit

    stamp = kernel.faces._cache._cache_file._source_stamp
    cell_file = Path(jit.source_file("shearband.physics.cell"))
    assert stamp[-1] == jit._file_hash(str(cell_file))
    other = tmp_path / "other.py"
    other.write_text("x = 1\n")
    before = jit._Cache(kernel.faces.py_func, (str(other),))._cache_file._source_stamp
    other.write_text("x = 2\n")
    after = jit._Cache(kernel.faces.py_func, (str(other),))._cache_file._source_stamp
    assert before[0] == after[0] and before != after


def test_the_compiler_s_lines_reach_the_caller_once(monkeypatch) -> None:
    """A cache problem met before any caller listens waits for the next :func:`reporting`; the
    start of a compile goes to ``note`` (a problem to ``warn``), each once per process, and
    nothing is said outside :func:`reporting` (the library prints nothing)."""
    from types import SimpleNamespace

    from shearband.model import kernel
    from shearband.physics import jit

    monkeypatch.setattr(jit, "_said", set())
    monkeypatch.setattr(jit, "_pending", [])
    jit._tell("no-cache", "no writable kernel cache")
    compile_starts = SimpleNamespace(data={"dispatcher": kernel.faces})
    warned: list[str] = []
    noted: list[str] = []
    with jit.reporting(warned.append, noted.append):
        assert warned == ["no writable kernel cache"]
        jit._Listener().on_start(compile_starts)  # compiling in memory: said already
        assert noted == []
    monkeypatch.setattr(jit, "_said", set())
    jit._Listener().on_start(compile_starts)  # nobody listens: not kept
    with jit.reporting(warned.append, noted.append):
        jit._Listener().on_start(compile_starts)
        jit._Listener().on_start(compile_starts)
        jit._Listener().on_start(SimpleNamespace(data={"dispatcher": object()}))  # not ours
    assert noted == [jit.COMPILING] and warned == ["no writable kernel cache"]


def test_the_heap_is_frozen_at_exit_after_numba_s_handlers() -> None:
    """At exit the compiler's module freezes the heap (``gc.freeze``), so the interpreter's last
    collections do not walk numba's objects; a handler registered before the import runs after
    it and sees the heap frozen (one process, no timing)."""
    code = (
        "import atexit, gc\n"
        "atexit.register(lambda: print('frozen', gc.get_freeze_count() > 0))\n"
        "import shearband.physics.jit\n"
        "print('before exit', gc.get_freeze_count() > 0)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.split() == ["before", "exit", "False", "frozen", "True"]
