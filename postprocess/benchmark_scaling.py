"""Linear cost: time per step against N, and output time per frame against the frame count.

    python postprocess/benchmark_scaling.py --out DIR [--quick] [--format png]

Two measurements, both on the localizing benchmark scene,
``cases/benchmark_scene.toml`` (sand, L = 50, elastic mu = 100, q_b = 1e-3,
a Gaussian seed at y = 25):

* **Per step.** The default native stepper runs to strain ``--strain``
  (0.05: the band forms) at N = 200, 400, ..., 12800 (``--quick``: to 3200),
  best of 3 runs for N <= 800, else 1.  Reported: the wall time per
  accepted step, and the least-squares slope of log(time per step) against
  log N over N >= 800 (below, fixed per-call overheads hide the O(N) work).
  Linear cost is a slope of about 1 or less.
* **Per frame.** A real ``shearband run`` directory (fields, history,
  checkpoints) at N = 200 with ``--frames`` frames (2000; ``--quick`` 500):
  the wall time of every frame's output trackers is recorded, and the mean
  over the last tenth of the frames is compared with the first tenth.
  Constant cost is a ratio of about 1 (a rewrite of history.csv or the .pvd
  index at every frame would make it grow with the frame count).

Writes ``DIR/benchmark_scaling.json`` and ``DIR/benchmark_scaling.<format>`` (``--format png|pdf|svg``);
:func:`measure` is what ``benchmark_speed.py`` calls.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from _common import (
    DOUBLE_COLUMN,
    add_format_argument,
    benchmark_case,
    save_figure_as,
    setup_matplotlib,
    slope,
    ticks_at,
    timed_run,
)

from shearband.run import files
from shearband.run.directory import run_case
from shearband.run.simulation import Simulation
from shearband.solvers.registry import default_stepper

CELLS = [200, 400, 800, 1600, 3200, 6400, 12800]


def step_cost(cells: list[int], strain: float) -> dict[str, object]:
    """Time per accepted step of the default native stepper at each N."""
    stepper = default_stepper("native")
    print(f"per step: native {stepper}, strain {strain:g}", flush=True)
    Simulation(benchmark_case(min(cells), strain / 10, every=strain / 10)).run_in_memory()  # warm-up
    rows = []
    for n in cells:
        best = None
        for _ in range(3 if n <= 800 else 1):
            _, state, wall = timed_run(Simulation(benchmark_case(n, strain, every=strain)))
            best = wall if best is None else min(best, wall)
        steps = state.steps
        rows.append({"cells": n, "steps": steps, "wall_time": best, "time_per_step": best / steps})
        print(f"  N = {n:5d}: {steps:4d} steps, {best:7.3f} s, {1e3 * best / steps:7.3f} ms/step", flush=True)
    big = [r for r in rows if r["cells"] >= 800]
    fitted = slope([r["cells"] for r in big], [r["time_per_step"] for r in big])
    top = slope([r["cells"] for r in rows[-2:]], [r["time_per_step"] for r in rows[-2:]])
    print(f"  time per step ~ N^{fitted:.2f} over N >= 800 (between the two largest N: N^{top:.2f})")
    return {"stepper": stepper, "strain": strain, "rows": rows, "slope": fitted, "slope_top": top}


def frame_cost(frames: int, out: Path) -> dict[str, object]:
    """Output wall time of each frame of a real run directory with ``frames`` frames."""
    spent: dict[int, float] = {}
    originals = {cls: cls.frame for cls in (files.FieldsTracker, files.HistoryTracker, files.CheckpointTracker)}

    def timed(method):
        def frame(self, frame, state):
            start = time.perf_counter()
            method(self, frame, state)
            spent[frame.index] = spent.get(frame.index, 0.0) + time.perf_counter() - start

        return frame

    strain = 1.0
    case = benchmark_case(200, strain, every=strain / (frames - 1))
    for cls, method in originals.items():
        cls.frame = timed(method)
    try:
        start = time.perf_counter()
        code = run_case(case, out, force=True).exit_code
        wall = time.perf_counter() - start
    finally:
        for cls, method in originals.items():
            cls.frame = method
    if code != 0:
        raise SystemExit(f"the {frames}-frame run ended with exit code {code}")
    per_frame = np.array([spent[k] for k in sorted(spent)])
    tenth = max(1, per_frame.size // 10)
    first, last = float(np.mean(per_frame[1 : tenth + 1])), float(np.mean(per_frame[-tenth:]))
    print(
        f"per frame: {per_frame.size} frames at N = 200 in {wall:.1f} s; output {1e3 * first:.2f} ms/frame "
        f"over the first tenth, {1e3 * last:.2f} ms/frame over the last: ratio {last / first:.2f}",
        flush=True,
    )
    return {
        "frames": int(per_frame.size),
        "wall_time": wall,
        "per_frame": per_frame.tolist(),
        "first_tenth": first,
        "last_tenth": last,
        "ratio": last / first,
    }


def measure(out: Path, quick: bool = False, strain: float = 0.05, frames: int | None = None) -> dict[str, object]:
    cells = [n for n in CELLS if n <= (3200 if quick else 12800)]
    return {
        "step": step_cost(cells, strain),
        "frame": frame_cost(frames or (500 if quick else 2000), out / "frames_run"),
    }


def plot(data: dict[str, object], path: Path) -> None:
    """The two measurements side by side, saved as ``path`` (its suffix is the format)."""
    plt = setup_matplotlib()
    fig, axes = plt.subplots(1, 2, figsize=(DOUBLE_COLUMN, 2.8), layout="constrained")
    rows = data["step"]["rows"]
    n = np.array([r["cells"] for r in rows], float)
    per_step = np.array([r["time_per_step"] for r in rows])
    axes[0].loglog(
        n,
        1e3 * per_step,
        "o-",
        label=f"native {data['step']['stepper']}\n(slope {data['step']['slope']:.2f}, N >= 800)",
    )
    axes[0].loglog(n, 1e3 * per_step[-1] * n / n[-1], "k:", lw=1, label="O(N)")
    ticks_at(axes[0].xaxis, n)
    axes[0].set_xlabel("cells N")
    axes[0].set_ylabel("wall time per accepted step (ms)")
    axes[0].set_title("(a) per step", loc="left")
    axes[0].grid(True, which="major", alpha=0.3)
    axes[0].legend(loc="upper center", bbox_to_anchor=(0.5, -0.24), ncol=2)
    per_frame = 1e3 * np.array(data["frame"]["per_frame"])
    axes[1].plot(np.arange(per_frame.size), per_frame, ".", ms=1.0, alpha=0.4, color="0.4", label="one frame")
    axes[1].axhline(1e3 * data["frame"]["first_tenth"], color="C1", lw=1.2, label="mean, first tenth")
    axes[1].axhline(1e3 * data["frame"]["last_tenth"], color="C2", lw=1.2, ls="--", label="mean, last tenth")
    axes[1].set_ylim(0, 4 * 1e3 * max(data["frame"]["first_tenth"], data["frame"]["last_tenth"]))
    axes[1].set_xlabel("frame index")
    axes[1].set_ylabel("output wall time per frame (ms)")
    axes[1].set_title(f"(b) per frame, N = 200, {per_frame.size} frames", loc="left")
    axes[1].legend(loc="upper center", bbox_to_anchor=(0.5, -0.24), ncol=3, markerscale=6)
    save_figure_as(fig, path)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--quick", action="store_true", help="N up to 3200, 500 frames")
    parser.add_argument("--strain", type=float, default=0.05)
    parser.add_argument("--frames", type=int)
    add_format_argument(parser)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = measure(args.out, args.quick, args.strain, args.frames)
    (args.out / "benchmark_scaling.json").write_text(json.dumps(data, indent=1))
    plot(data, args.out / f"benchmark_scaling.{args.format}")


if __name__ == "__main__":
    main()
