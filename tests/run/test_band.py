"""Band events of a run: interpolation on synthetic sequences, a real run, and resume."""

from __future__ import annotations

import copy
import io
import math

import numpy as np
import pytest

from shearband.case.validation import case_from_dict
from shearband.errors import SolverStopped
from shearband.run.band import BandEvents, BandTracker, Sample
from shearband.run.simulation import Simulation
from shearband.run.trackers import FrameCollector, Tracker


def feed(events: BandEvents, rows) -> BandEvents:
    for strain, stress, margin, width in rows:
        events.add(Sample(strain, stress, margin, width))
    return events


#: (strain, stress, margin, width): the band appears between 1 and 2, ends between 4 and 5.
SEQUENCE = [
    (0.0, 0.10, -1.0, 0.0),  # nothing flows
    (1.0, 0.50, -0.5, 10.0),  # flowing, contrast < 2
    (2.0, 0.62, 0.5, 3.0),  # band: margin crossed 0 at 1 + 0.5/1.0 = 1.5
    (3.0, 0.58, 0.8, 2.0),  # narrowest
    (4.0, 0.52, 0.2, 4.0),
    (5.0, 0.45, -0.2, 10.0),  # gone: crossed at 4 + 0.2/0.4 = 4.5
    (6.0, 0.44, -0.3, 1.0),  # narrow but not a band: not the narrowest
]


def test_events_are_interpolated_between_the_straddling_steps():
    report = feed(BandEvents(), SEQUENCE).report(length=20.0)
    assert report["peak_stress"] == 0.62 and report["peak_stress_strain"] == 2.0
    assert report["band_start_strain"] == pytest.approx(1.5, rel=1e-15)
    assert report["band_end_strain"] == pytest.approx(4.5, rel=1e-15)
    assert report["band_lifetime_strain"] == pytest.approx(3.0, rel=1e-15)
    assert report["narrowest_band_width"] == 2.0 and report["narrowest_band_strain"] == 3.0
    assert report["narrowest_band_width_over_L"] == pytest.approx(0.1)
    assert report["band_episodes"] == 1


def test_a_band_that_lives_to_the_end_has_no_end():
    report = feed(BandEvents(), SEQUENCE[:4]).report(length=20.0)
    assert report["band_start_strain"] == pytest.approx(1.5)
    assert report["band_end_strain"] is None and report["band_lifetime_strain"] is None


def test_no_band_ever():
    """Uniform flow: no start, no end, no narrowest band; the peak is still reported."""
    rows = [(0.0, 0.1, -1.0, 0.0), (1.0, 0.4, -0.2, 20.0), (2.0, 0.3, -0.1, 20.0)]
    report = feed(BandEvents(), rows).report(length=20.0)
    assert report["band_start_strain"] is None and report["band_end_strain"] is None
    assert report["narrowest_band_width"] is None and report["narrowest"] is None
    assert report["peak_stress"] == 0.4 and report["band_episodes"] == 0


def test_band_from_a_jammed_layer_crosses_midway():
    """From nothing flowing (margin -1) to a band in a jammed bulk (margin 1): midway."""
    report = feed(BandEvents(), [(0.0, 0.1, -1.0, 0.0), (0.2, 0.3, 1.0, 1.0)]).report(1.0)
    assert report["band_start_strain"] == pytest.approx(0.1)


def test_a_second_band_counts_but_keeps_the_first_start_and_end():
    rows = SEQUENCE[:6] + [(6.0, 0.4, 0.2, 5.0), (7.0, 0.4, -0.2, 10.0)]
    report = feed(BandEvents(), rows).report(length=20.0)
    assert report["band_episodes"] == 2
    assert report["band_start_strain"] == pytest.approx(1.5)
    assert report["band_end_strain"] == pytest.approx(4.5)


