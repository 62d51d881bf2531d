"""What the benchmarks share: the scene, timing, the machine, the goals' verdicts and the results file.

Imports no benchmark plugin, so that ``report.py`` and the tests use it
without pytest-benchmark.  A *record* is what one benchmark measured,
``records[goal][key] = {...numbers...}``; a goal's verdict is computed
from its records alone, as ratios of quantities measured in the same run.
"""

from __future__ import annotations

import json
import os
import platform
import re
import resource
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "cases" / "benchmark_scene.toml"
RESULTS = ROOT / "benchmarks" / "results"
#: version of the results file's layout; report.py refuses others
SCHEMA = 1
#: W accuracies at which methods are compared (relative error of the participation width)
TARGETS = (1e-2, 3e-3)
#: time-converged W of the benchmark scene at N = 3200 (rodas4p at rtol 1e-9), by strain
CONVERGED_W_3200 = {0.5: 12.849, 1.0: 25.59}


# -- the scene -------------------------------------------------------------------------------------


def scene_sets(cells: int, strain: float, numerics: dict[str, Any] | None = None, every: float | None = None):
    """The ``--set`` strings that make the benchmark scene one benchmark's run."""
    sets = [f"layer.cells={cells}", f"loading.strain={strain!r}"]
    if every is not None:
        sets.append(f"output.every={every!r}")
    return sets + [f"numerics.{k}={json.dumps(v)}" for k, v in (numerics or {}).items()]


def participation_width(q: np.ndarray, dy: float) -> float:
    """``W = (sum |q| dy)^2 / sum q^2 dy`` (docs/model.md, "Band observables")."""
    a = np.abs(q) / max(float(np.max(np.abs(q))), 1e-300)
    return float((a.sum() * dy) ** 2 / max(float((a**2).sum()) * dy, 1e-300))


def w_error(strains: list[float], widths: list[float], reference: dict[float, float]) -> float:
    """Largest relative error of W at the reference's strains (NaN if none is shared)."""
    got = {round(e, 4): w for e, w in zip(strains, widths)}
    errors = [abs(got[round(e, 4)] / w - 1.0) for e, w in reference.items() if round(e, 4) in got]
    return max(errors) if errors else float("nan")


# -- timing ----------------------------------------------------------------------------------------


