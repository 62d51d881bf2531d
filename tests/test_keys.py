"""``shearband keys``: every case key from the schema, and docs/keys.md is its output."""

from __future__ import annotations

from pathlib import Path

from run_helpers import cli

from shearband.case.schema import SCHEMA
from shearband.cli import keys

DOCS = Path(__file__).resolve().parent.parent / "docs" / "keys.md"


def test_every_schema_key_is_listed_once_with_its_default_and_range() -> None:
    listed = [row[0] for row in keys.rows()]
    assert listed == [f"{s}.{k}" for s, fields in SCHEMA.items() for k in fields]
    table = {row[0]: row for row in keys.rows()}
    assert table["layer.cells"][1:] == ("integer", str(SCHEMA["layer"]["cells"].default), ">= 3, <= 1e+06")
    assert table["loading.strain"][2] == "required"
    assert table["material.xi0"][2] == "preset: sand 1.2, glass 0"
    assert table["numerics.backend"][3] == '"native" | "fipy"'


def test_the_command_prints_the_listing() -> None:
    result = cli("keys")
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout == keys.text()
    assert result.stdout.splitlines()[0].split() == list(keys.COLUMNS)
    assert len(result.stdout.splitlines()) == 1 + sum(len(f) for f in SCHEMA.values())


def test_docs_keys_md_is_the_command_s_output() -> None:
    """Regenerate with ``shearband keys --markdown > docs/keys.md``."""
    result = cli("keys", "--markdown")
    assert result.returncode == 0
    assert DOCS.read_text() == result.stdout
