"""The compiler of the per-cell physics: numba, set up so that it cannot end a run.

* :func:`check_environment`: ``NUMBA_NUM_THREADS`` and ``NUMBA_THREADING_LAYER``
  are read before numba is imported; a value numba cannot use is an
  :class:`~shearband.errors.InputError` naming the variable (exit 2).
* :func:`jit`: numba's ``njit`` with its disk cache in numba's own places
  (``NUMBA_CACHE_DIR``, the package's ``__pycache__``, the user's cache
  directory).  Where none can be written the functions are compiled in
  memory; a cache file that cannot be read is compiled afresh and
  overwritten; a function's cache is stamped with every source file it is
  compiled from, so an edit of the physics it inlines invalidates it.
* :func:`reporting`: the one-line notes of all this (a compile starting, a
  cache that cannot be used), passed to the caller; the library prints nothing.
* At exit every live object is frozen (``gc.freeze``): the interpreter's last
  collections would otherwise walk numba's compiler objects, a large part of
  every short run's wall time, to free memory the process gives back anyway.
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import hashlib
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

from ..errors import InputError

#: Threading layers numba knows (``NUMBA_THREADING_LAYER``; a name may also start with a backend's).
THREADING_LAYERS = ("default", "safe", "threadsafe", "forksafe")
THREADING_BACKENDS = ("tbb", "omp", "workqueue")


def check_environment(environ: dict[str, str] | os._Environ[str] = os.environ) -> None:
    """Raise :class:`InputError` (key: the variable) if numba's thread settings are unusable."""
    count = environ.get("NUMBA_NUM_THREADS")
    if count is not None:
        try:
            ok = int(count) >= 1
        except ValueError:
            ok = False
        if not ok:
            raise InputError(
                f"must be a whole number of threads >= 1 (numba's thread count), got {count!r}",
                key="NUMBA_NUM_THREADS",
                source="environment",
            )
    layer = environ.get("NUMBA_THREADING_LAYER")
    if layer is not None:
        name = layer.strip().lower()
        if name not in THREADING_LAYERS and not (name and name.startswith(THREADING_BACKENDS)):
            known = ", ".join(THREADING_LAYERS + THREADING_BACKENDS)
            raise InputError(
                f"must name one of numba's threading layers ({known}), got {layer!r}",
                key="NUMBA_THREADING_LAYER",
                source="environment",
            )


check_environment()
atexit.register(gc.freeze)  # (registered before numba's handlers: runs after them)

import numba  # noqa: E402  (after the check: numba reads these variables on import)
from numba import config, get_num_threads, prange, set_num_threads  # noqa: E402
from numba.core import event  # noqa: E402
from numba.core.caching import FunctionCache  # noqa: E402

#: numba's own names the package uses, imported here alone (after the check).
__all__ = ["config", "get_num_threads", "jit", "prange", "reporting", "set_num_threads", "source_file"]

#: What is said when a compile starts (once per process).
COMPILING = "compiling the numerical kernel (once per install: later runs load it from numba's cache)"

_report: Callable[[str], None] | None = None
_note_report: Callable[[str], None] | None = None
_pending: list[str] = []
_said: set[str] = set()
#: the dispatchers :func:`jit` made (only their compiles are announced)
_ours: set[int] = set()


def _tell(key: str, text: str, note: bool = False) -> None:
    """Pass ``text`` to the reporter once per process; a problem (not a note) said while none is
    installed waits for the next :func:`reporting`."""
    if key in _said:
        return
    target = (_note_report or _report) if note else _report
    if target is None:
        if not note:
            _pending.append(text)
            _said.add(key)
        return
    _said.add(key)
    target(text)


@contextlib.contextmanager
def reporting(warn: Callable[[str], None], note: Callable[[str], None] | None = None) -> Iterator[None]:
    """While in the block, cache problems go to ``warn`` (pending ones at once) and the start of a
    compile to ``note`` (``warn`` when None), each at most once per process."""
    global _report, _note_report
    before = _report, _note_report
    _report, _note_report = warn, note
    try:
        while _pending:
            warn(_pending.pop(0))
        yield
    finally:
        _report, _note_report = before


#: How many holds of numba's compiler and LLVM locks are under way: see :func:`compiling`.
_depth = [0]


def compiling() -> bool:
    """Whether numba is compiling now: an exception raised into its compiler (a signal handler's)
    can leave LLVM's objects half made, to fail or crash later, so handlers defer while it is."""
    return _depth[0] > 0


class _Listener(event.Listener):
    """Announces the first compile of one of our functions in this process."""

    def on_start(self, ev: Any) -> None:
        data = ev.data or {}
        if id(data.get("dispatcher")) in _ours and not _said & {"no-cache", "damaged"}:  # (those say it)
            _tell("compiling", COMPILING, note=True)

    def on_end(self, ev: Any) -> None:
        pass


class _Busy(event.Listener):
    """Counts the holds of numba's compiler and LLVM locks (a compile, a cache load)."""

    def on_start(self, ev: Any) -> None:
        _depth[0] += 1

    def on_end(self, ev: Any) -> None:
        _depth[0] -= 1


event.register("numba:compile", _Listener())
for _kind in ("numba:compiler_lock", "numba:llvm_lock"):
    event.register(_kind, _Busy())


def _file_hash(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


class _Cache(FunctionCache):
    """numba's cache of one function, stamped with the files it depends on; a file that cannot
    be read or written is compiled around (and said once), never raised."""

    def __init__(self, py_func: Callable[..., Any], depends: tuple[str, ...]) -> None:
        super().__init__(py_func)
        files = self._cache_file
        files._source_stamp = (files._source_stamp, *(_file_hash(f) for f in depends))

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return super().load_overload(sig, target_context)
        except Exception as err:  # noqa: BLE001 - a damaged file: compile afresh, and overwrite it below
            _tell("damaged", f"the kernel cache in {self.cache_path} could not be read ({type(err).__name__}): rebuilt")
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        try:
            super().save_overload(sig, data)
            return
        except OSError as err:
            problem: Exception = err
        except Exception:  # noqa: BLE001 - an unreadable index: start it afresh
            try:
                self._cache_file.flush()
                super().save_overload(sig, data)
                return
            except Exception as err:  # noqa: BLE001
                problem = err
        _tell("unsaved", f"the kernel cache in {self.cache_path} could not be written ({problem}): compiled in memory")


def jit(depends: tuple[str, ...] = (), **flags: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**flags)`` with the disk cache of this module (``depends``: the source files,
    besides the function's own, whose code it is compiled from)."""

    def decorate(func: Callable[..., Any]) -> Any:
        dispatcher = numba.njit(**flags)(func)
        if not flags.get("inline") == "always":
            _ours.add(id(dispatcher))
            try:
                dispatcher._cache = _Cache(dispatcher.py_func, depends)
            except RuntimeError:  # no writable place numba knows of (numba: "cannot cache function")
                _tell(
                    "no-cache",
                    "no writable kernel cache (the package's __pycache__, ~/.cache/numba): compiling in memory "
                    "for this run; set NUMBA_CACHE_DIR to a writable directory to keep it",
                )
        return dispatcher

    return decorate


def source_file(module: str) -> str:
    """The source file of the imported module ``module`` (for ``depends``)."""
    path = sys.modules[module].__file__
    assert path is not None
    return path