def timed(fn: Callable[[], Any]) -> tuple[Any, float, float]:
    """``fn()``, its wall time and this process's CPU time (all threads)."""
    cpu, wall = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def child(cmd: list[str], env: dict[str, str] | None = None, cwd: Path = ROOT) -> tuple[float, float, str]:
    """Run ``cmd``: its wall time, its CPU time (children's rusage) and its stderr; fails on a non-zero exit."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {done.returncode}: {done.stderr.strip()[-500:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), done.stderr


# -- the machine -----------------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    cores = os.cpu_count() or 1
    name = re.sub(r"[^a-z0-9]+", "-", cpu_model().lower()).strip("-")
    return {"name": f"{name}-{cores}c", "cpu": cpu_model(), "cores": cores, "platform": platform.platform()}


def load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for name in ("shearband", "numpy", "scipy", "numba", "llvmlite", "scikit-sundae", "netCDF4", "pytest-benchmark"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return out


def commit() -> dict[str, Any]:
    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
        return done.stdout.strip() if done.returncode == 0 else ""

    return {"id": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--untracked-files=no"))}


# -- goals and verdicts ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    met: bool | None  # None: not measured (a benchmark of the goal was not run)
    line: str
    ratios: dict[str, float]


def _ratio_line(name: str, ratios: dict[str, float], bound: float, at_most: bool) -> Verdict:
    if not ratios:
        return Verdict(None, f"{name}: not measured", {})
    ok = all((r <= bound) if at_most else (r >= bound) for r in ratios.values())
    sign = "<=" if at_most else ">="
    parts = ", ".join(f"{k} {v:.2f}" for k, v in ratios.items())
    return Verdict(ok, f"{name}: {'MET' if ok else 'NOT MET'} (goal {sign} {bound:g}): {parts}", ratios)


def first_run(records: dict[str, Any]) -> Verdict:
    """Goal 1: a run on an empty kernel cache costs at most 3 s more than on a warm one, and says so."""
    r = records.get("run")
    if not r:
        return Verdict(None, "first run: not measured", {})
    extra = r["cold_wall"] - r["warm_wall"]
    ok = extra <= 3.0 and r["cold_says_so"] and not r["warm_says_so"]
    said = "says so on stderr" if r["cold_says_so"] else "does not say so on stderr"
    return Verdict(
        ok,
        f"first run: {'MET' if ok else 'NOT MET'} (goal <= 3 s more than warm, and a line on stderr): "
        f"cold - warm = {extra:.2f} s (cold / warm {r['cold_wall'] / r['warm_wall']:.2f}); the cold run {said}",
        {"cold/warm": r["cold_wall"] / r["warm_wall"], "cold-warm (s)": extra},
    )


def fixed_cost(records: dict[str, Any]) -> Verdict:
    """Goal 2: a run's whole process minus its run loop at most 1.3x ``python -c "import numpy, scipy.integrate"``."""
    base = records.get("python -c import numpy, scipy.integrate")
    runs = {k: v for k, v in records.items() if k.startswith("shearband run")}
    if not base or not runs:
        return Verdict(None, "fixed cost: not measured", {})
    ratios = {k.removeprefix("shearband run "): v["fixed_wall"] / base["wall"] for k, v in runs.items()}
    return _ratio_line("fixed cost (run minus its loop / import numpy, scipy.integrate)", ratios, 1.3, True)


def _cheapest(records: dict[str, Any], scene: str, method: str) -> dict[str, Any] | None:
    return records.get(f"{scene} {method}")


def against_scipy(records: dict[str, Any]) -> Verdict:
    """Goal 3a: the default numerics at least 20x the plain scipy script, integration only, within 0.3 % in W."""
    ratios = {}
    for key, ours in records.items():
        scene, _, method = key.partition(" ")
        theirs = _cheapest(records, scene, "scipy_mol")
        if method == "default" and theirs and "wall" in theirs and "wall" in ours:
            ratios[scene] = theirs["wall"] / ours["wall"]
    return _ratio_line("integration, scipy_mol / default (wall, within 0.3 % in W)", ratios, 20.0, False)


def against_cvode(records: dict[str, Any]) -> Verdict:
    """Goal 3b: the default at most half of CVODE's time on the project's rate, wall and CPU.

    The peer is the faster of CVODE's two linear solvers on the compiled rate (SuperLU_MT, where it
    runs, and the bordered-LU GMRES).
    """
    ratios = {}
    for key, ours in records.items():
        scene, _, method = key.partition(" ")
        if method != "default":
            continue
        peers = [_cheapest(records, scene, m) for m in ("cvode sparse", "cvode bordered")]
        peers = [p for p in peers if p and "wall" in p]
        if peers:
            peer = min(peers, key=lambda p: p["wall"])
            ratios[f"{scene} wall"] = ours["wall"] / peer["wall"]
            ratios[f"{scene} CPU"] = ours["cpu"] / peer["cpu"]
    return _ratio_line(
        "integration, default / the faster CVODE on the same rate (within 0.3 % in W)", ratios, 0.5, True
    )


def kernel_share(records: dict[str, Any]) -> Verdict:
    """Goal 4: integration at most 3x its time in kernel evaluations and solves at N = 200, 1.5x at N = 3200."""
    if not records:
        return Verdict(None, "integration / kernel time: not measured", {})
    ratios = {k: v["wall"] / v["kernel_wall"] for k, v in records.items()}
    bounds = {k: 3.0 if int(k.split("=")[1].split(",")[0]) <= 200 else 1.5 for k in ratios}
    ok = all(r <= bounds[k] for k, r in ratios.items())
    parts = ", ".join(f"{k} {r:.2f} (goal <= {bounds[k]:g})" for k, r in ratios.items())
    return Verdict(ok, f"integration / kernel time: {'MET' if ok else 'NOT MET'}: {parts}", ratios)


