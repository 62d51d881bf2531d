"""Sweep point directory names: safe characters, distinct, deterministic, sorted as the points;
``pNNN`` when long; ``points.json`` as the one map from a name to its point, kept on resume and
refused in one line when corrupt."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from sweep_helpers import BASE, point_dir, table, write

from shearband.cli import main
from shearband.io.layout import (
    POINT_NAME_MAX,
    SUMMARY,
    SWEEP_MANIFEST,
    SWEEP_POINTS,
    CorruptFile,
    point_names,
    read_sweep_points,
)

SAFE = re.compile(r"^[A-Za-z0-9_.-]+$")

#: Swept values of every kind a sweep file can give, some of them hostile to shells and file systems.
AWKWARD = {
    "loading.q": [1e-4, 1e-3, 0.0010000000000000002, 0.023544, 1.0, 20.0, 1e5, -3e-7, 0.0],
    "tapping.preset": ["off", "on", "a/b", "a b", "x=1,y=2", "é", "..", "$(rm -rf)", "end."],
    "layer.cells": [40, 100, 12800, 7, 8, 9, 10, 11, 12],
    "layer.resolve": [True, False, True, False, True, False, True, False, True],
}


def _points(n: int) -> list[dict[str, object]]:
    keys = list(AWKWARD)
    return [{k: AWKWARD[k][i % len(AWKWARD[k])] for k in keys} for i in range(n)]


@pytest.mark.parametrize("count", [1, 9, 1001])
def test_names_are_safe_distinct_deterministic_and_sorted_as_the_points(count: int) -> None:
    values = _points(count)
    names = point_names(list(AWKWARD), values)
    assert len(names) == count
    assert all(SAFE.match(n) for n in names), [n for n in names if not SAFE.match(n)]
    assert all(not n.startswith((".", "-")) and not n.endswith(".") for n in names)
    assert len(set(names)) == count
    assert sorted(names) == names  # the index, zero-padded to one width, leads
    assert point_names(list(AWKWARD), [dict(v) for v in values]) == names
    assert names[0].startswith("p0000" if count > 1000 else "p000")


def test_names_spell_the_swept_values() -> None:
    names = point_names(
        ["loading.q", "tapping.preset"],
        [
            {"loading.q": 1e-3, "tapping.preset": "off"},
            {"loading.q": 0.023544, "tapping.preset": "on"},
            {"loading.q": 1e5, "tapping.preset": "off"},
        ],
    )
    assert names == ["p000_q-1e-3_tapping-off", "p001_q-0.023544_tapping-on", "p002_q-1e5_tapping-off"]
    # two keys with the same last part keep their dotted names
    assert point_names(["initial.width", "layer.width"], [{"initial.width": 2, "layer.width": 50}]) == [
        "p000_initial.width-2_layer.width-50"
    ]


def test_long_names_fall_back_to_the_index_alone() -> None:
    keys = [f"section.key_{k}" for k in range(8)]
    values = [{k: 0.1234567891 + i for k in keys} for i in range(3)]
    assert len("_".join(keys)) > POINT_NAME_MAX
    assert point_names(keys, values) == ["p000", "p001", "p002"]
    # one long name is enough: every point of the sweep is pNNN, so that they still sort alike
    mixed = [{"tapping.preset": "off"}, {"tapping.preset": "x" * (POINT_NAME_MAX + 1)}]
    assert point_names(["tapping.preset"], mixed) == ["p000", "p001"]


# ------------------------------------------------------------------- a sweep directory


SWEEP = BASE + '[sweep]\n"loading.q" = [1e-4, 1e-3]\n"tapping.preset" = ["off"]\n'


def _sweep(tmp_path: Path, text: str = SWEEP) -> tuple[Path, Path]:
    path, out = write(tmp_path, text), tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    return path, out


def test_points_json_maps_each_safe_name_to_its_point(tmp_path: Path) -> None:
    _, out = _sweep(tmp_path)
    data = json.loads((out / SWEEP_POINTS).read_text())
    assert [p["directory"] for p in data["points"]] == ["p000_q-1e-4_tapping-off", "p001_q-1e-3_tapping-off"]
    assert data["points"][1]["label"] == "loading.q=0.001,tapping.preset=off"
    assert data["points"][1]["values"] == {"loading.q": 1e-3, "tapping.preset": "off"}
    assert data["points"][1]["overrides"] == ["loading.q=0.001", "tapping.preset=off"]
    dirs = sorted(p.name for p in out.iterdir() if p.is_dir())
    assert dirs == [p["directory"] for p in data["points"]]
    assert [r["directory"] for r in table(out)] == dirs
    assert all(SAFE.match(d) for d in dirs)


def test_resume_keeps_the_names_points_json_gives(tmp_path: Path, capsys) -> None:
    """A sweep whose points.json names other directories (as a sweep written before the safe
    names did) is resumed in those directories: nothing rerun, nothing new created; a point
    added to the sweep gets a fresh name."""
    path, out = _sweep(tmp_path)
    data = json.loads((out / SWEEP_POINTS).read_text())
    old = ["loading.q=0.0001,tapping.preset=off", "my point"]
    for point, name in zip(data["points"], old):
        (out / point["directory"]).rename(out / name)
        point["directory"] = name
    (out / SWEEP_POINTS).write_text(json.dumps(data))
    manifest = json.loads((out / SWEEP_MANIFEST).read_text())
    manifest["points"] = old
    (out / SWEEP_MANIFEST).write_text(json.dumps(manifest))
    before = {name: (out / name / SUMMARY).read_bytes() for name in old}

    grown = write(tmp_path, SWEEP.replace("[1e-4, 1e-3]", "[1e-4, 1e-3, 1e-2]"), "grown.toml")
    assert main(["sweep", str(path), "--out", str(out), "--resume", "--quiet"]) == 0
    assert {name: (out / name / SUMMARY).read_bytes() for name in old} == before
    assert main(["sweep", str(grown), "--out", str(out), "--resume", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert {name: (out / name / SUMMARY).read_bytes() for name in old} == before
    listed = read_sweep_points(out)
    assert listed is not None
    assert [p.directory for p in listed.points] == [*old, "p002_q-0.01_tapping-off"]
    assert sorted(p.name for p in out.iterdir() if p.is_dir()) == sorted(p.directory for p in listed.points)
    assert point_dir(out, "loading.q=0.01,tapping.preset=off").name == "p002_q-0.01_tapping-off"
    assert [r["directory"] for r in table(out)] == [*old, "p002_q-0.01_tapping-off"]
    assert [r["status"] for r in table(out)] == ["finished"] * 3


@pytest.mark.parametrize(
    "text, what",
    [
        ("{not json", "corrupt"),
        ('{"points": 3}', "no list of points"),
        ('{"points": [{"directory": "../elsewhere", "label": "a", "values": {}}]}', "plain directory name"),
        ('{"points": [{"directory": ".hidden", "label": "a", "values": {}}]}', "plain directory name"),
        ('{"points": [{"directory": "d", "label": "a"}, {"directory": "d", "label": "b"}]}', "two points"),
        ('{"points": [{"directory": "d", "label": "a"}, {"directory": "e", "label": "a"}]}', "twice"),
        ('{"points": [{"directory": "d", "label": "a", "index": "x"}]}', "index"),
        ('{"points": [], "extract_strains": ["x"]}', "extract_strains"),
        ('{"points": [], "keys": 3}', "keys"),
    ],
)
def test_a_corrupt_points_json_is_refused_in_one_line(tmp_path: Path, text: str, what: str, capsys) -> None:
    path, out = _sweep(tmp_path)
    (out / SWEEP_POINTS).write_text(text)
    with pytest.raises(CorruptFile, match=re.escape(what)):
        read_sweep_points(out)
    left = out / "p001_q-1e-3_tapping-off" / SUMMARY
    left.unlink()  # a point left to do
    entries = sorted(p.name for p in out.iterdir())
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and SWEEP_POINTS in err and "Traceback" not in err
    assert str(out) in err and "--force" in err
    assert sorted(p.name for p in out.iterdir()) == entries and not left.exists()
    assert (out / SWEEP_POINTS).read_text() == text


def test_resume_without_points_json_is_refused_where_the_manifest_lists_points(tmp_path: Path, capsys) -> None:
    path, out = _sweep(tmp_path)
    (out / SWEEP_POINTS).unlink()
    capsys.readouterr()
    assert main(["sweep", str(path), "--out", str(out), "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and SWEEP_POINTS in err
