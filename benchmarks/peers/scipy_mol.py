"""A plain method-of-lines script: scipy's BDF with a finite-difference sparse Jacobian.

    python postprocess/scipy_mol.py --cells 200 --strain 2 --rtol 1e-6 [--out FILE.csv]

The reference a user would write without the package's solvers: the
localizing benchmark scene (``cases/benchmark_scene.toml``: sand, no
tapping, L = 50, elastic loading mu = 100, s(0) = 0, q_b = 1e-3, chi = 0.08
plus a Gaussian seed 0.02 at y = 25 of width 2, c0 = ell = 1) on N cells,
the rate written from the physics functions alone (``shearband.physics``),
integrated by
``scipy.integrate.solve_ivp(method="BDF")`` with ``jac_sparsity`` =
tridiagonal + dense last row and column (scipy builds the Jacobian by
grouped finite differences).  The equations (``docs/model.md``, "The layer
equations")::

    c0 dchi_i/dt = S(s, chi_i) + [D_{i+1/2}(chi_{i+1}-chi_i) - D_{i-1/2}(chi_i-chi_{i-1})] / dy^2
    ds/dt        = mu (q_b - <q>),       D_{i+1/2} = ell^2 (|q_i| + |q_{i+1}|)/2

Prints the participation width ``W = (sum |q| dy)^2 / sum q^2 dy`` at every
frame (strain step ``--every``) and the wall time of the integration; with
``--out`` writes strain, W and stress to a CSV.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from _common import benchmark_case, participation_width
from scipy.integrate import solve_ivp
from scipy.sparse import diags, lil_matrix

from shearband.physics.rheology import local_state
from shearband.physics.source import chi_source


def scene(cells: int, strain: float) -> dict[str, Any]:
    """The benchmark scene's values (from its case file) and parameters."""
    case = benchmark_case(cells, strain)
    init, load, transport = case.initial, case.loading, case.transport
    return {
        "params": case.params,
        "width": case.layer.width,
        "mu": load.mu,
        "q_b": load.q,
        "s_initial": load.s_initial,
        "chi": init.chi,
        "seed": init.perturbation,
        "center": init.center,
        "seed_width": init.width,
        "c0": transport.c0,
        "ell": transport.ell,
    }


class OverBudget(Exception):
    """The integration ran past its wall-clock budget."""


def solve(
    cells: int, strain: float, rtol: float, atol: float | None = None, every: float = 0.1, budget: float | None = None
) -> dict[str, object]:
    """Integrate the scene; return the wall time, counters and (strain, W, stress) per frame.

    With ``budget`` (seconds) the integration is abandoned once it runs
    longer: then ``finished`` is False and ``reached_strain`` says how far
    it got (the largest time at which the rate was evaluated).
    """
    sc = scene(cells, strain)
    p = sc["params"]
    n = cells
    dy = sc["width"] / n
    y = (np.arange(n) + 0.5) * dy
    chi0 = sc["chi"] + sc["seed"] * np.exp(-((y - sc["center"]) ** 2) / (2.0 * sc["seed_width"] ** 2))
    u0 = np.append(chi0, sc["s_initial"])

    reached = [0.0]

    def rate(t: float, u: np.ndarray) -> np.ndarray:
        if budget is not None and time.perf_counter() - start > budget:
            raise OverBudget
        reached[0] = max(reached[0], t)
        chi, s = u[:-1], u[-1]
        src = chi_source(s, chi, p)
        q = src.local.q
        d_face = 0.5 * sc["ell"] ** 2 * (np.abs(q[:-1]) + np.abs(q[1:]))
        flux = d_face * np.diff(chi)
        div = np.zeros(n)
        div[:-1] += flux
        div[1:] -= flux
        out = np.empty(n + 1)
        out[:-1] = (src.value + div / dy**2) / sc["c0"]
        out[-1] = sc["mu"] * (sc["q_b"] - float(np.mean(q)))
        return out

    sparsity = lil_matrix(diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n + 1, n + 1), dtype=float))
    sparsity[:, n] = 1.0
    sparsity[n, :] = 1.0
    frames = int(round(strain / every))
    times = np.linspace(0.0, strain / sc["q_b"], frames + 1)
    start = time.perf_counter()
    try:
        sol = solve_ivp(
            rate,
            (0.0, times[-1]),
            u0,
            method="BDF",
            t_eval=times,
            rtol=rtol,
            atol=atol if atol is not None else 1e-4 * rtol,
            jac_sparsity=sparsity.tocsc(),
            first_step=1e-3 * times[1],
        )
    except OverBudget:
        return {
            "finished": False,
            "wall_time": time.perf_counter() - start,
            "reached_strain": reached[0] * sc["q_b"],
            "rows": [],
        }
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    rows = []
    for k, t in enumerate(sol.t):
        chi, s = sol.y[:-1, k], sol.y[-1, k]
        rows.append((t * sc["q_b"], participation_width(local_state(s, chi, p).q, dy), s))
    return {"finished": True, "wall_time": wall, "nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu, "rows": rows}


def scipy_run(cells: int, strain: float, rtol: float, budget: float | None = None) -> dict[str, object]:
    """:func:`solve` as the benchmarks record a run: wall time, counters, strain and W per frame."""
    r = solve(cells, strain, rtol, budget=budget)
    if not r["finished"]:
        return {
            "wall_time": r["wall_time"],
            "finished": False,
            "reached_strain": r["reached_strain"],
            "strain": [],
            "W": [],
        }
    rows = np.array(r["rows"])
    return {
        "wall_time": r["wall_time"],
        "nfev": int(r["nfev"]),
        "njev": int(r["njev"]),
        "strain": [round(float(e), 6) for e in rows[:, 0]],
        "W": list(rows[:, 1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=200)
    parser.add_argument("--strain", type=float, default=2.0)
    parser.add_argument("--every", type=float, default=0.1)
    parser.add_argument("--rtol", type=float, default=1e-6)
    parser.add_argument("--atol", type=float, default=None, help="default 1e-4 rtol")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    try:
        run = solve(args.cells, args.strain, args.rtol, args.atol, args.every)
    except RuntimeError as err:
        raise SystemExit(f"scipy_mol: {err}") from None
    rows = run["rows"]
    print(
        f"scipy_mol N={args.cells} rtol={args.rtol:g}: {run['wall_time']:.3f} s, {run['nfev']} rate "
        f"evaluations, {run['njev']} Jacobians, {run['nlu']} LU"
    )
    print(" ".join(f"{e:.2f}:{w:.4f}" for e, w, _ in rows))
    if args.out:
        np.savetxt(args.out, np.array(rows), delimiter=",", header="strain,W,stress", comments="")


if __name__ == "__main__":
    main()
