"""A plain method-of-lines script: scipy's BDF with a finite-difference sparse Jacobian, the peer.

    python benchmarks/peers/scipy_mol.py --cells 200 --strain 2 --rtol 1e-6 [--out FILE.csv]

The reference a user would write without the package's solvers: a case (by
default the benchmark scene, ``cases/benchmark_scene.toml``) on N cells, the
rate written from the physics functions alone (``shearband.physics``: the
local rheology and the chi source, eq:q_s and eq:chi_dot), integrated by
scipy's BDF with ``jac_sparsity`` = tridiagonal + dense last row and column
(scipy builds the Jacobian by grouped finite differences).  The equations
(``docs/model.md``, "The layer equations" and "Overburden")::

    c0 dchi_i/dt = R_i S(s/P_i, chi_i) + [D_{i+1/2}(chi_{i+1}-chi_i) - D_{i-1/2}(chi_i-chi_{i-1})] / dy^2
    ds/dt        = mu (q_b - <q>),     q_i = R_i q(s/P_i, chi_i),     D_{i+1/2} = ell^2 (|q_i| + |q_{i+1}|)/2

with ``P_i = 1 + G (L - y_i)/L`` and ``R_i = P_i^(1/2)`` (``G = 0``: 1).
:func:`solve` gives the participation width W at every frame;
:func:`settle` runs a case until it has settled by the rule of
``docs/model.md`` ("Schedules and steady state": stress, dilation and the
half-maximum width each changing by less than 1e-3 per unit strain over the
last 0.2 of strain, sampled every 0.001) or reaches its final strain.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
from scipy.integrate import BDF, solve_ivp
from scipy.sparse import diags, lil_matrix

import shearband
from shearband.physics.observables import half_maximum_region, participation_width
from shearband.physics.rheology import local_state
from shearband.physics.source import chi_source
from shearband.physics.volume import volume

SCENE = "cases/benchmark_scene.toml"
#: the settling rule of docs/model.md: window, tolerance per unit strain, sample spacing, floors
WINDOW, TOLERANCE, SPACING, FLOORS = 0.2, 1e-3, 0.001, (1e-3, 1e-3)


class Layer:
    """The case's layer as a method-of-lines system (no schedule; elastic loading)."""

    def __init__(self, case: Any) -> None:
        layer, load, init, transport = case.layer, case.loading, case.initial, case.transport
        if load.mode != "elastic" or case.raw["loading"].get("schedule"):
            raise SystemExit("scipy_mol: elastic loading without a schedule only")
        self.p = case.params
        self.n, self.width = layer.cells, layer.width
        self.dy = self.width / self.n
        self.y = (np.arange(self.n) + 0.5) * self.dy
        g = float(layer.overburden or 0.0)
        self.pressure = 1.0 + g * (self.width - self.y) / self.width
        self.root = np.sqrt(self.pressure)
        self.mu, self.q_b, self.c0, self.ell = load.mu, load.q, transport.c0, transport.ell
        bump = init.perturbation * np.exp(-((self.y - init.center) ** 2) / (2.0 * init.width**2))
        self.chi0 = np.maximum(init.chi + bump, 1e-3)
        self.u0 = np.append(self.chi0, load.s_initial)
        self.v0 = volume(self.chi0, self.p)
        self.final_time = load.strain / self.q_b

    def rate(self, t: float, u: np.ndarray) -> np.ndarray:
        chi, s = u[:-1], u[-1]
        src = chi_source(s / self.pressure, chi, self.p)
        q = self.root * src.local.q
        d_face = 0.5 * self.ell**2 * (np.abs(q[:-1]) + np.abs(q[1:]))
        flux = d_face * np.diff(chi)
        div = np.zeros(self.n)
        div[:-1] += flux
        div[1:] -= flux
        out = np.empty(self.n + 1)
        out[:-1] = (self.root * src.value + div / self.dy**2) / self.c0
        out[-1] = self.mu * (self.q_b - float(np.mean(q)))
        return out

    def q(self, u: np.ndarray) -> np.ndarray:
        return self.root * local_state(u[-1] / self.pressure, u[:-1], self.p).q

    def sparsity(self) -> Any:
        n = self.n
        pattern = lil_matrix(diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n + 1, n + 1), dtype=float))
        pattern[:, n] = 1.0
        pattern[n, :] = 1.0
        return pattern.tocsc()

    def measures(self, u: np.ndarray) -> tuple[float, float, float]:
        """Stress, dilation and half-maximum width (L where no band exists) of a state."""
        q = self.q(u)
        dilation = float(np.sum(volume(u[:-1], self.p) - self.v0) * self.dy)
        return float(u[-1]), dilation, float(half_maximum_region(self.y, self.dy, q).width)


