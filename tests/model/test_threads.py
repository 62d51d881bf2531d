"""The chooser between the kernel's cells on one thread and on numba's threads.

Problem: :class:`FasterOf` is fed wall times and must run the cheaper
variant, keep trying the other so that it follows a change of load, probe
less often while the other keeps losing, and drop each variant's first
timing (it pays for starting the threads).  Small layers and one-thread
machines never try threads.  The timings here are made up, so each check
is exact.
"""

from __future__ import annotations

from shearband.model.threads import MIN_PARALLEL_CELLS, FasterOf, Serial, chooser_for


def drive(chooser: FasterOf, cost: dict[int, float], calls: int) -> list[int]:
    """Run ``calls`` picks with the made-up cost of each variant; the variants picked."""
    picked = []
    for _ in range(calls):
        v = chooser.pick()
        chooser.record(v, cost[v])
        picked.append(v)
    return picked


def test_the_cheaper_variant_runs_and_the_other_is_probed():
    c = FasterOf(probe_every=8, longest=8)
    picked = drive(c, {0: 2.0, 1: 1.0}, 400)
    assert picked[:4] == [0, 0, 1, 1]  # two timings of each first
    assert c.choice == 1 and picked[4:].count(0) == len(picked[4:]) // 8


def test_a_probe_that_loses_doubles_the_interval_up_to_the_longest():
    c = FasterOf(probe_every=4, longest=32)
    picked = drive(c, {0: 1.0, 1: 3.0}, 2000)
    probes = [i for i, v in enumerate(picked) if v == 1][2:]
    gaps = [b - a for a, b in zip(probes, probes[1:])]
    assert gaps[:3] == [8, 16, 32] and set(gaps[3:]) == {32}


def test_the_choice_follows_a_change_of_load():
    c = FasterOf(probe_every=4, longest=16)
    drive(c, {0: 2.0, 1: 1.0}, 100)
    assert c.choice == 1
    drive(c, {0: 2.0, 1: 6.0}, 100)  # the other core got busy: threads now cost more
    assert c.choice == 0
    drive(c, {0: 2.0, 1: 1.0}, 200)
    assert c.choice == 1


def test_the_first_timing_of_each_variant_is_dropped():
    c = FasterOf()
    c.record(1, 100.0)  # starting the threads
    c.record(1, 1.0)
    c.record(0, 50.0)
    c.record(0, 2.0)
    assert c.cost == [2.0, 1.0] and c.choice == 1


def test_one_slow_call_does_not_turn_the_choice():
    """A call that lost its core (ten times the others) is left out of the cost, and the choice stays;
    slow calls that keep coming (a busy machine) count."""
    c = FasterOf(probe_every=8, longest=8)
    drive(c, {0: 2.0, 1: 1.0}, 40)
    assert c.choice == 1
    c.record(1, 10.0)
    assert c.choice == 1 and c.cost[1] == 1.0
    for _ in range(3):
        c.record(1, 10.0)
    assert c.choice == 0


def test_small_layers_and_single_threads_stay_serial():
    assert isinstance(chooser_for(MIN_PARALLEL_CELLS - 1, 4), Serial)
    assert isinstance(chooser_for(4 * MIN_PARALLEL_CELLS, 1), Serial)
    assert isinstance(chooser_for(MIN_PARALLEL_CELLS, 2), FasterOf)
    s = Serial()
    assert [s.pick() for _ in range(5)] == [0] * 5


def test_a_sweep_worker_s_share_of_the_cores_reaches_the_chooser():
    """``limit_kernel_threads(1)`` (a pool worker of a sweep with as many workers as cores) leaves
    the kernel one thread, and a large layer's chooser then never tries threads (run in a child
    process: the limit holds for the rest of the process)."""
    import subprocess
    import sys

    code = (
        "from shearband.model.threads import limit_kernel_threads, Serial\n"
        "from shearband.model import kernel\n"
        "from shearband.model.grid import Grid\n"
        "from shearband.model.layer import LayerModel\n"
        "from shearband.model.loading import ElasticLoading\n"
        "from shearband.physics.params import make_parameters\n"
        "before = kernel.threads()\n"
        "limit_kernel_threads(1)\n"
        "m = LayerModel(make_parameters('sand', 'off'), Grid(50.0, 1000), ElasticLoading(1e-3, 100.0))\n"
        "print(before, kernel.threads(), type(m.threads[True]).__name__)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[1:] == ["1", "Serial"] and int(out[0]) >= 1
