"""The package's metadata: what each install brings, the oldest versions CI proves, the files beside it.

``pip install shearband`` brings the solver and its writers and the case files
of ``cases/`` (as ``shearband.cases``); the FiPy backend, the figures, the
renderer and the Dask cluster are extras, and every message that names an
extra names one that brings what it asks for.  Every lower bound in
``pyproject.toml`` is pinned in ``.ci/min-constraints.txt``, with which
``.ci/run`` installs the package a second time and runs the suite.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

import shearband

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
SETUPTOOLS = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
CONSTRAINTS = ROOT / ".ci" / "min-constraints.txt"
PACKAGE = ROOT / "shearband"

#: The distribution that provides each third-party module the package imports.
DISTRIBUTION = {
    "numpy": "numpy",
    "scipy": "scipy",
    "meshio": "meshio",
    "tqdm": "tqdm",
    "fipy": "fipy",
    "distributed": "distributed",
    "dask": "distributed",
    "matplotlib": "matplotlib",
    "pyvista": "pyvista",
    "numba": "numba",
    "netCDF4": "netcdf4",
    "xarray": "xarray",
    "sksundae": "scikit-sundae",
    "emcee": "emcee",
    "arviz": "arviz",
}
#: Extras that install other extras of the package itself.
COMPOSITE = {"all", "test", "bench"}


def requirements(extra: str | None = None) -> list[Requirement]:
    """The requirements of the base install (``extra=None``) or of one extra, as written."""
    lines = PYPROJECT["dependencies"] if extra is None else PYPROJECT["optional-dependencies"][extra]
    return [Requirement(line) for line in lines]


def resolved(extra: str | None = None) -> set[str]:
    """The distributions one install brings directly: the base, the extra, the extras it names."""
    names = {canonicalize_name(r.name) for r in requirements()}
    if extra is None:
        return names
    for req in requirements(extra):
        if canonicalize_name(req.name) == "shearband":
            for inner in req.extras:
                names |= resolved(inner)
        else:
            names.add(canonicalize_name(req.name))
    return names


def every_requirement() -> list[Requirement]:
    """Every third-party requirement of the base install and of every extra."""
    reqs = requirements()
    for extra in PYPROJECT["optional-dependencies"]:
        reqs += [r for r in requirements(extra) if canonicalize_name(r.name) != "shearband"]
    return reqs


def lower_bound(req: Requirement) -> str:
    """The version after ``>=`` (every requirement has exactly one lower bound)."""
    bounds = [spec.version for spec in req.specifier if spec.operator == ">="]
    assert len(bounds) == 1, f"{req}: one '>=' lower bound expected"
    return bounds[0]


def pinned() -> dict[str, str]:
    """``.ci/min-constraints.txt`` as {distribution: version}."""
    pins: dict[str, str] = {}
    for line in CONSTRAINTS.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"{CONSTRAINTS.name}: {line!r} is not NAME==VERSION"
        assert canonicalize_name(name) not in pins, f"{CONSTRAINTS.name}: {name} pinned twice"
        pins[canonicalize_name(name)] = version.strip()
    return pins


def module_name(path: Path) -> str:
    """The dotted name of a module file of the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> tuple[set[str], set[str]]:
    """Dotted names ``path`` imports at module level, and those it imports inside functions.

    ``from X import name`` counts as both ``X`` and ``X.name`` (``name`` may be a module);
    relative imports are resolved against the module's package.
    """
    tree = ast.parse(path.read_text(), str(path))
    package = module_name(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    eager: set[str] = set()
    lazy: set[str] = set()

    def names(node: ast.AST) -> set[str]:
        if isinstance(node, ast.Import):
            return {alias.name for alias in node.names}
        if isinstance(node, ast.ImportFrom):
            base = package[: len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            return {module} | {f"{module}.{alias.name}" for alias in node.names}
        return set()

    def visit(node: ast.AST, inside: bool) -> None:
        for child in ast.iter_child_nodes(node):
            (lazy if inside else eager).update(names(child))
            visit(child, inside or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)))

    visit(tree, False)
    return eager, lazy


def third_party(names: set[str]) -> set[str]:
    """The top-level names of the modules in ``names`` that are neither the standard library nor ours."""
    tops = {n.split(".")[0] for n in names}
    return {n for n in tops if n not in sys.stdlib_module_names and n not in ("shearband", "__future__", "")}


