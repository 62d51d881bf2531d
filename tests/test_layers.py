"""The package's layers, as the README's layout section tells them: imports only go down.

``physics`` (pure functions) <- ``model`` <- ``solvers`` <- ``case`` (input)
<- ``io`` (output) <- ``run`` <- ``sweep`` <- ``cli``; ``errors`` serves them all.  Every relative import of every
module is read with :mod:`ast` (type-checking-only imports included), so a
module that reaches upward fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "shearband"
LAYERS = ("physics", "model", "solvers", "case", "io", "run", "sweep", "inference")
MODULES = sorted(p for p in PACKAGE.rglob("*.py") if len(p.relative_to(PACKAGE).parts) == 2)


def imported_subpackages(path: Path) -> set[str]:
    """The subpackages ``path`` imports from (relative imports)."""
    own = path.relative_to(PACKAGE).parts[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found.add(own)
        elif isinstance(node, ast.ImportFrom) and node.level == 2:
            found.add((node.module or "").split(".")[0])
    return found


def test_every_layer_has_modules():
    """The glob sees the subpackages (a wrong path would test nothing)."""
    assert {p.relative_to(PACKAGE).parts[0] for p in MODULES} >= set(LAYERS)


@pytest.mark.parametrize("path", MODULES, ids=[str(p.relative_to(PACKAGE)) for p in MODULES])
def test_imports_only_go_down(path):
    own = LAYERS.index(path.relative_to(PACKAGE).parts[0])
    for target in imported_subpackages(path) & set(LAYERS):
        assert LAYERS.index(target) <= own, f"{path.relative_to(PACKAGE)} imports from {target}"
    assert "cli" not in imported_subpackages(path)