def rheometer(records: dict[str, Any]) -> Verdict:
    """Goal 5: the rheometer sweep on 2 workers at least 10x the scipy script on 2 processes, both accurate."""
    ours, theirs = records.get("shearband sweep"), records.get("scipy_mol")
    if not ours or not theirs:
        return Verdict(None, "rheometer sweep: not measured", {})
    ratio = theirs["wall"] / ours["wall"]
    errors = {"shearband": ours.get("worst_error"), "scipy_mol": theirs.get("worst_error")}
    accurate = all(e is not None and e <= 3e-3 for e in errors.values())
    ok = ratio >= 10.0 and accurate
    err = ", ".join(f"{k} {100 * e:.2f} %" if e is not None else f"{k} unchecked" for k, e in errors.items())
    return Verdict(
        ok,
        f"rheometer sweep: {'MET' if ok else 'NOT MET'} (goal >= 10x, both within 0.3 %): scipy_mol / shearband "
        f"{ratio:.2f} on {ours['points']} points; worst W or dilation error against the reference: {err}",
        {"scipy_mol/shearband": ratio},
    )


def baseline(records: dict[str, Any]) -> Verdict:
    """Keep: the default numerics no slower than a baseline tree's, measured side by side (5 % for noise)."""
    ratios = {k: v["new_wall"] / v["old_wall"] for k, v in records.items()}
    return _ratio_line("default numerics, this tree / baseline tree (wall)", ratios, 1.05, True)


def _info(name: str) -> Callable[[dict[str, Any]], Verdict]:
    def verdict(records: dict[str, Any]) -> Verdict:
        return Verdict(None, f"{name}: {len(records)} measurement(s) (no goal; tables in docs/performance.md)", {})

    return verdict


#: goal -> (what it claims, its verdict): the order of the verdict lines
GOALS: dict[str, tuple[str, Callable[[dict[str, Any]], Verdict]]] = {
    "first_run": ("first run on an empty kernel cache against a warm one", first_run),
    "fixed_cost": ("fixed cost of a run against importing numpy and scipy", fixed_cost),
    "peers": ("integration against scipy_mol at equal accuracy", against_scipy),
    "peers_cvode": ("integration against CVODE on the same rate at equal accuracy", against_cvode),
    "kernel_share": ("integration against its time in kernel evaluations and solves", kernel_share),
    "rheometer": ("the rheometer sweep against scipy_mol on 2 processes", rheometer),
    "baseline": ("the default numerics against a baseline tree", baseline),
    "kernel": ("cost of one rate and rate + Jacobian evaluation", _info("kernel cost")),
    "output": ("cost of a frame's files", _info("output per frame")),
    "scaling": ("cost per accepted step against N", _info("cost per step")),
    "theory_table": ("the per-run steady-state table against the root search", _info("theory table")),
    "controller": ("the regrowth cap of the step controller", _info("step controller")),
    "studies": ("the shipped sweeps as whole processes", _info("studies")),
}
#: records of these goals feed the verdict of another (CVODE's numbers are the peers' records)
SHARED = {"peers_cvode": "peers"}


def verdicts(measurements: dict[str, dict[str, Any]]) -> dict[str, Verdict]:
    """Every goal's verdict from the run's records (goals not run: not measured)."""
    out = {}
    for goal, (_, judge) in GOALS.items():
        records = measurements.get(SHARED.get(goal, goal), {})
        if goal not in measurements and SHARED.get(goal) not in measurements:
            continue
        out[goal] = judge(records)
    return out


# -- the results file ------------------------------------------------------------------------------


