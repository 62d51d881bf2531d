"""The sheared layer as a strip: material lines carried by the flow, coloured by chi, at chosen strains.

    shearband sweep cases/sweeps/band_life.toml --out runs/band_life
    python postprocess/render_spacetime.py runs/band_life --point tapping.preset=off --out figures/band_life
        [--strains 0 0.01 0.05 0.1 0.2 0.4] [--field chi|log10_q] [--format png|pdf|svg]

What the kymograph (``kymograph.py``: chi and q over y and strain) cannot
show is where the material has gone.  This figure draws the layer as it
would look in a shear cell seen from the side: a strip of height L (grain
diameters) and a chosen length along the shear, its material lines (vertical
at strain 0, every ``--spacing`` grain diameters) displaced by the flow,
the cells coloured by chi (``--field log10_q``: by the plastic rate).  A
band shows as a kink in every line; its widening as the kink's spread.

The displacement comes from the frames alone.  The local plastic strain is
``gamma(y, t) = int_0^t q(y, t') dt'`` (trapezoid rule over the frames, q in
1/tau, t in tau), and the material point at ``(x0, y)`` sits at
``x0 + u(y, t)``, ``u(y, t) = int_0^y gamma dy'`` (the lower wall at rest).
The driving spring carries the elastic part ``s/mu`` (docs/model.md,
"Loading"), so the moving wall is displaced by ``L (q_b t - s/mu)``; the
script prints that against the frames' ``u(L)`` as a check of the time
resolution.

Reads ``fields.nc`` (xarray) and ``summary.json``; writes
``layer_strip_<field>_<run>.<fmt>``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from _common import DOUBLE_COLUMN, Run, add_format_argument, run_directory, save_figure, setup_matplotlib


def plastic_strain(times: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``gamma[k, j] = int_0^{t_k} q_j dt`` by the trapezoid rule over the frames (``q``: frames x cells)."""
    increments = 0.5 * (q[1:] + q[:-1]) * np.diff(times)[:, None]
    return np.vstack([np.zeros((1, q.shape[1])), np.cumsum(increments, axis=0)])


def displacement(gamma: np.ndarray, dy: float) -> np.ndarray:
    """``u`` at the cell faces (frames x cells + 1): ``u(0) = 0``, ``du/dy = gamma``."""
    return np.hstack([np.zeros((gamma.shape[0], 1)), np.cumsum(gamma * dy, axis=1)])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run directory, or a sweep directory with --point")
    parser.add_argument(
        "--point",
        metavar="KEY=VALUE[,KEY=VALUE]",
        help="the sweep point to draw, by its swept values (read from points.json)",
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--strains",
        type=float,
        nargs="+",
        default=[0.0, 0.01, 0.05, 0.1, 0.2, 0.4],
        help="nominal strains of the panels (the nearest frames)",
    )
    parser.add_argument("--field", choices=("chi", "log10_q"), default="chi")
    parser.add_argument(
        "--length", type=float, default=20.0, help="length of the strip along the shear (grain diameters)"
    )
    parser.add_argument("--spacing", type=float, default=2.5, help="spacing of the material lines at strain 0")
    add_format_argument(parser)
    args = parser.parse_args()
    args.run = run_directory(args.run, args.point)
    run = Run(args.run)
    strains, y = run.history["strain"], run.y
    fields = {name: run.field(name) for name in ("chi", "q", "log10_q")}
    times = np.asarray(run.history["time"], dtype=float)
    length = run.length
    dy = length / y.size
    faces = np.linspace(0.0, length, y.size + 1)
    u = displacement(plastic_strain(times, np.abs(fields["q"])), dy)
    loading = run.summary["case"]["loading"]
    elastic = (
        np.asarray(run.history["stress"], dtype=float) / float(loading["mu"])
        if loading.get("mode", "elastic") == "elastic"
        else np.zeros(len(strains))
    )
    wall = length * (strains - elastic)
    print(
        f"{args.run}: moving wall displaced by u(L) = {u[-1, -1]:.3f} from the frames, "
        f"L (q_b t - s/mu) = {wall[-1]:.3f} (strain {strains[-1]:.3g}); "
        f"largest gap over the frames {np.max(np.abs(u[:, -1] - wall)):.3f} grain diameters"
    )

    picked = sorted({int(np.argmin(np.abs(strains - e))) for e in args.strains})
    if args.field == "chi":
        values, cmap, label = fields["chi"], "viridis", r"compactivity $\chi$"
        vmin, vmax = float(values[picked].min()), float(values[picked].max())
    else:
        values = np.fmax(fields["log10_q"], np.log10(run.q_b) - 3.0)  # NaN (q = 0) at the floor
        cmap, label = "magma", r"$\log_{10} q$ ($q$ in 1/$\tau$)"
        vmin, vmax = float(values[picked].min()), float(values[picked].max())
    plt = setup_matplotlib()
    x0 = np.arange(0.0, args.length + 1e-9, args.spacing)
    cell_x = np.linspace(0.0, args.length, 41)
    x_max = args.length + float(u[picked].max())
    width = DOUBLE_COLUMN
    fig, axes = plt.subplots(1, len(picked), figsize=(width, 2.05), sharey=True, squeeze=False, layout="constrained")
    mesh = None
    for ax, k in zip(axes[0], picked):
        X = cell_x[None, :] + u[k][:, None]  # faces (y) x columns (x): the deformed strip
        Y = np.broadcast_to(faces[:, None], X.shape)
        C = np.broadcast_to(values[k][:, None], (y.size, cell_x.size - 1))
        mesh = ax.pcolormesh(X, Y, C, cmap=cmap, vmin=vmin, vmax=vmax, shading="flat", rasterized=True)
        for x in x0:
            ax.plot(x + u[k], faces, color="white", lw=0.6)
        for level in (0.0, length):
            ax.axhline(level, color="black", lw=1.2)
        ax.set_title(f"strain {strains[k]:.3g}")
        ax.set_xlim(-1.0, x_max + 1.0)
        ax.set_ylim(-1.0, length + 1.0)
        ax.set_aspect("equal")
        ax.grid(False)
    axes[0][0].set_ylabel("y (grain diameters)")
    fig.supxlabel("x along the shear (grain diameters); lower wall at rest, upper wall moving right", fontsize=9)
    fig.colorbar(mesh, ax=axes[0].tolist(), label=label, shrink=0.8, pad=0.01, aspect=15)
    name = args.run.name.replace("=", "_").replace(",", "_")
    save_figure(fig, args.out / f"layer_strip_{args.field}_{name}", args.format)


if __name__ == "__main__":
    main()
