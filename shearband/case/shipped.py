"""The case files shipped with the package: the repository's ``cases/``, installed as ``shearband.cases``.

:func:`shipped_cases` lists the case files (``cases/*.toml``) and the sweep
files (``cases/sweeps/*.toml``), each with its one-line description, the
first comment line of the file.  :func:`find_case` turns a command's CASE
argument into a file: an existing path as given, else the shipped file of
that name (``sand_localizing`` or ``sand_localizing.toml``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import InputError

#: The package the case files are installed as (pyproject.toml maps it onto ``cases/``).
PACKAGE = "shearband.cases"
#: Each kind of shipped file and the folder of the package that holds it.
FOLDERS = {"case": "", "sweep": "sweeps"}
SUFFIX = ".toml"


@dataclass(frozen=True)
class ShippedCase:
    """One shipped file: its ``name`` (the file's stem), its kind, its path and description."""

    name: str
    kind: str
    path: Path
    description: str


def directory() -> Path:
    """The directory of the shipped case files (the repository's ``cases/`` in an editable install)."""
    return Path(str(resources.files(PACKAGE)))


def description(path: Path) -> str:
    """The first comment line of ``path`` without its ``#`` ("" if the file opens without one)."""
    for line in path.read_text(encoding="utf-8").splitlines():
        text = line.strip()
        if text:
            return text.lstrip("#").strip() if text.startswith("#") else ""
    return ""


def shipped_cases(kinds: Sequence[str] = tuple(FOLDERS)) -> list[ShippedCase]:
    """The shipped files of ``kinds``, by kind (in the order given), then by name."""
    found = []
    for kind in kinds:
        folder = directory() / FOLDERS[kind]
        for path in sorted(folder.glob(f"*{SUFFIX}")):
            found.append(ShippedCase(path.stem, kind, path, description(path)))
    return found


def find_case(text: str, kinds: Sequence[str] = tuple(FOLDERS)) -> str:
    """``text`` if it names an existing path, else the path of the shipped file of ``kinds`` it names.

    A name is a file's stem, with or without ``.toml``; a path with a folder in it that does not
    exist is returned as given (reading it then says there is no such file).  ``InputError``
    (naming ``text`` and pointing to ``shearband cases``) for a name that is no shipped file.
    """
    if not text or Path(text).exists() or Path(text).name != text:
        return text
    name = text.removesuffix(SUFFIX)
    for case in shipped_cases(kinds):
        if case.name == name:
            return str(case.path)
    what = " or ".join(f"{kind} file" for kind in kinds)
    raise InputError(f"no such file, and no shipped {what} of that name (shearband cases lists them)", source=text)
