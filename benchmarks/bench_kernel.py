"""The kernel: the cost of one evaluation, and goal 4, the integration against its time in the kernel.

**Cost per evaluation** (``kernel`` records, a table in docs/performance.md):
``LayerModel.rate`` and ``rate_and_jacobian`` of the benchmark scene's model
on a banded state (``chi = 0.08 + 0.12 exp(-(y - 25)^2 / 8)`` at ``s = 0.46``,
every cell flowing), with the compiled kernel, at N = 200 and 3200 (``--full``: 200, 800, 3200, 12800);
pytest-benchmark calibrates the rounds.

**Goal 4** (``kernel_share``): the default numerics on the scene at N = 200 to
strain 2 and N = 800 to strain 0.5 (``--full``: N = 3200 to strain 1) in
memory, with every call of the compiled kernel (``shearband.model.kernel
.layer_kernel``) and every bordered factorization and solve (the ``__init__``
and ``solve`` of the classes with a ``solve`` in ``shearband.model.bordered``
and ``shearband.solvers.rosenbrock``) timed on the wall clock, the outermost
call only; the model's ``rate`` and ``rate_and_jacobian`` methods (the kernel
and the Python around it) are timed apart.  Verdict: the integration at most
3x the kernel and solves at N = 200, 1.5x above.
"""

from __future__ import annotations

import functools
import importlib
import time
import types

import harness
import numpy as np
import pytest

from shearband.run.simulation import Simulation

KERNELS = ("compiled",)
CALLS = ("rate", "rate_and_jacobian")


def pytest_generate_tests(metafunc):
    full = bool(metafunc.config.getoption("--full"))
    if "cells" in metafunc.fixturenames:
        cells = [200, 800, 3200, 12800] if full else [200, 3200]
        metafunc.parametrize("cells", cells, ids=[f"N{n}" for n in cells])
    if "share_scene" in metafunc.fixturenames:
        scenes = [(200, 2.0), (3200, 1.0)] if full else [(200, 2.0), (800, 0.5)]
        metafunc.parametrize("share_scene", scenes, ids=[f"N{n}-strain{e:g}" for n, e in scenes])


def banded_state(sim: Simulation) -> np.ndarray:
    y = sim.grid.centres
    return np.append(0.08 + 0.12 * np.exp(-((y - 25.0) ** 2) / 8.0), 0.46)


@pytest.mark.parametrize("call", CALLS)
@pytest.mark.parametrize("kernel", KERNELS)
def bench_kernel(benchmark, record, scene, cells, kernel, call):
    sim = Simulation(scene(cells, 0.1, {"kernel": kernel}))
    u = banded_state(sim)
    fn = getattr(sim.model, call)
    fn(u, 0.0)  # compiled (or its cache loaded) before the timing
    benchmark.group = f"kernel N={cells}"
    benchmark(fn, u, 0.0)
    stats = benchmark.stats.stats if benchmark.stats is not None else None
    if stats is not None:
        record(
            "kernel", f"N={cells} {kernel} {call}", {"min": stats.min, "median": stats.median, "rounds": stats.rounds}
        )


class KernelClock:
    """Wall time spent inside the wrapped callables, counting only the outermost of nested calls."""

    def __init__(self) -> None:
        self.total = 0.0
        self.calls = 0
        self.by_kind: dict[str, float] = {}
        self.depth = 0
        self.undo: list[tuple[object, str, object]] = []

    def wrap(self, owner: object, name: str, kind: str) -> None:
        original = getattr(owner, name)

        @functools.wraps(original)
        def timed(*args, **kwargs):
            if self.depth:
                return original(*args, **kwargs)
            self.depth += 1
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                spent = time.perf_counter() - start
                self.total += spent
                self.by_kind[kind] = self.by_kind.get(kind, 0.0) + spent
                self.calls += 1
                self.depth -= 1

        instance = not isinstance(owner, (type, types.ModuleType))
        self.undo.append((owner, name, None if instance else original))
        setattr(owner, name, timed)

    def restore(self) -> None:
        for owner, name, saved in reversed(self.undo):
            if saved is None:
                delattr(owner, name)  # an instance attribute over its class's method
            else:
                setattr(owner, name, saved)


def solver_classes() -> list[type]:
    """The classes that factor and solve the bordered systems (wherever the solvers keep them)."""
    found = []
    for module in ("shearband.model.bordered", "shearband.solvers.rosenbrock"):
        for value in vars(importlib.import_module(module)).values():
            if isinstance(value, type) and "solve" in vars(value) and value.__module__ == module:
                found.append(value)
    return found


#: the compiled kernel's entry point, called by the layer model through its module
KERNEL_ENTRY = ("shearband.model.kernel", "layer_kernel")


def bench_kernel_share(benchmark, record, scene, share_scene):
    cells, strain = share_scene
    Simulation(scene(20, 0.1)).run_in_memory()  # the kernel's cache loaded before the timing
    module = importlib.import_module(KERNEL_ENTRY[0])
    rounds: list[tuple[float, KernelClock, KernelClock]] = []

    def once() -> None:
        sim = Simulation(scene(cells, strain))
        inside, methods = KernelClock(), KernelClock()
        inside.wrap(module, KERNEL_ENTRY[1], "compiled kernel")
        for cls in solver_classes():
            inside.wrap(cls, "__init__", "factor and solve")
            inside.wrap(cls, "solve", "factor and solve")
        for name in CALLS:
            methods.wrap(sim.model, name, "rate and Jacobian methods")
        start = time.perf_counter()
        try:
            sim.run_in_memory()
        finally:
            methods.restore()
            inside.restore()
        rounds.append((time.perf_counter() - start, inside, methods))

    numbers, _ = harness.pedantic(benchmark, once, rounds=3 if cells <= 800 else 1)
    wall, inside, methods = min(rounds, key=lambda r: r[0])  # the quietest round
    record(
        "kernel_share",
        f"N={cells},strain={strain:g}",
        {
            **numbers,
            "wall": wall,
            "kernel_wall": inside.total,
            "calls": inside.calls,
            **inside.by_kind,
            **methods.by_kind,
        },
    )