def roundtrip(arrays):
    """Through an npz file, as a checkpoint stores them."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    buffer.seek(0)
    with np.load(buffer) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("split", range(len(SEQUENCE) + 1))
def test_resumed_events_equal_uninterrupted(split):
    """Stopping after any sample (also before the start: NaN for None) and restoring changes nothing."""
    whole = feed(BandEvents(), SEQUENCE).report(20.0)
    first = feed(BandEvents(), SEQUENCE[:split])
    arrays = roundtrip(first.arrays())
    assert all(np.asarray(v).dtype.kind == "f" for v in arrays.values())
    rest = feed(BandEvents.from_arrays(arrays), SEQUENCE[split:])
    assert rest.report(20.0) == whole


# --------------------------------------------------------------------------- real runs
def small_case(**initial):
    return case_from_dict(
        {
            "layer": {"width": 20.0, "cells": 40},
            "loading": {"q": 1e-3, "strain": 0.03},
            "initial": {"chi": 0.1, "perturbation": 0.1, "center": 10.0, **initial},
            "output": {"every": 0.003},
        }
    )


class StopAtFrame(Tracker):
    """Stops the run after frame ``index`` (its other trackers have seen that frame)."""

    def __init__(self, index: int):
        self.index = index

    def frame(self, frame, sample):
        if frame.index == self.index:
            raise SolverStopped("test stop", f"after frame {frame.index}")


def test_tracker_on_a_localizing_run_agrees_with_its_frames():
    """The events seen on every step bracket what the frames show.

    Small localizing sand layer (L = 20, N = 40, q_b = 1e-3, strain 0.03).
    The band starts before the first frame with contrast >= 2 and after the
    last frame without; the narrowest band is no wider than any frame's band;
    the peak stress is at least every frame's stress.
    """
    sim = Simulation(small_case())
    tracker, collector = BandTracker(), FrameCollector()
    assert sim.run([tracker, collector]).finished
    frames = collector.frames
    report = tracker.summary()
    banded = [f for f in frames if f.observables["band_contrast"] >= 2.0]
    assert banded, "the case must localize"
    before = [f.strain for f in frames if f.strain < banded[0].strain]
    assert before[-1] < report["band_start_strain"] <= banded[0].strain
    assert report["narrowest_band_width"] <= min(f.observables["band_width"] for f in banded)
    assert report["peak_stress"] >= max(f.stress for f in frames)
    assert report["narrowest"]["band_width"] == report["narrowest_band_width"]
    assert report["dimension"] == "1D"
    assert 0.0 < report["narrowest"]["band_rate"] and 0.0 < report["narrowest"]["band_chi"] < 1.0


def test_tracker_resumed_at_a_frame_gives_the_uninterrupted_result():
    """Tracker A sees the whole run; B the run to frame 4, then C, restored from B's arrays,
    the rest from frame 4's state in a new simulation."""
    a, b, c = BandTracker(), BandTracker(), BandTracker()
    assert Simulation(small_case()).run([a]).finished
    stopped = Simulation(small_case()).run([b, StopAtFrame(4)])
    assert stopped.reason == "test stop" and stopped.state.steps > 0
    c.restore(roundtrip(b.state_arrays()))
    assert Simulation(small_case()).run([c], copy.deepcopy(stopped.state), 5).finished
    assert c.summary() == a.summary()
    assert a.summary()["band_start_strain"] is not None


def test_zero_d_run_has_no_band():
    """A uniform layer is solved as one cell: peak stress, but never a band."""
    case = case_from_dict(
        {
            "layer": {"width": 20.0, "cells": 40},
            "loading": {"q": 1e-3, "strain": 0.02},
            "initial": {"chi": 0.1},
            "output": {"every": 0.01},
        }
    )
    sim = Simulation(case)
    assert sim.zero_d
    tracker = BandTracker()
    assert sim.run([tracker]).finished
    report = tracker.summary()
    assert report["dimension"] == "0D"
    assert report["band_start_strain"] is None and report["narrowest_band_width"] is None
    assert report["peak_stress"] > case.loading.s_initial
    assert math.isfinite(report["peak_stress_strain"])


def test_restore_of_nothing_starts_afresh_and_a_finished_run_reports_without_start():
    """Empty arrays (the checkpoint before the first step) are ignored; arrays alone give the summary."""
    a = BandTracker()
    Simulation(small_case()).run([a, StopAtFrame(3)])
    fresh = BandTracker()
    fresh.restore({})
    assert fresh.summary() is None  # never saw the case
    done = BandTracker()
    done.restore(roundtrip(a.state_arrays()))
    assert done.summary() == a.summary()


def test_band_life_line_reads_the_summary_section():
    """The one-line report names start, end (or still alive), the narrowest width and the peak."""
    from shearband.run.band import band_life_line

    band = {
        "dimension": "1D",
        "peak_stress": 0.6285,
        "peak_stress_strain": 0.003,
        "band_start_strain": 0.00135,
        "band_end_strain": 0.129,
        "narrowest_band_width": 2.92,
        "narrowest_band_width_over_L": 0.0292,
        "narrowest_band_strain": 0.0035,
    }
    line = band_life_line(band, 1.0)
    assert "from strain 0.00135 until strain 0.129" in line
    assert "W = 2.92 (0.0292 L) at strain 0.0035" in line and "peak s/p = 0.6285" in line
    alive = band_life_line({**band, "band_end_strain": None}, 2.0)
    assert "still alive at strain 2" in alive
    none = band_life_line({**band, "band_start_strain": None}, 1.0)
    assert none.startswith("no band formed")
    assert band_life_line({"dimension": "0D"}, 1.0).startswith("uniform layer")
    assert "\n" not in line
