"""The loop's side of the trackers: a read-only context, one sample per step, signals by type,
a model of its own per segment, checkpoints that take the trackers' state when they write."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, write_case

from shearband.case.validation import case_from_dict, load_case
from shearband.model.layer import LayerModel
from shearband.run.band import BandTracker
from shearband.run.context import EndSegment
from shearband.run.directory import run_case
from shearband.run.simulation import Simulation
from shearband.run.steady import SteadyTracker
from shearband.run.trackers import FrameCollector, Tracker

TINY = {
    "layer": {"width": 20.0, "cells": 16},
    "loading": {"q": 1e-3, "strain": 0.01},
    "initial": {"chi": 0.1, "perturbation": 0.05},
    "output": {"every": 0.002},
}
#: TINY stepped up in rate at 0.004 and tapped from 0.006.
STEPPED = {
    **TINY,
    "loading": {**TINY["loading"], "schedule": [{"strain": 0.004, "q": 3e-3}]},
    "tapping": {"schedule": [{"strain": 0.006, "preset": "on"}]},
}


class Reader(Tracker):
    """Reads q of every sample (as a band tracker does) and keeps what it saw."""

    def __init__(self) -> None:
        self.samples = 0
        self.context = None
        self.first_sample = None

    def start(self, context, sample, first):
        self.context, self.first_sample = context, sample
        return None

    def step(self, sample):
        self.samples += 1
        assert sample.q.shape == sample.chi.shape
        return None


def test_the_context_and_the_samples_cannot_be_written(tmp_path: Path) -> None:
    """Assigning to the context raises, and no array a tracker is handed can be written through:
    the state, q, the volume, the initial volume, a frame's fields."""
    reader, frames = Reader(), FrameCollector()
    Simulation(case_from_dict(TINY)).run([reader, frames])
    context, sample = reader.context, reader.first_sample
    with pytest.raises(dataclasses.FrozenInstanceError):
        context.times = ()  # type: ignore[misc]
    assert isinstance(context.times, tuple) and isinstance(context.frame_segments, tuple)
    for array in (sample.state.u, sample.chi, sample.q, sample.v, context.v_initial, frames.frames[-1].fields["chi"]):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
    for value in sample.state.history.values():
        if isinstance(value, np.ndarray):
            with pytest.raises(ValueError, match="read-only"):
                value[...] = 0.0
    with pytest.raises(TypeError):
        sample.state.history["F"] = None  # type: ignore[index]
    assert not hasattr(context, "model") and not hasattr(sample, "model")
    with pytest.raises(ValueError, match="read-only"):  # a script's on_step sees the same
        Simulation(case_from_dict(TINY)).run_in_memory(lambda st: st.u.__setitem__(0, 1.0))


def test_q_is_computed_once_per_sample_however_many_trackers_read_it(monkeypatch) -> None:
    """A band and a steady tracker, or each twice and a reader of q: the model's rates are
    evaluated as often either way, at most once per sample (steps, frames, start and end)."""
    calls = {"n": 0}
    original = LayerModel.rates

    def counting(self, s, chi):
        calls["n"] += 1
        return original(self, s, chi)

    monkeypatch.setattr(LayerModel, "rates", counting)
    pair = [BandTracker(), SteadyTracker()]
    Simulation(case_from_dict(TINY)).run(pair)
    alone = calls["n"]
    calls["n"] = 0
    many = [BandTracker(), BandTracker(), SteadyTracker(), SteadyTracker(), Reader()]
    result = Simulation(case_from_dict(TINY)).run(many)
    frames = len(Simulation(case_from_dict(TINY)).times)
    assert result.finished and result.state.steps < alone <= result.state.steps + frames + 2
    assert calls["n"] == alone
    assert many[0].summary() == many[1].summary() == pair[0].summary()
    assert many[2].summary() == many[3].summary() == pair[1].summary()


class EndAt(Tracker):
    """Returns ``EndSegment(segment)`` after frame ``frame``: any tracker may, the loop knows the type."""

    def __init__(self, frame: int, segment: int):
        self.at, self.segment = frame, segment

    def frame(self, frame, sample):
        return EndSegment(self.segment) if frame.index == self.at else None


