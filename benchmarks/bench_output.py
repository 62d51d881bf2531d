"""Output per frame: what a frame's files cost, and that the cost does not grow with the frame count.

The benchmark scene at N = 200 (``--full``: also 3200) to strain 0.5 with 50
and 200 frames, each run through the public interface in memory
(``shearband.run_case(case)``) and into a run directory
(``run_case(case, out=DIR)``: ``fields.nc``, the VTU series, ``history.csv``,
checkpoints, the summary), side by side.  A frame's files cost
``(directory - memory) / frames``; constant output cost per frame is a ratio
of about 1 between 200 and 50 frames.
"""

from __future__ import annotations

import harness
import pytest

import shearband


def pytest_generate_tests(metafunc):
    if "out_cells" in metafunc.fixturenames:
        cells = [200, 3200] if metafunc.config.getoption("--full") else [200]
        metafunc.parametrize("out_cells", cells, ids=[f"N{n}" for n in cells])


@pytest.mark.parametrize("frames", [50, 200])
def bench_output_per_frame(benchmark, record, scene, tmp_path, out_cells, frames):
    case = scene(out_cells, 0.5, every=0.5 / frames)
    shearband.run_case(scene(20, 0.1))
    memory, _ = harness.pedantic(benchmark, lambda: shearband.run_case(case), rounds=2)
    runs = iter(range(100))

    def into_directory() -> float:
        out = tmp_path / f"run{next(runs)}"
        return harness.timed(lambda: shearband.run_case(case, out=out))[1]

    wall = min(into_directory() for _ in range(2))
    record(
        "output",
        f"N={out_cells} frames={frames}",
        {"memory_wall": memory["wall"], "directory_wall": wall, "per_frame": (wall - memory["wall"]) / frames},
    )
