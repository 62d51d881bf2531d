"""Benchmarks of ``shearband fit``: each function returns its numbers (a dict).

* :func:`homogeneous_least_squares`: 4 free parameters (xi0, beta, eps1, theta of
  the tapped set), 40 points (sand, tapping off and on, 20 rates each), from 30 % off;
* :func:`mcmc`: 32 walkers, 2000 steps, the homogeneous model vectorized over walkers
  (eps1 and eps_a free: every sample costs eq:V4 at the kept steady state), and
  :func:`mcmc_steady_state`: a short chain whose every sample costs a root search
  (xi0 and eps_a free), for the cost per walker-step of such a chain;
* :func:`layer_fit`: 2 free parameters (xi0, theta) of the resolved layer to 6 rates
  (the rheometer study's scene) on 1 or 2 workers: runs needed, what reusing finished
  runs saved, the resumed fit;
* :func:`homogeneous_against_layer`: the same layer-made data fitted by the homogeneous
  model (H = the band height and the layer's height), the chi-squares side by side.

Standalone::

    python benchmarks/fit_bench.py --out FILE.json [--only homogeneous_least_squares mcmc ...]

writes the command, the commit, the machine, the load before and after, and each
function's numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "inference"))

from fit_helpers import SCENE, TABLE_I, fill_with_model, tapping_sets, write_fit  # noqa: E402

from shearband.inference.fit import run_fit  # noqa: E402
from shearband.inference.layer import LayerModel  # noqa: E402
from shearband.inference.spec import load_fit  # noqa: E402
from shearband.inference.synthetic import synthesize, write_csv  # noqa: E402

LAYER_OMEGA = np.geomspace(0.03, 30.0, 6)
LAYER_TRUTH = {"material.xi0": 1.2, "tapping.theta": 0.2}
LAYER_PARAMETERS = {
    "material.xi0": {"start": 1.56, "bounds": [0.6, 2.4]},
    "tapping.theta": {"start": 0.14, "bounds": [0.1, 0.28]},
}


def _load() -> list[float]:
    return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]


def _summary(result) -> dict:
    return {
        "status": result.status,
        "values": result.values,
        "standard_errors": result.standard_errors,
        "chi_square": result.chi_square,
        "dof": result.dof,
        "reduced_chi_square": result.reduced_chi_square,
        "iterations": result.iterations,
        "counters": result.counters,
        "wall_time_s": result.wall_time,
        "unconstrained": list(result.unconstrained),
    }


def homogeneous_least_squares(tmp: Path) -> dict:
    keys = ("material.xi0", "material.beta", "material.eps1", "tapping.theta")
    bounds = {"material.xi0": [0.2, 5.0], "material.beta": [2.0, 200.0], "material.eps1": [0.05, 1.0]}
    bounds["tapping.theta"] = [0.05, 0.29]
    parameters = {}
    for i, key in enumerate(keys):
        parameters[key] = {"start": TABLE_I[key] * (1.3 if i % 2 == 0 else 0.7), "bounds": bounds[key]}
    parameters["material.beta"]["scale"] = "log"
    parameters["tapping.theta"]["data"] = ["on"]
    spec = fill_with_model(load_fit(write_fit(tmp, tapping_sets("sand"), parameters)), {k: TABLE_I[k] for k in keys}, 1)
    result = run_fit(spec)
    out = _summary(result)
    out["points"] = spec.points + len(spec.datasets)
    out["ms_per_steady_state_solve"] = 1e3 * result.wall_time / result.counters["steady_state_solves"]
    return out


def _volume_spec(tmp: Path, keys, method) -> object:
    bounds = {"material.eps1": [0.05, 1.0], "material.eps_a": [0.01, 0.3], "material.xi0": [0.2, 5.0]}
    parameters = {k: {"start": TABLE_I[k], "bounds": bounds[k]} for k in keys}
    spec = load_fit(write_fit(tmp, tapping_sets("sand")[:1], parameters, method=method))
    return fill_with_model(spec, {k: TABLE_I[k] for k in keys}, 3)


def mcmc(tmp: Path, walkers: int = 32, steps: int = 2000) -> dict:
    method = {"name": "mcmc", "walkers": walkers, "steps": steps, "burn": steps // 5, "seed": 1}
    spec = _volume_spec(tmp, ("material.eps1", "material.eps_a"), method)
    result = run_fit(spec)
    post = result.posterior
    out = _summary(result)
    out.update(
        walkers=walkers,
        steps=steps,
        sampler_evaluations=post.evaluations,
        rhat=post.rhat.tolist(),
        ess=post.ess.tolist(),
        autocorrelation_time=post.tau.tolist(),
        acceptance=post.acceptance,
        us_per_walker_step=1e6 * result.wall_time / post.evaluations,
    )
    return out


def mcmc_steady_state(tmp: Path, walkers: int = 32, steps: int = 20) -> dict:
    method = {"name": "mcmc", "walkers": walkers, "steps": steps, "burn": 0, "seed": 1, "min_ess": 1}
    spec = _volume_spec(tmp, ("material.xi0", "material.eps_a"), method)
    started = time.perf_counter()
    result = run_fit(spec)
    wall = time.perf_counter() - started
    post = result.posterior
    return {
        "walkers": walkers,
        "steps": steps,
        "sampler_evaluations": post.evaluations,
        "wall_time_s": wall,
        "steady_state_solves": result.counters["steady_state_solves"],
        "ms_per_walker_step": 1e3 * wall / post.evaluations,
    }


def layer_data(tmp: Path, workers: int = 2) -> tuple[Path, float]:
    """The layer-made data set (6 rates, sand without tapping, 1 % noise) and the time to make it."""
    sets = [{"file": "off.csv", "x": LAYER_OMEGA, "relative_to": "lowest", "set": {"tapping.preset": "off"}}]
    fit = write_fit(tmp, sets, LAYER_PARAMETERS, model="layer", case=SCENE)
    spec = load_fit(fit)
    (tmp / "truth").mkdir(exist_ok=True)
    started = time.perf_counter()
    model = LayerModel(spec, tmp / "truth", workers=workers)
    ((y, sigma),) = synthesize(spec, LAYER_TRUTH, 0.01, np.random.default_rng(6), model=model)
    write_csv(tmp / "off.csv", "omega", LAYER_OMEGA, "thickness_change", "mm", y, sigma)
    return fit, time.perf_counter() - started


def layer_fit(tmp: Path, workers: int, fit: Path | None = None) -> dict:
    made = None
    if fit is None:
        fit, made = layer_data(tmp, workers)
    out = tmp / f"out_w{workers}"
    result = run_fit(fit, out, workers=workers)
    summary = _summary(result)
    counters = result.counters
    summary.update(
        workers=workers,
        data_wall_time_s=made,
        runs_started=counters["runs_started"],
        points_read_from_finished_runs=counters["points_reused"],
        points_requested=counters["runs_started"] + counters["points_reused"],
        sweeps=counters["sweeps"],
    )
    started = time.perf_counter()
    again = run_fit(fit, out, resume=True, workers=workers)
    summary["resumed"] = {
        "wall_time_s": time.perf_counter() - started,
        "runs_started": again.counters["runs_started"],
        "points_read_from_finished_runs": again.counters["points_reused"],
        "same_values": again.values == result.values,
    }
    return summary


def homogeneous_against_layer(tmp: Path, fit: Path) -> dict:
    """The layer-made data of ``fit`` fitted with the homogeneous model, for two heights H."""
    out = {}
    for height in ("band", "layer"):
        text = fit.read_text().replace('kind = "layer"', f'kind = "homogeneous"\nheight = "{height}"')
        path = tmp / f"homogeneous_{height}.toml"
        path.write_text(text.replace('file = "off.csv"', f'file = "{fit.parent / "off.csv"}"'))
        result = run_fit(path, tmp / f"out_0d_{height}")
        out[height] = _summary(result)
    return out


FUNCTIONS = ("homogeneous_least_squares", "mcmc", "mcmc_steady_state", "layer")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="the JSON file of numbers")
    parser.add_argument("--only", nargs="+", choices=FUNCTIONS, default=list(FUNCTIONS))
    args = parser.parse_args()
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True).stdout
    record = {
        "command": " ".join(sys.argv),
        "commit": commit.strip(),
        "machine": {"node": platform.node(), "cpus": os.cpu_count(), "python": platform.python_version()},
        "load_before": _load(),
        "results": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        for name in args.only:
            started = time.perf_counter()
            if name == "layer":
                fit, made = layer_data(base / "layer")
                record["results"]["layer_data_wall_time_s"] = made
                for workers in (1, 2):
                    record["results"][f"layer_fit_workers_{workers}"] = layer_fit(base / "layer", workers, fit)
                record["results"]["homogeneous_against_layer"] = homogeneous_against_layer(base / "layer", fit)
            else:
                record["results"][name] = globals()[name](base / name)
            record["results"][f"{name}_total_s"] = time.perf_counter() - started
            record["load_after_" + name] = _load()
            args.out.write_text(json.dumps(record, indent=1, default=float) + "\n")
    record["load_after"] = _load()
    args.out.write_text(json.dumps(record, indent=1, default=float) + "\n")
    print(json.dumps(record, indent=1, default=float))


if __name__ == "__main__":
    main()
