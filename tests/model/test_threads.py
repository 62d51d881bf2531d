"""``numerics.threads``: how many threads the kernel's cell pass shares a layer's cells among.

Problem: the setting is ``"auto"`` (one thread below
:data:`~shearband.model.kernel.AUTO_THREAD_CELLS` cells, from there on the
available threads whose cores are idle at set-up) or a number, clipped to the threads numba has and to a sweep
worker's share (:func:`~shearband.model.kernel.limit_kernel_threads`); it is
resolved once, when the model is set up, and a run on one thread never calls
(so never compiles) the threaded variant.  The numbers do not depend on it
(``tests/model/test_kernel.py``).
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from shearband.case.validation import case_from_dict
from shearband.errors import InputError
from shearband.model import kernel
from shearband.model.grid import Grid
from shearband.model.layer import LayerModel
from shearband.model.loading import ElasticLoading
from shearband.physics import cell
from shearband.physics.params import make_parameters

SAND = make_parameters("sand", "off")
LOADING = {"q": 1e-3, "strain": 0.01}


def layer(cells: int, threads: int | str = "auto") -> LayerModel:
    return LayerModel(SAND, Grid(50.0, cells), ElasticLoading(1e-3, 100.0), threads=threads)


@pytest.fixture
def unlimited(monkeypatch):
    """No sweep-worker limit in this process for the test (and none left after it), on a machine
    whose cores are idle (the load average is that of the test's machine otherwise)."""
    monkeypatch.setattr(kernel, "_limit", None)
    monkeypatch.setattr(kernel.os, "getloadavg", lambda: (0.0, 0.0, 0.0))


def test_auto_is_one_thread_for_small_layers_and_every_idle_thread_for_large(unlimited):
    available = kernel.available_threads()
    assert layer(kernel.AUTO_THREAD_CELLS - 1).threads == 1
    assert layer(kernel.AUTO_THREAD_CELLS).threads == min(available, kernel.idle_cores())
    assert kernel.idle_cores() == len(os.sched_getaffinity(0))


def test_auto_leaves_busy_cores_alone(unlimited, monkeypatch):
    """Beside other processes that keep the cores busy, a large layer's "auto" is one thread (a
    thread waiting for a core costs the pass more than it saves); a number is taken as asked."""
    cores = len(os.sched_getaffinity(0))
    monkeypatch.setattr(kernel.os, "getloadavg", lambda: (3.0 * cores, 0.0, 0.0))
    assert kernel.idle_cores() == 1
    assert layer(4 * kernel.AUTO_THREAD_CELLS).threads == 1
    assert layer(16, 2).threads == min(2, kernel.available_threads())
    monkeypatch.setattr(kernel.os, "getloadavg", lambda: (cores - 1.0, 0.0, 0.0))
    assert kernel.idle_cores() == 1


def test_a_number_is_clipped_to_the_available_threads(unlimited):
    available = kernel.available_threads()
    assert layer(16, 1).threads == 1
    assert layer(16, 10**4).threads == available
    if available >= 2:
        assert layer(16, 2).threads == 2  # even on a small layer, when asked for


def test_a_worker_s_share_limits_auto_and_numbers(unlimited):
    kernel.limit_kernel_threads(1)
    assert layer(4 * kernel.AUTO_THREAD_CELLS).threads == 1
    assert layer(16, 8).threads == 1
    kernel.limit_kernel_threads(0)  # at least one
    assert kernel.available_threads() == 1


@pytest.mark.parametrize("bad", [0, -1, True, 1.5, "two", "AUTO"])
def test_bad_threads_setting_is_refused_by_the_model(bad):
    with pytest.raises(ValueError, match="threads must be 'auto' or an integer >= 1"):
        layer(16, bad)


@pytest.mark.parametrize("given, resolved", [(None, 1), ("auto", 1), (1, 1)])
def test_the_key_reaches_the_model_and_the_summary(given, resolved, unlimited):
    from shearband.run.simulation import Simulation
    from shearband.run.summary import summary

    numerics = {} if given is None else {"threads": given}
    case = case_from_dict({"layer": {"width": 10.0, "cells": 8}, "loading": LOADING, "numerics": numerics})
    assert case.numerics.threads == ("auto" if given is None else given)
    sim = Simulation(case)
    assert sim.model.threads == resolved
    out = summary(case, sim, sim.initial_state(), {"status": "finished"}, 0.0, 0)
    assert out["run"]["threads"] == resolved


@pytest.mark.parametrize("bad", [0, -2, True, 1.5, "two", [2]])
def test_a_bad_threads_key_is_one_line_naming_the_key(bad):
    with pytest.raises(InputError) as err:
        case_from_dict({"loading": LOADING, "numerics": {"threads": bad}})
    text = str(err.value)
    assert "numerics.threads" in text and "\n" not in text
    assert isinstance(bad, list) or "auto" in text


def test_a_run_on_one_thread_never_calls_the_threaded_variant(monkeypatch, tmp_path):
    """A whole run (frames, trackers, summary) of a small layer on one thread: the threaded entry
    point is never called, so numba never compiles it."""
    from shearband.run.directory import run_case

    def refuse(*args, **kwargs):
        raise AssertionError("the threaded cell pass was called")

    monkeypatch.setattr(kernel, "cell_pass_threaded", refuse)
    monkeypatch.setattr(cell, "cell_pass_threaded", refuse)
    case = case_from_dict({"layer": {"width": 10.0, "cells": 16}, "loading": LOADING, "numerics": {"threads": 1}})
    outcome = run_case(case, tmp_path / "run")
    assert outcome.status == "finished", outcome


def test_threads_above_one_run_the_threaded_variant(unlimited):
    if kernel.available_threads() < 2:
        pytest.skip("numba has one thread here")
    m = layer(64, 2)
    u = np.append(np.full(64, 0.12), 0.5)
    calls = []
    passes, fields = kernel.cell_pass_threaded, cell.cell_pass_threaded

    def counted(original):
        def call(*args):
            calls.append(original.__name__)
            return original(*args)

        return call

    kernel.cell_pass_threaded, cell.cell_pass_threaded = counted(passes), counted(fields)
    try:
        m.rate(u, 0.0)
        m.flow(0.5, u[:-1])
    finally:
        kernel.cell_pass_threaded, cell.cell_pass_threaded = passes, fields
    assert calls == ["cell_pass_threaded", "cell_pass_threaded"]


@pytest.mark.system
def test_a_sweep_worker_s_share_of_the_cores_reaches_the_model():
    """A pool worker of a sweep with as many workers as cores (``worker_init(threads=1)``) sets its
    layers up on one thread, whatever they ask (in a child process: the limit holds for the rest
    of the process)."""
    code = (
        "import os\n"
        "from shearband.sweep.point import worker_init\n"
        "from shearband.model.grid import Grid\n"
        "from shearband.model.layer import LayerModel\n"
        "from shearband.model.loading import ElasticLoading\n"
        "from shearband.physics.params import make_parameters\n"
        "big = lambda: LayerModel(make_parameters('sand', 'off'), Grid(50.0, 4000), ElasticLoading(1e-3, 100.0), "
        "threads=2)\n"
        "before = big().threads\n"
        "worker_init(os.getppid(), (), 1)\n"
        "print(before, big().threads)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out[1] == "1" and out[0] == str(min(2, kernel.available_threads()))
