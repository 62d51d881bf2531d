"""Draw Figs. 1-3 of Lieou et al. (2014) from ``shearband homogeneous`` output.

::

    python postprocess/paper_figures.py --out DIR [--csv-dir DIR] [--format png|pdf|svg]

For each of the four scenes (sand / glass beads, tapping off / on) the
homogeneous steady state is computed by the command line,

    python -m shearband homogeneous --material M --tapping T --q-range 1e-7 0.5 200 --out CSV

unless ``CSV`` already exists in ``--csv-dir`` (default: ``--out``).  The
figures are drawn from those CSV files alone (postprocessing reads output
files, not solver internals):

* ``fig1_volume.<format>``  V/V0 against q   (the paper's Fig. 1, ``fig:Vq``)
* ``fig2_chi_ss.<format>``  chi_ss against q (Fig. 2, ``fig:Xq``)
* ``fig3_stress.<format>``  s/p against q    (Fig. 3, ``fig:sq``)

all with a logarithmic q axis and four curves keyed below the axes; sand is
drawn wide and light beneath narrow glass lines, so that where the two
coincide (the stress below q = 1e-3) both remain visible.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
from _common import SINGLE_COLUMN, add_format_argument, save_figure, setup_matplotlib

SCENES = [("sand", "off"), ("sand", "on"), ("glass", "off"), ("glass", "on")]
HEADER = ["q", "chi_ss", "s_over_p", "gamma", "v_over_v0"]
Q_RANGE = ("1e-7", "0.5", "200")

LABELS = {
    ("sand", "off"): "angular sand, no tapping",
    ("sand", "on"): "angular sand, tapping",
    ("glass", "off"): "glass beads, no tapping",
    ("glass", "on"): "glass beads, tapping",
}
#: sand wide and light beneath glass drawn narrow: where the two coincide (s/p below q = 1e-3) both show
STYLES = {
    ("sand", "off"): {"color": "tab:red", "linestyle": "-", "linewidth": 3.2, "alpha": 0.55, "zorder": 2},
    ("sand", "on"): {"color": "tab:red", "linestyle": (0, (3, 1.5)), "linewidth": 3.2, "alpha": 0.55, "zorder": 2},
    ("glass", "off"): {"color": "tab:blue", "linestyle": "-", "linewidth": 1.2, "zorder": 3},
    ("glass", "on"): {"color": "tab:blue", "linestyle": (0, (4, 2)), "linewidth": 1.2, "zorder": 3},
}


def csv_path(csv_dir: Path, material: str, tapping: str) -> Path:
    return csv_dir / f"homogeneous_{material}_{tapping}.csv"


def ensure_csvs(csv_dir: Path) -> dict[tuple[str, str], Path]:
    """Run ``shearband homogeneous`` (in parallel) for every scene whose CSV is missing."""
    csv_dir.mkdir(parents=True, exist_ok=True)
    paths = {scene: csv_path(csv_dir, *scene) for scene in SCENES}
    jobs = []
    for (material, tapping), path in paths.items():
        if path.exists():
            continue
        cmd = [
            sys.executable,
            "-m",
            "shearband",
            "homogeneous",
            "--material",
            material,
            "--tapping",
            tapping,
            "--q-range",
            *Q_RANGE,
            "--out",
            str(path),
        ]
        jobs.append((cmd, subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)))
    failed = []
    for cmd, proc in jobs:
        _, err = proc.communicate()
        if err.strip():
            sys.stderr.write(err)
        if proc.returncode != 0:
            failed.append(f"{' '.join(cmd[1:])} exited with {proc.returncode}")
    if failed:
        raise SystemExit("paper_figures: " + "; ".join(failed))
    return paths


def read_curve(path: Path) -> dict[str, np.ndarray]:
    """The columns of one ``shearband homogeneous`` CSV file, checked against its header."""
    with open(path, newline="") as handle:
        rows = list(csv.reader(handle))
    if not rows or rows[0] != HEADER:
        raise SystemExit(f"paper_figures: {path}: expected header {','.join(HEADER)}")
    data = np.array([[float(v) for v in row] for row in rows[1:]], dtype=float)
    if data.ndim != 2 or data.shape[0] == 0:
        raise SystemExit(f"paper_figures: {path}: no rows")
    return {name: data[:, k] for k, name in enumerate(HEADER)}


def draw(curves: dict[tuple[str, str], dict[str, np.ndarray]], out: Path, fmt: str = "png") -> list[Path]:
    plt = setup_matplotlib()
    figures = [
        ("fig1_volume", "v_over_v0", r"$V/V_0$", "Steady-state volume (Fig. 1)"),
        ("fig2_chi_ss", "chi_ss", r"$\chi^{\mathrm{ss}}$", "Steady-state compactivity (Fig. 2)"),
        ("fig3_stress", "s_over_p", r"$s/p$", "Steady-state shear stress (Fig. 3)"),
    ]
    written = []
    for name, column, ylabel, title in figures:
        fig, ax = plt.subplots(figsize=(SINGLE_COLUMN + 0.6, 3.3), layout="constrained")
        for scene in SCENES:
            c = curves[scene]
            ax.semilogx(c["q"], c[column], label=LABELS[scene], **STYLES[scene])
        if column == "v_over_v0":
            c = curves["sand", "off"]
            k = int(np.argmin(c[column]))
            slow = c[column][0]
            depth = 1.0 - c[column][k] / slow
            ax.plot(c["q"][k], c[column][k], "o", color="tab:red", markersize=5)
            ax.annotate(
                f"sand, no tapping:\nminimum at q = {c['q'][k]:.2g},\n{100 * depth:.1f} % below q = {c['q'][0]:.0e}",
                xy=(c["q"][k], c[column][k]),
                xytext=(0.04, 0.5),
                textcoords="axes fraction",
                fontsize=7,
                color="tab:red",
                arrowprops={"arrowstyle": "->", "color": "tab:red", "linewidth": 0.8},
            )
        ax.set_xlabel(r"$q = \tau\,\dot\gamma^{\mathrm{pl}}$ (dimensionless)")
        ax.set_ylabel(ylabel)
        ax.set_title(title, loc="left")
        ax.grid(True, which="major", alpha=0.3)
        fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2)
        path = save_figure(fig, out / name, fmt, quiet=True)
        plt.close(fig)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="directory for the figures")
    parser.add_argument(
        "--csv-dir",
        type=Path,
        default=None,
        help="directory of the homogeneous_<material>_<tapping>.csv files "
        "(computed there when missing; default: --out)",
    )
    add_format_argument(parser)
    args = parser.parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    paths = ensure_csvs(args.csv_dir if args.csv_dir is not None else out)
    curves = {scene: read_curve(path) for scene, path in paths.items()}
    for path in draw(curves, out, args.format):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
