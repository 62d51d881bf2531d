"""The simulation loop as a library: its result object, its floating-point policy, its frame schedule.

* :meth:`Simulation.run` returns a :class:`RunResult` (final state, status,
  reason, statistics) and sets no attribute on the simulation;
* the loop applies the command line's floating-point policy itself, so a
  script running under numpy's default (or any) error state sees the same;
* :func:`frame_strains` is the old quadratic merge, in O(n log n), and
  refuses more frames than a run may write before building any list;
* a wall-time limit counts from the simulation's set-up, not from the loop.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pytest

from shearband.case.schema import MAX_FRAMES
from shearband.case.validation import case_from_dict
from shearband.errors import SolverStopped
from shearband.run import simulation
from shearband.run.frames import frame_strains
from shearband.run.outcome import RunResult
from shearband.run.simulation import Simulation
from shearband.run.trackers import Tracker, WallTimeLimit

TINY = {
    "layer": {"width": 20.0, "cells": 16},
    "loading": {"q": 1e-3, "strain": 0.01},
    "initial": {"chi": 0.1, "perturbation": 0.05},
}


class Recorder(Tracker):
    """Records numpy's error state and the warning filters seen at each step, and the finish status."""

    def __init__(self, stop_at: int | None = None):
        self.errstates: list[dict[str, str]] = []
        self.filters: list[str | None] = []
        self.finished: dict | None = None
        self.stop_at = stop_at

    def step(self, sample):
        self.errstates.append(np.geterr())
        self.filters.append(next((f[0] for f in warnings.filters if f[2] is RuntimeWarning), None))
        if self.stop_at is not None and sample.state.steps >= self.stop_at:
            raise SolverStopped("test stop", f"at step {sample.state.steps}")

    def finish(self, sample, status):
        self.finished = dict(status)


def test_run_returns_a_result_and_sets_no_attribute():
    """A finished run: a frozen RunResult with the final state at the last frame's time and the
    statistics; the simulation's attributes are those set by ``__init__``."""
    sim = Simulation(case_from_dict(TINY))
    before = dict(vars(sim))
    result = sim.run([])
    assert isinstance(result, RunResult) and result.finished
    assert result.as_status() == {"status": "finished"}
    assert result.state.t == sim.times[-1]
    assert result.stats == {
        "steps": result.state.steps,
        "rejected_steps": result.state.rejected,
        "newton_iterations": result.state.newton_iterations,
    }
    assert result.state.steps > 0 and result.stop is None and not result.bad_frame
    assert vars(sim).keys() == before.keys()
    with pytest.raises(AttributeError):
        result.status = "stopped"  # type: ignore[misc]


def test_a_stop_is_in_the_result_and_the_trackers_finish_with_it():
    """A tracker's SolverStopped: status 'stopped' with reason and detail, the stop kept, the state
    where it stopped; every tracker's finish sees the same status."""
    recorder = Recorder(stop_at=3)
    result = Simulation(case_from_dict(TINY)).run([recorder])
    assert (result.status, result.reason, result.detail) == ("stopped", "test stop", "at step 3")
    assert isinstance(result.stop, SolverStopped) and result.state.steps == 3
    assert (
        recorder.finished == result.as_status() == {"status": "stopped", "reason": "test stop", "detail": "at step 3"}
    )


@pytest.mark.parametrize("caller", ["ignore", "warn"])
def test_the_floating_point_policy_is_the_simulations(caller):
    """Called from a script under numpy's default error state (or with everything ignored), the loop
    still raises on overflow, division by zero and invalid operations (underflow ignored) and turns
    RuntimeWarnings into errors, as the command line does; the caller's state is restored after."""
    recorder = Recorder()
    with np.errstate(all=caller), warnings.catch_warnings():
        warnings.simplefilter("default")
        sim = Simulation(case_from_dict(TINY))
        result = sim.run([recorder])
        assert np.geterr()["over"] == caller  # restored
        assert result.finished and recorder.errstates
        for state in recorder.errstates:
            assert (state["over"], state["divide"], state["invalid"], state["under"]) == (
                "raise",
                "raise",
                "raise",
                "ignore",
            )
        assert set(recorder.filters) == {"error"}
        seen: list[str] = []  # advance, an entry point of its own, applies it too
        sim.advance(sim.initial_state(), 1, lambda st: seen.append(np.geterr()["over"]))
        assert seen and set(seen) == {"raise"}


def old_frame_strains(strain: float, every: float, extra: tuple[float, ...] = ()) -> list[float]:
    """The quadratic merge the schedule was written as first (the reference)."""
    count = int(math.floor(strain / every * (1.0 + 1e-12)))
    values = [k * every for k in range(count + 1)]
    if strain - values[-1] > 1e-9 * every:
        values.append(strain)
    else:
        values[-1] = strain
    for e in extra:
        k = min(range(len(values)), key=lambda i: abs(values[i] - e))
        if k > 0 and abs(values[k] - e) <= 1e-9 * every:
            values[k] = e
        else:
            values.append(e)
    return sorted(values)


def test_frame_strains_match_the_quadratic_merge(rng):
    """Random schedules, with extras on, next to and between regular frames and near each other."""
    for _ in range(300):
        every = float(rng.choice([0.1, 0.02, 1.0 / 3.0, 0.7]))
        strain = every * float(rng.integers(1, 30)) + float(rng.choice([0.0, 1e-12, 0.3 * every]))
        k = rng.integers(0, 40, size=int(rng.integers(0, 12)))
        near = k * every + rng.choice([0.0, 1e-11, -1e-11, 0.5 * every, 1e-3], size=k.size) * every
        pairs = np.concatenate([near, near + 1e-12 * every])
        extra = tuple(sorted({float(e) for e in pairs if 0.0 < e <= strain}))
        assert frame_strains(strain, every, extra) == old_frame_strains(strain, every, extra)


def test_ninety_thousand_extra_strains_are_scheduled_at_once():
    """90,000 ``output.strains`` (allowed) took minutes in the quadratic merge; now well under a second."""
    extra = tuple(float(e) for e in np.linspace(1e-6, 1.0, 90_000))
    start = time.perf_counter()
    strains = frame_strains(1.0, 0.02, extra)
    assert time.perf_counter() - start < 2.0
    assert len(strains) == 51 + 90_000 - 1  # the extra at strain 1 is the final frame
    assert strains == sorted(strains) and strains[-1] == 1.0


def test_frame_strains_refuse_too_many_frames_before_building_them():
    """More frames than a run may write: refused at once, whatever the list would have cost."""
    start = time.perf_counter()
    with pytest.raises(ValueError, match="more than"):
        frame_strains(1.0, 1e-300)
    with pytest.raises(ValueError, match="more than"):
        frame_strains(1.0, 0.5, tuple(np.linspace(0.1, 1.0, MAX_FRAMES + 1)))
    assert time.perf_counter() - start < 1.0


def test_the_wall_time_limit_counts_from_the_set_up(monkeypatch):
    """A set-up that takes longer than the limit (here a slow frame schedule): the run stops,
    resumable, at its first check (frame 0) instead of running to the end."""
    fast = simulation.frame_strains

    def slow(*args, **kwargs):
        time.sleep(0.4)
        return fast(*args, **kwargs)

    monkeypatch.setattr(simulation, "frame_strains", slow)
    sim = Simulation(case_from_dict(TINY))
    result = sim.run([WallTimeLimit(0.3)])
    assert result.status == "stopped" and result.reason == "wall-time limit"
    assert result.state.steps == 0 and result.state.t == 0.0