#: Modules of the package that need an extra, with that extra: imported only when used.
OPTIONAL_MODULES = {"shearband.solvers.fipy": "fipy", "shearband.solvers.cvode": "cvode"}
#: Package data that is Python run by ParaView's own interpreter (it imports ``paraview``, never installed by pip).
PARAVIEW_SCRIPTS = {"shearband.cli.paraview_state"}
MODULES = {module_name(p): imports(p) for p in sorted(PACKAGE.rglob("*.py")) if module_name(p) not in PARAVIEW_SCRIPTS}


def test_lower_bounds_are_the_pinned_minimum_versions():
    """The constraints CI installs pin every dependency, and only those, at its lower bound."""
    bounds: dict[str, str] = {}
    for req in every_requirement():
        name = canonicalize_name(req.name)
        assert bounds.setdefault(name, lower_bound(req)) == lower_bound(req), f"{name}: two lower bounds"
    assert pinned() == bounds


def test_ci_installs_the_minimum_versions_and_runs_the_suite():
    """.ci/run installs the test extra under the constraints into its own venv and runs pytest there."""
    script = (ROOT / ".ci" / "run").read_text()
    install = re.search(r"(\S+)/bin/pip install[^\n]*-c \.ci/min-constraints\.txt[^\n]*\[test\]", script)
    assert install, ".ci/run does not install the test extra under .ci/min-constraints.txt"
    venv = install.group(1)
    assert venv != ".venv" and f"{venv}/bin/python -m pytest" in script


def test_base_install_brings_what_the_package_imports_at_module_level():
    """Every third-party module imported at import time is a base dependency: the solver needs no extra."""
    assert set(OPTIONAL_MODULES) <= set(MODULES) and len(MODULES) > 20
    eager = set().union(*(third_party(MODULES[m][0]) for m in MODULES if m not in OPTIONAL_MODULES))
    assert {"numpy", "scipy", "meshio"} <= eager, "the import walk is wrong"
    missing = {n for n in eager if DISTRIBUTION.get(n) not in resolved()}
    assert not missing, f"imported at module level but not in the base install: {sorted(missing)}"


def test_optional_modules_are_imported_only_when_used():
    """No module imports the FiPy or CVODE steppers at import time (a rodas4p run needs neither extra)."""
    for name, (eager, _) in MODULES.items():
        assert not eager & set(OPTIONAL_MODULES), f"{name} imports {sorted(eager & set(OPTIONAL_MODULES))}"
    assert any(set(OPTIONAL_MODULES) & lazy for _, lazy in MODULES.values())


def test_every_lazy_import_is_in_an_extra():
    """What the package imports only when used comes with the base install or a named extra (FiPy, Dask)."""
    lazy = set().union(*(third_party(lazy) for _, lazy in MODULES.values()))
    for name, extra in OPTIONAL_MODULES.items():
        needs = {DISTRIBUTION.get(n, n) for n in third_party(MODULES[name][0])} - resolved()
        assert needs and needs <= resolved(extra), f"{name}: {sorted(needs)} not in [{extra}]"
    assert "distributed" in lazy
    unknown = {n for n in lazy if n not in DISTRIBUTION}
    assert not unknown, f"add {sorted(unknown)} to DISTRIBUTION and to an extra"
    extras = set().union(*(resolved(e) for e in PYPROJECT["optional-dependencies"] if e not in COMPOSITE))
    assert {DISTRIBUTION[n] for n in lazy} <= extras


@pytest.mark.parametrize(
    "extra, brings",
    [
        ("fipy", {"fipy"}),
        ("viz", {"matplotlib"}),
        ("render", {"pyvista"}),
        ("data", {"xarray", "matplotlib"}),
        ("dask", {"distributed"}),
        ("cvode", {"scikit-sundae"}),
        ("fit", {"emcee", "arviz"}),
    ],
)
def test_the_heavy_packages_are_extras(extra, brings):
    """FiPy, the plotting stack, Dask and scikit-sundae are not in the base install but in their extra."""
    assert not brings & resolved()
    assert brings <= resolved(extra)


def test_the_figures_need_no_vtk():
    """``[viz]`` is matplotlib alone: pyvista (and the VTK it brings) is ``[render]``'s."""
    assert resolved("viz") - resolved() == {"matplotlib"}
    assert "pyvista" not in resolved("data")


