"""The benchmarks' harness and report on small inputs: nothing here times anything.

The docs' measurement tables are generated from ``benchmarks/results/*.json``
by ``benchmarks/report.py``: the docs must be what the results files present
give, and a malformed results file must stop the report with one line.
"""

from __future__ import annotations

import configparser
import copy
import importlib.util
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

import shearband

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"


def load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def harness():
    return load("harness", BENCHMARKS / "harness.py")


@pytest.fixture(scope="module")
def report(harness):
    return load("report", BENCHMARKS / "report.py")


def a_result(harness, **measurements) -> dict:
    data = {
        "schema": harness.SCHEMA,
        "date": "2030-01-02T03:04:05+00:00",
        "command": "python -m pytest benchmarks",
        "commit": {"id": "0123456789abcdef", "dirty": False},
        "machine": {"name": "cpu-2c", "cpu": "a CPU", "cores": 2, "platform": "linux"},
        "load": {"before": [0.5, 0.4, 0.3], "after": [0.6, 0.5, 0.4]},
        "versions": {"python": "3.11"},
        "size": "default",
        "measurements": measurements,
    }
    judged = harness.verdicts(measurements)
    data["verdicts"] = {g: {"met": v.met, "line": v.line, "ratios": v.ratios} for g, v in judged.items()}
    return data


def test_the_docs_are_up_to_date_with_the_results_files(report, capsys):
    """docs/performance.md and docs/studies.md hold what report.py makes of benchmarks/results/."""
    assert report.main(["--check"]) == 0, capsys.readouterr().err
    text = (ROOT / "docs" / "performance.md").read_text()
    assert "<!-- benchmarks: verdicts -->" in text and "benchmarks/results/" in text


def test_a_stale_block_is_found_and_rewritten(report, harness, tmp_path, capsys):
    doc = tmp_path / "doc.md"
    doc.write_text("prose\n<!-- benchmarks: fixed_cost -->\nold numbers\n<!-- /benchmarks: fixed_cost -->\nmore\n")
    results = tmp_path / "results"
    results.mkdir()
    records = {
        "python -c import numpy, scipy.integrate": {"wall": 1.0},
        "shearband run x": {"wall": 2.0, "fixed_wall": 1.2},
    }
    (results / "cpu-2c-2030-01-02.json").write_text(json.dumps(a_result(harness, fixed_cost=records)))
    assert report.main(["--results", str(results), "--check", str(doc)]) == 1
    assert "not up to date" in capsys.readouterr().err
    assert report.main(["--results", str(results), str(doc)]) == 0
    text = doc.read_text()
    assert text.startswith("prose\n") and text.endswith("more\n") and "old numbers" not in text
    assert "cpu-2c-2030-01-02.json" in text and "1.2 s" in text and "load 0.50 0.40 0.30 before" in text
    assert report.main(["--results", str(results), "--check", str(doc)]) == 0