def test_a_tracker_ends_the_run_by_ending_the_last_segment() -> None:
    frames = FrameCollector()
    result = Simulation(case_from_dict(TINY)).run([EndAt(2, 0), frames])
    assert result.finished and [f.index for f in frames.frames] == [0, 1, 2]


def test_a_tracker_ends_a_segment_and_the_next_one_is_integrated() -> None:
    """Segment 0 ended after frame 1: the frames to the step carry frame 1's state unchanged;
    segment 1 is integrated from there. A signal for a segment other than the next
    interval's does nothing."""
    sim = Simulation(case_from_dict(STEPPED))
    frames = FrameCollector()
    result = sim.run([EndAt(1, 0), EndAt(3, 0), frames])
    assert result.finished
    step = sim.strains.index(0.004)
    chis = [f.fields["chi"] for f in frames.frames]
    assert all(np.array_equal(chis[k], chis[1]) for k in range(1, step + 1))
    assert [f.time for f in frames.frames] == sim.times
    assert not np.array_equal(chis[step + 1], chis[step])
    plain, ignored = FrameCollector(), FrameCollector()
    Simulation(case_from_dict(STEPPED)).run([plain])
    Simulation(case_from_dict(STEPPED)).run([EndAt(1, 2), ignored])  # (after frame 1 comes segment 0)
    assert len(ignored.frames) == len(plain.frames) == len(sim.times)
    assert all(np.array_equal(a.fields["chi"], b.fields["chi"]) for a, b in zip(ignored.frames, plain.frames))


def test_each_segment_has_a_model_of_its_own_never_changed() -> None:
    """The model of each segment is a new object with that segment's q_b and parameters; the
    models left behind keep theirs, and the run's evaluations are counted over all of them."""
    sim = Simulation(case_from_dict(STEPPED))
    seen: dict[int, tuple[LayerModel, float, object]] = {}

    class Watch(Tracker):
        def step(self, sample):
            seen.setdefault(sim.segment, (sim.model, sim.model.q_b, sim.model.params))

    assert sim.run([Watch()]).finished
    segments = sim.schedule.segments
    assert sorted(seen) == [s.index for s in segments]
    models = [seen[k][0] for k in sorted(seen)]
    assert len({id(m) for m in models}) == len(models)
    for seg, model in zip(segments, models):
        assert (model.q_b, model.params) == (seg.q_b, seg.params) == seen[seg.index][1:]
    counts = sim.evaluations()
    assert counts["rate_evaluations"] == sum(m.rate_evaluations for m in models) > 0


class Counted(Tracker):
    """A tracker with a state to checkpoint; counts how often it is asked for it."""

    name = "counted"

    def __init__(self) -> None:
        self.asked = 0

    def state_arrays(self):
        self.asked += 1
        return {"asked": float(self.asked)}


def test_the_checkpoint_takes_tracker_state_when_it_writes_not_every_step(tmp_path: Path, monkeypatch) -> None:
    """Over a run of hundreds of steps, the trackers' state is taken at each frame and at each
    checkpoint written, never once per step."""
    monkeypatch.setattr(os, "fsync", lambda fd: None)
    from shearband.run import directory

    counted = Counted()
    original = directory.RunDirectory.analysis_trackers
    monkeypatch.setattr(directory.RunDirectory, "analysis_trackers", lambda self: [*original(self), counted])
    saves = []
    from shearband.run import files

    real_save = files.save_checkpoint
    monkeypatch.setattr(files, "save_checkpoint", lambda *a, **k: (saves.append(a[6]), real_save(*a, **k)))
    case = load_case(write_case(tmp_path, SMALL.replace("[output]", "[numerics]\ndt_max = 0.02\n\n[output]")))
    outcome = run_case(case, tmp_path / "run")
    assert outcome.status == "finished"
    steps = outcome.final_state.steps
    frames = outcome.n_frames
    assert steps > 10 * frames
    assert counted.asked <= frames + len(saves)
    written = [arrays.get("counted.asked") for arrays in saves]
    assert written[-1] == counted.asked  # the last checkpoint holds the state at its writing