def solve(case: Any, rtol: float, atol: float | None = None, every: float = 0.1) -> dict[str, Any]:
    """Integrate ``case`` to its final strain: wall time, counters and (strain, W, stress) per frame."""
    layer = Layer(case)
    frames = int(round(case.loading.strain / every))
    times = np.linspace(0.0, layer.final_time, frames + 1)
    start = time.perf_counter()
    sol = solve_ivp(
        layer.rate,
        (0.0, times[-1]),
        layer.u0,
        method="BDF",
        t_eval=times,
        rtol=rtol,
        atol=atol if atol is not None else 1e-4 * rtol,
        jac_sparsity=layer.sparsity(),
        first_step=1e-3 * times[1],
    )
    wall = time.perf_counter() - start
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed: {sol.message}")
    rows = [
        (t * layer.q_b, participation_width(layer.q(sol.y[:, k]), layer.dy), sol.y[-1, k]) for k, t in enumerate(sol.t)
    ]
    return {"wall_time": wall, "nfev": int(sol.nfev), "njev": int(sol.njev), "nlu": int(sol.nlu), "rows": rows}


def settled(samples: list[tuple[float, float, float, float]], floor_width: float) -> bool:
    """The rule of docs/model.md at the last sample (strain, stress, dilation, width)."""
    e = samples[-1][0]
    if e < WINDOW:
        return False
    block = np.array([row[1:] for row in samples if row[0] >= e - WINDOW])
    scale = np.maximum(np.abs(block[-1]), (*FLOORS, floor_width))
    return bool(np.all(block.max(axis=0) - block.min(axis=0) <= TOLERANCE * WINDOW * scale))


def settle(case: Any, rtol: float, atol: float | None = None) -> dict[str, Any]:
    """Run ``case`` until it settles or reaches its final strain: the settled (or final) measures."""
    layer = Layer(case)
    solver = BDF(
        layer.rate,
        0.0,
        layer.u0,
        layer.final_time,
        rtol=rtol,
        atol=atol if atol is not None else 1e-4 * rtol,
        jac_sparsity=layer.sparsity(),
        first_step=1e-6 * layer.final_time,
    )
    samples: list[tuple[float, float, float, float]] = [(0.0, *layer.measures(layer.u0))]
    dt_sample = SPACING / layer.q_b
    is_settled = False
    while solver.status == "running" and not is_settled:
        message = solver.step()
        if solver.status == "failed":
            raise RuntimeError(f"BDF failed: {message}")
        dense = solver.dense_output()
        t_next = samples[-1][0] / layer.q_b + dt_sample
        while t_next <= solver.t and not is_settled:
            samples.append((t_next * layer.q_b, *layer.measures(dense(t_next))))
            is_settled = settled(samples, layer.dy)
            t_next += dt_sample
    last = samples[-1] if is_settled else (solver.t * layer.q_b, *layer.measures(solver.y))
    return {"settled": is_settled, "strain": last[0], "stress": last[1], "dilation": last[2], "band_width": last[3]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", default=SCENE, help=f"case file (default {SCENE})")
    parser.add_argument("--cells", type=int, default=200)
    parser.add_argument("--strain", type=float, default=2.0)
    parser.add_argument("--every", type=float, default=0.1)
    parser.add_argument("--rtol", type=float, default=1e-6)
    parser.add_argument("--atol", type=float, default=None, help="default 1e-4 rtol")
    parser.add_argument("--out", default=None, help="CSV of strain, W, stress per frame")
    args = parser.parse_args()
    case = shearband.load_case(args.case, [f"layer.cells={args.cells}", f"loading.strain={args.strain!r}"])
    try:
        run = solve(case, args.rtol, args.atol, args.every)
    except RuntimeError as err:
        raise SystemExit(f"scipy_mol: {err}") from None
    rows = run["rows"]
    print(
        f"scipy_mol N={args.cells} rtol={args.rtol:g}: {run['nfev']} rate evaluations, "
        f"{run['njev']} Jacobians, {run['nlu']} LU"
    )
    print(" ".join(f"{e:.2f}:{w:.4f}" for e, w, _ in rows))
    if args.out:
        np.savetxt(args.out, np.array(rows), delimiter=",", header="strain,W,stress", comments="")


if __name__ == "__main__":
    main()