#: Where the package, its scripts and its pages name extras (``pip install 'shearband[NAME]'``, ``".[NAME]"``).
NAMED_IN = [*PACKAGE.rglob("*.py"), *(ROOT / "postprocess").glob("*.py"), ROOT / "README.md"]
NAMED_IN += [*(ROOT / "docs").glob("*.md"), *(ROOT / "postprocess").glob("*.md")]


def test_every_extra_named_in_a_message_or_page_exists():
    named = {
        (path.name, extra)
        for path in NAMED_IN
        for group in re.findall(r"(?:shearband|\.)\[([a-z,]+)\]", path.read_text())
        for extra in group.split(",")
    }
    assert {extra for _, extra in named} >= {"data", "fipy", "test", "viz"}, "the search finds nothing"
    unknown = sorted((where, extra) for where, extra in named if extra not in PYPROJECT["optional-dependencies"])
    assert not unknown


def test_the_extras_the_import_messages_name_bring_the_modules():
    """xarray's message names ``[data]`` (xarray, and matplotlib for ``.plot()``); the renderer's
    names ``[render]`` (pyvista)."""
    from shearband.cli import view
    from shearband.io import labelled

    assert {"xarray", "matplotlib"} <= resolved(labelled.EXTRA)
    assert {"pyvista"} <= resolved(view.RENDER_EXTRA)


def test_all_and_test_bring_every_extra():
    """``[all]`` is every extra; ``[test]`` is ``[all]`` and the test tools."""
    single = [e for e in PYPROJECT["optional-dependencies"] if e not in COMPOSITE]
    union = set().union(*(resolved(e) for e in single))
    assert resolved("all") == union
    assert union | {"pytest", "hypothesis", "ruff", "mypy"} <= resolved("test")


def test_license_and_citation_match_the_package():
    """LICENSE is the MIT text pyproject names; CITATION.cff and CHANGELOG.md carry the package's version."""
    assert PYPROJECT["license"] == "MIT"
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.search(rf"^version: {re.escape(shearband.__version__)}$", citation, re.M)
    assert "doi: 10.1103/PhysRevE.90.032204" in citation
    assert re.search(rf"^## {re.escape(shearband.__version__)}\b", (ROOT / "CHANGELOG.md").read_text(), re.M)


#: The old import paths of 0.1 and the modules now behind them (kept for one release).
OLD_PATHS = {
    "shearband.view": "shearband.cli.view",
    "shearband.keys": "shearband.cli.keys",
    "shearband.console": "shearband.cli.console",
    "shearband.cli_homogeneous": "shearband.cli.homogeneous",
}


@pytest.mark.parametrize("old, new", sorted(OLD_PATHS.items()))
def test_an_old_import_path_warns_and_is_the_new_module(old: str, new: str) -> None:
    import importlib

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=rf"{re.escape(old)} is deprecated .*import {re.escape(new)}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)
    assert getattr(importlib.import_module(old.rpartition(".")[0]), old.rpartition(".")[2]) is module


def test_the_console_script_and_python_m_run_the_command_line() -> None:
    """``shearband = "shearband.cli:main"`` names a function, and ``python -m shearband`` calls it."""
    import importlib

    from shearband.cli import main

    module, _, name = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["shearband"].partition(
        ":"
    )
    assert getattr(importlib.import_module(module), name) is main
    main_module = (PACKAGE / "__main__.py").read_text()
    assert "from .cli import main" in main_module and "sys.exit(main())" in main_module


def test_the_paraview_state_ships_with_the_package_and_imports_paraview_only_inside() -> None:
    """The state's code is package data of shearband.cli (read through importlib.resources, as from
    a wheel); it imports ``paraview`` only inside its functions, so the package's own Python can
    import it without ParaView."""
    from importlib import resources

    import shearband.cli.paraview_state as state
    from shearband.cli import view

    (name,) = PARAVIEW_SCRIPTS
    eager, lazy = imports(PACKAGE / "cli" / "paraview_state.py")
    assert name == state.__name__ and "paraview" not in third_party(eager) and "paraview" in third_party(lazy)
    assert resources.files("shearband.cli").joinpath(view.STATE).is_file()


