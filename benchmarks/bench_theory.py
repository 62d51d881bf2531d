"""The homogeneous theory per frame: the per-run table against the root search.

A frame's theory at the band's rate (``hom_*_qband``) is read from a table of
the steady state built once per run.  Side by side at 20 rates from 1e-4 to
1e-1 (sand, no tapping): the table's lookup (its first lookups, which build
its pieces unless an earlier benchmark of the session did, timed apart) and the root search of the public
``shearband.steady_state``, per rate.
"""

from __future__ import annotations

import harness
import numpy as np

import shearband
from shearband.physics.params import make_parameters
from shearband.physics.theory_table import steady_table

RATES = np.logspace(-4, -1, 20)


def bench_theory_root_search(benchmark, record):
    numbers, _ = harness.pedantic(benchmark, lambda: shearband.steady_state("sand", "off", RATES), rounds=3)
    record("theory_table", "root search", {**numbers, "per_rate": numbers["wall"] / RATES.size})


def bench_theory_table(benchmark, record):
    table = steady_table(make_parameters("sand", "off"))  # its pieces built here unless a benchmark before did
    _, build, _ = harness.timed(lambda: [table(float(q)) for q in RATES])

    def lookups() -> None:
        for q in RATES:
            table(float(q))

    benchmark(lookups)
    stats = benchmark.stats.stats if benchmark.stats is not None else None
    wall = stats.min if stats is not None else harness.timed(lookups)[1]
    record("theory_table", "table", {"wall": wall, "per_rate": wall / RATES.size, "build": build})
