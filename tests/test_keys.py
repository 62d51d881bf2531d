"""``shearband keys`` and ``shearband schema``: every case key from the schema, with its units and
meaning; docs/keys.md is the listing; the JSON Schema takes every shipped case and refuses bad ones."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from run_helpers import cli

from shearband.case.schema import SCHEMA
from shearband.cli import keys, main
from shearband.io import units

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs" / "keys.md"
#: Every case and sweep file shipped (fit files, which name a base case, are not case files).
CASES = sorted(p for p in (ROOT / "cases").rglob("*.toml") if "model" not in tomllib.loads(p.read_text()))


def test_every_schema_key_is_listed_once_with_its_units_default_range_and_meaning() -> None:
    listed = [row[0] for row in keys.rows()]
    assert listed == [f"{s}.{k}" for s, fields in SCHEMA.items() for k in fields]
    table = {row[0]: dict(zip(keys.COLUMNS, row, strict=True)) for row in keys.rows()}
    assert table["layer.cells"]["type"] == "integer" and table["layer.cells"]["accepted"] == ">= 3, <= 1e+06"
    assert table["layer.cells"]["default"] == str(SCHEMA["layer"]["cells"].default)
    assert table["loading.strain"]["default"] == "required"
    assert table["material.xi0"]["default"] == "preset: sand 1.2, glass 0"
    assert table["numerics.backend"]["accepted"] == '"native" | "fipy"'
    assert table["loading.q"]["units"] == units.RATE and table["layer.width"]["units"] == units.LENGTH
    assert table["experiment.pressure"]["units"] == "Pa" and table["numerics.backend"]["units"] == "-"
    assert all(row["meaning"] for row in table.values()), "every key says what it means"


def test_the_units_agree_with_the_written_quantities_table() -> None:
    """Where :mod:`shearband.io.units` lists a swept key, its unit is the schema's."""
    for dotted, quantity in units.CASE_KEYS.items():
        section, key = dotted.split(".")
        assert SCHEMA[section][key].units == quantity.units, dotted


def test_the_command_prints_the_listing() -> None:
    result = cli("keys")
    assert result.returncode == 0 and result.stderr == ""
    assert result.stdout == keys.text()
    assert result.stdout.splitlines()[0].split() == list(keys.COLUMNS)
    assert len(result.stdout.splitlines()) == 1 + sum(len(f) for f in SCHEMA.values())


def test_docs_keys_md_is_the_command_s_output(capsys) -> None:
    """Regenerate with ``shearband keys --markdown > docs/keys.md``."""
    assert main(["keys", "--markdown"]) == 0
    assert DOCS.read_text() == capsys.readouterr().out


@pytest.fixture(scope="module")
def validator():
    jsonschema = pytest.importorskip("jsonschema")
    schema = keys.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def test_the_command_prints_the_json_schema(capsys) -> None:
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == keys.json_schema()


@pytest.mark.parametrize("path", CASES, ids=[str(p.relative_to(ROOT / "cases")) for p in CASES])
def test_every_shipped_case_and_sweep_file_is_valid(validator, path: Path) -> None:
    errors = [e.message for e in validator.iter_errors(tomllib.loads(path.read_text()))]
    assert not errors


BAD = {
    "unknown key": "[layer]\ncels = 400\n[loading]\nstrain = 1.0\n",
    "unknown section": "[layers]\ncells = 400\n[loading]\nstrain = 1.0\n",
    "wrong type": '[layer]\ncells = "many"\n[loading]\nstrain = 1.0\n',
    "out of range": "[layer]\ncells = 2\n[loading]\nstrain = 1.0\n",
    "bad choice": '[numerics]\nbackend = "fortran"\n[loading]\nstrain = 1.0\n',
    "missing required": "[loading]\nq = 1e-3\n",
    "schedule entry without strain": "[loading]\nstrain = 1.0\nschedule = [{ q = 1e-2 }]\n",
    "table I out of range": "[material]\ns0 = 100.0\n[loading]\nstrain = 1.0\n",
    "bad sweep axis": '[loading]\nstrain = 1.0\n[sweep]\n"loading.q" = { geom = [1e-3, 1e-2, 3] }\n',
    "sweep of an unknown key": '[loading]\nstrain = 1.0\n[sweep]\n"loading.qq" = [1e-3, 1e-2]\n',
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_a_bad_case_fails_the_schema_as_it_fails_check(validator, name: str, tmp_path: Path, capsys) -> None:
    data = tomllib.loads(BAD[name])
    assert list(validator.iter_errors(data)), name
    case = tmp_path / "bad.toml"
    case.write_text(BAD[name])
    assert main(["check", str(case)]) == 2


def test_a_sweep_file_with_nested_keys_and_ranges_is_valid(validator) -> None:
    data = tomllib.loads(
        "[loading]\nstrain = 1.0\n[sweep]\nloading.q = { log = [1e-4, 1e-2, 3] }\n"
        '"tapping.preset" = ["off", "on"]\n[sweep.extract]\nstrains = [0.5]\n'
    )
    assert not list(validator.iter_errors(data))