def results(
    command: list[str], size: str, measurements: dict[str, Any], load_before: list[float], load_after: list[float]
) -> dict[str, Any]:
    """A results file's content."""
    judged = verdicts(measurements)
    return {
        "schema": SCHEMA,
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "command": " ".join(command),
        "commit": commit(),
        "machine": machine(),
        "load": {"before": load_before, "after": load_after},
        "versions": versions(),
        "size": size,
        "measurements": measurements,
        "verdicts": {g: {"met": v.met, "line": v.line, "ratios": v.ratios} for g, v in judged.items()},
    }


def results_path(data: dict[str, Any], directory: Path = RESULTS) -> Path:
    """``<machine>-<date>.json``, a time of day appended when that file exists."""
    stem = f"{data['machine']['name']}-{data['date'][:10]}"
    path = directory / f"{stem}.json"
    if path.exists():
        path = directory / f"{stem}-{data['date'][11:19].replace(':', '')}.json"
    return path


def write_results(data: dict[str, Any], directory: Path = RESULTS) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = results_path(data, directory)
    path.write_text(json.dumps(data, indent=1, sort_keys=False, default=float) + "\n")
    return path


#: (key, type) a results file must have, checked by :func:`validate`
REQUIRED = (
    ("schema", int),
    ("date", str),
    ("command", str),
    ("commit", dict),
    ("machine", dict),
    ("load", dict),
    ("versions", dict),
    ("size", str),
    ("measurements", dict),
    ("verdicts", dict),
)


class MalformedResult(ValueError):
    """A results file that is not one (its path and the key at fault in the message)."""


def validate(data: Any, path: Path | str) -> dict[str, Any]:
    """``data`` if it is a results file, else :class:`MalformedResult` naming ``path`` and the key."""
    if not isinstance(data, dict):
        raise MalformedResult(f"{path}: not a JSON object")
    for key, kind in REQUIRED:
        if not isinstance(data.get(key), kind):
            raise MalformedResult(f"{path}: {key}: missing or not a {kind.__name__}")
    if data["schema"] != SCHEMA:
        raise MalformedResult(f"{path}: schema: {data['schema']} (this report reads {SCHEMA})")
    for key in ("name", "cpu", "cores"):
        if key not in data["machine"]:
            raise MalformedResult(f"{path}: machine.{key}: missing")
    for key in ("before", "after"):
        if not (isinstance(data["load"].get(key), list) and len(data["load"][key]) == 3):
            raise MalformedResult(f"{path}: load.{key}: expected the three load averages")
    for goal, verdict in data["verdicts"].items():
        if not isinstance(verdict, dict) or not isinstance(verdict.get("line"), str) or "met" not in verdict:
            raise MalformedResult(f"{path}: verdicts.{goal}: expected met and line")
    for goal, records in data["measurements"].items():
        if not isinstance(records, dict) or not all(isinstance(r, dict) for r in records.values()):
            raise MalformedResult(f"{path}: measurements.{goal}: expected a record per benchmark")
    return data


def read_results(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise MalformedResult(f"{path}: not a readable JSON file ({exc})") from None
    return validate(data, path)


def python() -> str:
    return sys.executable


def pedantic(benchmark: Any, fn: Callable[[], Any], rounds: int = 1) -> tuple[dict[str, float], list[Any]]:
    """Time ``fn`` ``rounds`` times through pytest-benchmark's ``benchmark.pedantic``.

    Returns the least wall and CPU time over the rounds (timed here too, so
    the numbers exist under ``--benchmark-disable``) and every round's result.
    """
    walls: list[float] = []
    cpus: list[float] = []
    outs: list[Any] = []

    def once() -> Any:
        out, wall, cpu = timed(fn)
        walls.append(wall)
        cpus.append(cpu)
        outs.append(out)
        return out

    benchmark.pedantic(once, rounds=rounds, iterations=1, warmup_rounds=0)
    return {"wall": min(walls), "cpu": min(cpus), "rounds": len(walls)}, outs
