"""Integrate the benchmark scene in memory with the shearband found on ``sys.path``; print JSON.

    PYTHONPATH=TREE python benchmarks/peers/integrate.py CELLS STRAIN [NUMERICS_JSON]

Run with ``PYTHONPATH`` set to a checkout, it times that checkout's code: the
baseline benchmark runs it for two trees side by side.  Prints
``{"wall", "cpu", "steps", "module"}`` (``module``: where shearband came from).
"""

from __future__ import annotations

import json
import sys
import time

import shearband
from shearband.run.simulation import Simulation

SCENE = "cases/benchmark_scene.toml"


def main() -> None:
    cells, strain = int(sys.argv[1]), float(sys.argv[2])
    numerics = json.loads(sys.argv[3]) if len(sys.argv) > 3 else {}
    sets = [f"layer.cells={cells}", f"loading.strain={strain!r}"]
    sets += [f"numerics.{k}={json.dumps(v)}" for k, v in numerics.items()]
    Simulation(shearband.load_case(SCENE, ["layer.cells=20", "loading.strain=0.1"])).run_in_memory()  # the kernel
    sim = Simulation(shearband.load_case(SCENE, sets))
    states: list = []
    cpu, wall = time.process_time(), time.perf_counter()
    sim.run_in_memory(states.append)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    print(json.dumps({"wall": wall, "cpu": cpu, "steps": states[-1].steps, "module": shearband.__file__}))


if __name__ == "__main__":
    main()