def test_the_packages_installed_are_the_tree_s_and_the_case_files() -> None:
    """pyproject.toml lists every package of shearband/ (a new one missing from the list would be
    left out of the wheel) and installs cases/ as shearband.cases, every file of it."""
    tree = {module_name(p.parent) if p.parent != PACKAGE else "shearband" for p in PACKAGE.rglob("__init__.py")}
    assert set(SETUPTOOLS["packages"]) == tree | {"shearband.cases"}
    assert SETUPTOOLS["package-dir"] == {"shearband.cases": "cases"}
    cases = ROOT / "cases"
    globs = SETUPTOOLS["package-data"]["shearband.cases"]
    data = {p for pattern in globs for p in cases.glob(pattern)}
    every = {p for p in cases.rglob("*") if p.is_file() and "__pycache__" not in p.parts and p.name != "__init__.py"}
    assert every and data == every


def test_the_installed_case_files_are_the_repository_s() -> None:
    """Imported as installed (editable here), shearband.cases is the directory cases/."""
    from importlib import resources

    assert Path(str(resources.files("shearband.cases"))).resolve() == (ROOT / "cases").resolve()


@pytest.mark.slow
def test_the_wheel_holds_the_case_files(tmp_path: Path) -> None:
    """``pip wheel .`` (an isolated build, as from PyPI) puts every case file under shearband/cases/."""
    import subprocess
    import zipfile

    done = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    (wheel,) = tmp_path.glob("shearband-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    cases = ROOT / "cases"
    files = {f"shearband/cases/{p.relative_to(cases).as_posix()}" for p in cases.rglob("*.toml")}
    files |= {f"shearband/cases/{p.relative_to(cases).as_posix()}" for p in cases.rglob("*.csv")}
    assert len(files) > 10 and files <= names
    assert "shearband/cases/__init__.py" in names and "shearband/py.typed" in names


# --- a failing optional import -----------------------------------------------------------------


def failing_import(monkeypatch, module: str, error: ImportError) -> None:
    """``import module`` raises ``error`` (as a module that is installed but cannot load would)."""
    import builtins

    real_import = builtins.__import__

    def fail(name, *args, **kwargs):
        if name == module or name.startswith(f"{module}."):
            raise error
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, module, raising=False)
    monkeypatch.setattr(builtins, "__import__", fail)


def test_an_import_failure_says_not_installed_only_when_the_module_is_missing() -> None:
    from shearband.errors import import_failure

    missing = ModuleNotFoundError("No module named 'pyvista'", name="pyvista")
    assert import_failure("pyvista", "render", missing) == "pyvista is not installed (pip install 'shearband[render]')"
    inner = ModuleNotFoundError("No module named 'vtkmodules'", name="vtkmodules")
    line = import_failure("pyvista", "render", inner)
    assert line.startswith("pyvista cannot be imported (ModuleNotFoundError: No module named 'vtkmodules'")
    broken = import_failure("xarray", "data", ImportError("libfoo.so: cannot open\nshared object"))
    assert "\n" not in broken and "libfoo.so: cannot open shared object" in broken and "shearband[data]" in broken


def test_xarray_failing_to_import_is_named_with_its_own_error(monkeypatch) -> None:
    from shearband.io import labelled

    failing_import(monkeypatch, "xarray", ImportError("libX11 missing"))
    with pytest.raises(ImportError) as caught:
        labelled.xarray_module()
    text = str(caught.value)
    assert "libX11 missing" in text and "not installed" not in text and "pip install 'shearband[data]'" in text


def test_pyvista_failing_to_import_is_named_with_its_own_error(monkeypatch, tmp_path: Path, capsys) -> None:
    """``shearband view --screenshot`` without ParaView and with a pyvista whose VTK cannot load:
    one line that carries VTK's error and the ``[render]`` extra, and no image."""
    from shearband.case.validation import case_from_dict
    from shearband.cli import main, view
    from shearband.run.directory import run_case

    case = {
        "layer": {"width": 10.0, "cells": 10},
        "loading": {"q": 1e-3, "strain": 0.002},
        "initial": {"chi": 0.1, "perturbation": 0.1, "center": 5.0, "width": 2.0},
        "output": {"every": 0.001},
    }
    assert run_case(case_from_dict(case), tmp_path / "run").status == "finished"
    monkeypatch.setattr(view.shutil, "which", lambda name: None)
    failing_import(monkeypatch, "pyvista", ImportError("libX11 missing"))
    assert main(["view", str(tmp_path / "run"), "--screenshot", str(tmp_path / "x.png")]) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()[-1:]
    assert line.startswith("shearband: error: --screenshot: cannot render: ")
    assert "pyvista cannot be imported (ImportError: libX11 missing" in line and "shearband[render]" in line
    assert not (tmp_path / "x.png").exists()