@pytest.mark.parametrize(
    "change, key",
    [
        (lambda d: d.pop("machine"), "machine"),
        (lambda d: d.__setitem__("schema", 99), "schema"),
        (lambda d: d["load"].__setitem__("before", [1.0]), "load.before"),
        (lambda d: d["machine"].pop("cpu"), "machine.cpu"),
        (lambda d: d["verdicts"].__setitem__("peers", {"line": 3}), "verdicts.peers"),
        (lambda d: d["measurements"].__setitem__("kernel", [1, 2]), "measurements.kernel"),
    ],
)
def test_a_malformed_result_stops_the_report_naming_file_and_key(report, harness, tmp_path, capsys, change, key):
    data = a_result(harness, theory_table={"table": {"wall": 1e-4, "per_rate": 5e-6, "build": 0.1}})
    change(data)
    (tmp_path / "bad.json").write_text(json.dumps(data))
    doc = tmp_path / "doc.md"
    doc.write_text("<!-- benchmarks: verdicts -->\n<!-- /benchmarks: verdicts -->\n")
    assert report.main(["--results", str(tmp_path), "--check", str(doc)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.json" in err and key in err
    with pytest.raises(harness.MalformedResult, match=key.replace(".", r"\.")):
        harness.validate(data, "bad.json")


def test_not_json_and_unknown_blocks_are_refused(report, tmp_path, capsys):
    (tmp_path / "broken.json").write_text("{")
    assert report.main(["--results", str(tmp_path), "--check", str(ROOT / "docs" / "performance.md")]) == 2
    assert "broken.json" in capsys.readouterr().err
    (tmp_path / "broken.json").unlink()
    doc = tmp_path / "doc.md"
    doc.write_text("<!-- benchmarks: nonsense -->\n<!-- /benchmarks: nonsense -->\n")
    assert report.main(["--results", str(tmp_path), "--check", str(doc)]) == 2
    assert "nonsense" in capsys.readouterr().err


def test_results_files_round_trip_and_never_overwrite(harness, tmp_path):
    data = harness.results(
        ["python", "-m", "pytest"], "default", {"scaling": {"N=200": {"wall": 1.0}}}, [1, 2, 3], [1, 2, 3]
    )
    assert data["machine"]["cores"] >= 1 and data["commit"]["id"] and "numpy" in data["versions"]
    first = harness.write_results(data, tmp_path)
    second = harness.write_results(data, tmp_path)
    assert first.name == f"{data['machine']['name']}-{data['date'][:10]}.json" and second != first
    assert harness.read_results(first) == json.loads(first.read_text())


def test_verdicts_are_ratios_and_say_when_a_goal_is_not_met(harness):
    fixed = {
        "python -c import numpy, scipy.integrate": {"wall": 1.0},
        "shearband run scene": {"wall": 3.0, "fixed_wall": 1.2},
        "shearband run case": {"wall": 3.0, "fixed_wall": 1.4},
    }
    verdict = harness.fixed_cost(fixed)
    assert verdict.met is False and "NOT MET" in verdict.line and verdict.ratios["case"] == pytest.approx(1.4)
    fixed["shearband run case"]["fixed_wall"] = 1.25
    assert harness.fixed_cost(fixed).met is True
    peers = {
        "N=200,strain=1 default": {"wall": 0.2, "cpu": 0.4},
        "N=200,strain=1 scipy_mol": {"wall": 5.0, "cpu": 5.0},
        "N=200,strain=1 cvode sparse": {"wall": 0.5, "cpu": 0.6},
    }
    assert harness.against_scipy(peers).met is True  # 25x
    cvode = harness.against_cvode(peers)
    assert cvode.met is False and cvode.ratios["N=200,strain=1 CPU"] == pytest.approx(0.4 / 0.6)
    peers["N=200,strain=1 cvode bordered"] = {"wall": 0.3, "cpu": 0.9}  # the faster peer is the one
    assert harness.against_cvode(peers).ratios["N=200,strain=1 wall"] == pytest.approx(0.2 / 0.3)
    share = harness.kernel_share(
        {"N=200,strain=2": {"wall": 2.9, "kernel_wall": 1.0}, "N=3200,strain=1": {"wall": 1.6, "kernel_wall": 1.0}}
    )
    assert share.met is False and "goal <= 1.5" in share.line
    first = harness.first_run(
        {"run": {"cold_wall": 9.0, "warm_wall": 5.0, "cold_says_so": True, "warm_says_so": False}}
    )
    assert first.met is False and "cold - warm = 4.00 s" in first.line
    assert harness.rheometer({}).met is None and "not measured" in harness.rheometer({}).line
    assert set(harness.verdicts({"peers": peers})) == {"peers", "peers_cvode"}


def test_benchmarks_stay_out_of_the_test_suite():
    """The suite collects tests/ only; the benchmarks have their own configuration, without xdist."""
    pytest_options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert pytest_options["testpaths"] == ["tests"]
    ini = configparser.ConfigParser()
    ini.read(BENCHMARKS / "pytest.ini")
    assert ini["pytest"]["python_files"] == "bench_*.py" and "no:xdist" in ini["pytest"]["addopts"]
    modules = sorted(BENCHMARKS.glob("bench_*.py"))
    assert len(modules) >= 7 and not list(BENCHMARKS.glob("test_*.py"))


def test_every_verdict_has_a_table(report, harness):
    assert set(harness.GOALS) - {"peers_cvode", "first_run"} <= set(report.TABLES)


@pytest.mark.parametrize("sets", [[], ["layer.overburden=0.5", 'material.preset="glass"']])
def test_the_scipy_peer_solves_the_same_equations(sets):
    """scipy_mol's rate is the layer's rate, chi rows and stress row, overburden too."""
    scipy_mol = load("scipy_mol", BENCHMARKS / "peers" / "scipy_mol.py")
    from shearband.run.simulation import Simulation

    case = shearband.load_case(ROOT / "cases" / "benchmark_scene.toml", ["layer.cells=40", *sets])
    layer = scipy_mol.Layer(case)
    sim = Simulation(case)
    u = np.append(0.08 + 0.12 * np.exp(-((layer.y - 25.0) ** 2) / 8.0), 0.46)
    ours = sim.model.rate(u, 0.0) / sim.model.mass
    assert np.allclose(layer.rate(0.0, u), ours, rtol=1e-12, atol=1e-300)
    assert np.array_equal(layer.u0, sim.initial_u())


def test_a_copy_of_the_results_reads_the_same(harness):
    """The results files present are valid (the report would refuse them otherwise)."""
    for path in sorted((BENCHMARKS / "results").glob("*.json")):
        data = harness.read_results(path)
        assert data == harness.validate(copy.deepcopy(data), path)


@pytest.mark.slow
def test_a_benchmark_session_writes_a_valid_results_file(harness, tmp_path):
    """One short benchmark file run by the harness: verdict lines printed, a results file the report reads."""
    import subprocess

    pytest.importorskip("pytest_benchmark")
    cmd = [sys.executable, "-m", "pytest", str(BENCHMARKS / "bench_theory.py"), "--results", str(tmp_path)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "theory table: 2 measurement(s)" in done.stdout
    [path] = list(tmp_path.glob("*.json"))
    data = harness.read_results(path)
    assert set(data["measurements"]["theory_table"]) == {"root search", "table"}
    assert data["command"].startswith("python -m pytest") and data["load"]["before"]
