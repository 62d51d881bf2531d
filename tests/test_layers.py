"""The package's layers, as the README's layout section tells them: imports only go down, none
reaches the package face, and none closes a circle.

``errors`` and ``_version`` (the base) <- ``physics`` (pure functions) <- ``model`` <- ``solvers``
<- ``case`` (input) <- ``io`` (output) <- ``run`` <- ``sweep`` <- ``api`` and ``cli``
<- the package face (``shearband/__init__``, ``__main__`` and the deprecated old paths).  Every
import of every module is read with :mod:`ast` (imports inside functions and type-checking-only
ones included), so a module that reaches upward, or two that need each other, fail here.
``python tests/test_layers.py`` prints the graph's circles and upward arrows.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "shearband"
LAYERS = ("physics", "model", "solvers", "case", "io", "run", "sweep", "inference")
#: Top-level modules below every layer, and beside the command line.
BASE = ("errors", "_version", "_deprecated", "_public")
TOP = ("api", "cli")
#: Circles known to be under removal, each as the set of its modules; a new circle, or one of
#: these that has gone (so its entry must go too), fails.
KNOWN_CIRCLES: tuple[frozenset[str], ...] = ()


def module_name(path: Path) -> str:
    """``shearband.run.band`` for ``shearband/run/band.py``, ``shearband.cli`` for its ``__init__``."""
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _package_of(name: str) -> str:
    return name if MODULES[name].name == "__init__.py" else name.rpartition(".")[0]


def imported_modules(name: str) -> set[str]:
    """The modules of the package that module ``name`` imports (a name imported from a package
    that is a module of its own counts as that module)."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = _package_of(name).split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            elif (node.module or "").split(".")[0] == "shearband":
                target = str(node.module)
            else:
                continue
            for alias in node.names:
                found.add(f"{target}.{alias.name}" if f"{target}.{alias.name}" in MODULES else target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "shearband")
    return {m for m in found if m in MODULES and m != name}


GRAPH: dict[str, set[str]] = {name: imported_modules(name) for name in MODULES}


def rank(name: str) -> int:
    """The layer of module ``name``: 0 the base, 1.. the layers, then api and cli, then the face."""
    parts = name.split(".")
    if len(parts) > 1 and parts[1] in BASE:
        return 0
    if len(parts) > 1 and parts[1] in LAYERS:
        return 1 + LAYERS.index(parts[1])
    if len(parts) > 1 and parts[1] in TOP:
        return 1 + len(LAYERS)
    return 2 + len(LAYERS)  # shearband itself, __main__, the deprecated old paths


def upward_arrows() -> list[tuple[str, str]]:
    return [(a, b) for a in sorted(GRAPH) for b in sorted(GRAPH[a]) if rank(b) > rank(a)]


def circles() -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan), names without ``shearband.``."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(GRAPH[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(frozenset(m.removeprefix("shearband.") for m in component))

    for v in sorted(GRAPH):
        if v not in index:
            visit(v)
    return found


def test_the_graph_sees_every_layer() -> None:
    """The glob and the resolver see the subpackages and their arrows (a wrong path would test nothing)."""
    assert {name.split(".")[1] for name in MODULES if name.count(".") >= 2} >= set(LAYERS) | {"cli"}
    assert "shearband.physics.params" in GRAPH["shearband.model.layer"]
    assert "shearband.cli.view" in GRAPH["shearband.cli"]


@pytest.mark.parametrize("name", sorted(MODULES), ids=[m.removeprefix("shearband.") for m in sorted(MODULES)])
def test_imports_only_go_down(name: str) -> None:
    for target in sorted(GRAPH[name]):
        assert rank(target) <= rank(name), f"{name} imports {target}, a layer above it"


def test_nothing_inside_imports_the_package_face() -> None:
    """``shearband/__init__`` (and the old paths that re-export) is for users: a module of the package
    that imported it would climb to the top and could close a circle through :mod:`shearband.api`."""
    face = {name for name in MODULES if rank(name) == rank("shearband")}
    assert "shearband" in face and "shearband.view" in face
    for name in sorted(MODULES):
        if name not in face:
            assert not GRAPH[name] & face, f"{name} imports the package face: {sorted(GRAPH[name] & face)}"


def test_no_import_circle() -> None:
    new = [sorted(c) for c in circles() if c not in KNOWN_CIRCLES]
    assert not new, f"modules that import each other: {new}"


def test_every_known_circle_is_still_there() -> None:
    """An entry of :data:`KNOWN_CIRCLES` that no longer closes is removed from it."""
    gone = [sorted(c) for c in KNOWN_CIRCLES if c not in circles()]
    assert not gone, f"these circles are gone: remove them from KNOWN_CIRCLES: {gone}"


def test_the_circle_finder_finds_a_circle() -> None:
    """The finder on a graph with one circle and one tail (so that an empty answer means something)."""
    saved = dict(GRAPH)
    try:
        GRAPH.clear()
        GRAPH.update({"shearband.a": {"shearband.b"}, "shearband.b": {"shearband.a"}, "shearband.c": {"shearband.a"}})
        assert circles() == [frozenset({"a", "b"})]
    finally:
        GRAPH.clear()
        GRAPH.update(saved)


if __name__ == "__main__":
    arrows, found = upward_arrows(), circles()
    print(f"{len(MODULES)} modules, {sum(map(len, GRAPH.values()))} arrows")
    print(f"circles: {len(found)}")
    for circle in found:
        print("  " + " <-> ".join(sorted(circle)))
    print(f"upward arrows: {len(arrows)}")
    for a, b in arrows:
        print(f"  {a} -> {b}")
    sys.exit(0)
