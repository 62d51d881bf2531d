"""The steady-state tracker: its criterion, the settled values, stop_when_steady, and the steps'
rate-and-state response."""

from __future__ import annotations

import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from run_helpers import history_rows, pvd_entries
from test_schedule import interrupt_after, run_dir

from shearband.case.validation import load_case
from shearband.io.checkpoint import read_checkpoint
from shearband.run.simulation import Simulation
from shearband.run.steady import STRESS_FLOOR, TOLERANCE, WINDOW, settled_at

CASE = Path(__file__).resolve().parents[2] / "cases" / "sand_rate_steps.toml"


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def test_the_criterion_on_an_exponential_relaxation() -> None:
    """X = 1 + exp(-e/lam): settled once X(e - W) - X(e) <= tol W X(e), solved here in closed form."""
    lam = 0.05
    e = np.arange(0.0, 2.0, 1e-3)
    x = 1.0 + np.exp(-e / lam)
    first = next(k for k in range(e.size) if settled_at(e[: k + 1], x[: k + 1, None], np.array([STRESS_FLOOR]), 0.0))
    # exp(-(e - W)/lam) (1 - exp(-W/lam)) = tol W (1 + exp(-e/lam)), for e
    expected = lam * math.log((math.exp(WINDOW / lam) - 1.0) / (TOLERANCE * WINDOW) - 1.0)
    assert e[first] == pytest.approx(expected, abs=2e-3)
    assert not settled_at(e[:1], x[:1, None], np.array([STRESS_FLOOR]), 0.0)  # no window yet
    # a window must lie inside the segment: the same samples counted from a later start are not settled
    assert not settled_at(e[: first + 1], x[: first + 1, None], np.array([STRESS_FLOOR]), e[first] - 0.5 * WINDOW)


@pytest.fixture(scope="module")
def full_and_stopped():
    case = load_case(CASE)
    full = Simulation(case).run_frames()
    stopped = Simulation(case.updated({"numerics.stop_when_steady": True})).run_frames()
    return case, full, stopped


def test_each_segment_settles_and_its_values_are_those_of_the_full_run(full_and_stopped) -> None:
    case, (frames, result), _ = full_and_stopped
    segments = result.segments["by_segment"]
    assert [s["settled"] for s in segments] == [True, True, True]
    for seg in segments:
        assert seg["start_strain"] + WINDOW <= seg["detected_strain"] <= seg["end_strain"]
        assert seg["settled_strain"] == pytest.approx(seg["detected_strain"] - WINDOW, rel=1e-12)
        # what the segment ends on differs from the settled values by less than the criterion allows
        for name in ("stress", "dilation"):
            allowed = TOLERANCE * (seg["end_strain"] - seg["detected_strain"] + WINDOW) * abs(seg[name])
            assert abs(seg[f"final_{name}"] - seg[name]) <= allowed, (seg["index"], name)
    # the settled stress at q_b is the homogeneous steady state's (the uniform layer reaches it)
    assert segments[0]["stress"] == pytest.approx(segments[2]["stress"], rel=TOLERANCE * WINDOW)


def test_stop_when_steady_stops_early_with_the_same_settled_values(full_and_stopped) -> None:
    case, (frames, full), (short, stopped) = full_and_stopped
    assert stopped.finished and stopped.segments["stop_when_steady"]
    assert stopped.stats["steps"] < full.stats["steps"]
    assert len(short) < len(frames) and short[-1].strain < case.loading.strain
    for ours, theirs in zip(stopped.segments["by_segment"], full.segments["by_segment"], strict=True):
        assert ours["stopped_when_steady"] and ours["settled"]
        for name in ("stress", "dilation", "band_width"):
            assert ours[name] == pytest.approx(theirs[name], rel=TOLERANCE * WINDOW, abs=1e-12), name
        assert ours["detected_strain"] - ours["start_strain"] == pytest.approx(
            theirs["detected_strain"] - theirs["start_strain"], abs=0.1
        )
    # a settled segment is carried to its step unchanged: the frames there repeat its state
    first = stopped.segments["by_segment"][0]
    carried = [f for f in short if first["detected_strain"] + 0.06 < f.strain <= first["end_strain"]]
    assert carried and all(np.array_equal(f.fields["chi"], carried[0].fields["chi"]) for f in carried)


def test_the_steps_give_a_and_a_minus_b(full_and_stopped) -> None:
    case, (_, result), _ = full_and_stopped
    up, down = result.segments["steps"]
    assert (up["q_before"], up["q_after"]) == (1e-3, 1e-2) and up["changed"] == ["q"]
    segs = result.segments["by_segment"]
    # a - b from the settled stresses, a from the direct jump at the frozen state
    assert up["a_minus_b"] == pytest.approx((segs[1]["stress"] - segs[0]["stress"]) / math.log(10.0), rel=1e-12)
    assert up["a"] == pytest.approx((up["direct_after"] - up["direct_before"]) / math.log(10.0), rel=1e-12)
    assert up["a"] > 0.0 and down["a"] > 0.0  # the direct effect: faster is stronger, at once
    assert up["direct_before"] == pytest.approx(up["stress_before"], rel=1e-6)  # it was steady at q_b
    # the dilation reaches 90 % of its change within the segment, after the step
    for step, k in ((up, 1), (down, 2)):
        assert 0.0 < step["dilation_90_strain"] < segs[k]["detected_strain"] - segs[k]["start_strain"]
        assert step["dilation_settled_change"] == pytest.approx(segs[k]["dilation"] - segs[k - 1]["dilation"])


def test_a_run_without_a_schedule_is_one_segment_in_summary(tmp_path: Path) -> None:
    text = CASE.read_text().split("schedule = [")[0] + "\n[initial]\nchi = 0.1\n[output]\nevery = 0.05\n"
    text = text.replace("strain = 4.5", "strain = 1.5")
    case = tmp_path / "plain.toml"
    case.write_text(text)
    assert run_dir(case, tmp_path / "out") == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    (seg,) = summary["segments"]["by_segment"]
    assert seg["settled"] and summary["segments"]["steps"] == []
    assert seg["final_strain"] == pytest.approx(1.5)


def test_stop_when_steady_through_a_directory_resumes_exactly(tmp_path: Path, monkeypatch) -> None:
    text = CASE.read_text().replace("[output]", "[numerics]\nstop_when_steady = true\n\n[output]")
    case = tmp_path / "steps.toml"
    case.write_text(text)
    reference = tmp_path / "reference"
    assert run_dir(case, reference) == 0
    summary = json.loads((reference / "summary.json").read_text())
    assert summary["status"] == "finished"
    rows = history_rows(reference)
    sim = Simulation(load_case(case))
    assert len(rows) - 1 < len(sim.times)
    # resuming the finished run changes none of its frames
    assert run_dir(case, reference, "--resume") == 0
    assert history_rows(reference) == rows
    # interrupted while a settled segment is carried to its step, and resumed
    k = int(np.argmin(np.abs(np.array(sim.strains) - 1.4)))
    with monkeypatch.context() as patch:
        interrupt_after(patch, frame=k)
        out = tmp_path / "out"
        assert run_dir(case, out) == 128 + signal.SIGTERM
    assert read_checkpoint(out).n_frames == k + 1
    assert run_dir(case, out, "--resume") == 0
    assert history_rows(out) == rows and pvd_entries(out) == pvd_entries(reference)
    ours = json.loads((out / "summary.json").read_text())
    assert ours["segments"] == summary["segments"] and ours["final"] == summary["final"]


def test_the_settled_stress_is_the_homogeneous_steady_state(full_and_stopped) -> None:
    """A uniform layer settles on the paper's homogeneous steady state of each segment's q_b
    (an independent solve), within what the criterion allows, and a - b follows from it."""
    from shearband.physics.observables import theory_at

    case, (_, result), _ = full_and_stopped
    for seg in result.segments["by_segment"]:
        theory = theory_at(seg["q_b"], case.params)
        assert theory is not None
        assert seg["stress"] == pytest.approx(theory[1], rel=TOLERANCE * WINDOW)
    up = result.segments["steps"][0]
    s_slow, s_fast = theory_at(1e-3, case.params)[1], theory_at(1e-2, case.params)[1]
    assert up["a_minus_b"] == pytest.approx((s_fast - s_slow) / math.log(10.0), rel=1e-2)


def _samples(spacing: float, end: float) -> np.ndarray:
    """Sample strains ``k * spacing`` up to ``end``, as a run's frames are made."""
    return np.array([k * spacing for k in range(int(round(end / spacing)) + 1)])


@pytest.mark.parametrize("spacing", [0.03, 0.05, 0.07, 0.15, 0.3])
def test_the_window_reaches_back_to_the_last_sample_at_or_before_e_minus_w(spacing: float) -> None:
    """At each sample e, a jump between the last sample at or before e - W and the next one is
    inside the window (not settled), one just before that sample is not (settled): the window
    spans at least W whatever the spacing, also where e - W rounds just above a sample
    (29 * 0.05 - 0.2 > 25 * 0.05)."""
    strains = _samples(spacing, 3.0)
    floors = np.array([STRESS_FLOOR])
    checked = 0
    for k in range(len(strains)):
        e = strains[k]
        if e < WINDOW:
            continue
        i0 = max(j for j in range(k + 1) if strains[j] <= e - WINDOW + 1e-12)
        inside = np.where(np.arange(k + 1) <= i0, 1.0, 1.1)[:, None]  # jump after sample i0
        assert not settled_at(strains[: k + 1], inside, floors, 0.0), (spacing, e)
        if i0 > 0:
            before = np.where(np.arange(k + 1) < i0, 1.0, 1.1)[:, None]  # jump before sample i0
            assert settled_at(strains[: k + 1], before, floors, 0.0), (spacing, e)
        assert e - strains[i0] >= WINDOW - 1e-12
        checked += 1
    assert checked >= 9


@pytest.mark.parametrize(
    ("spacing", "lam"), [(0.05, 0.0839), (0.05, 0.1269), (0.05, 0.1608), (0.05, 0.1925), (0.03, 0.1), (0.07, 0.1)]
)
def test_a_relaxation_once_settled_stays_settled(spacing: float, lam: float) -> None:
    """X = 1 + exp(-e/lam) sampled at ``k * spacing``: the decision, once true, stays true at every
    later sample (rates ``lam`` whose first settling falls where e - W rounds just above a
    sample, 0.85, 1.2, 1.45, 1.7 at spacing 0.05: the window never shrinks to let it pass early)."""
    strains = _samples(spacing, 4.0)
    x = 1.0 + np.exp(-strains / lam)
    decisions = [
        settled_at(strains[: k + 1], x[: k + 1, None], np.array([STRESS_FLOOR]), 0.0) for k in range(len(strains))
    ]
    first = decisions.index(True)
    assert all(decisions[first:]) and not any(decisions[:first])


def test_the_overburden_case_is_not_settled_before_its_dilation_is(tmp_path: Path) -> None:
    """cases/sand_overburden.toml: at strain 1.45 its dilation still changes by more than the
    tolerance over the window [1.25, 1.45] (frames every 0.05); the run settles later, at a
    strain where the frames' own window is quiet."""
    from shearband.io.history import read_history

    case = Path(__file__).resolve().parents[2] / "cases" / "sand_overburden.toml"
    out = tmp_path / "run"
    assert run_dir(case, out, "--set", "output.vtk=false") == 0
    seg = json.loads((out / "summary.json").read_text())["segments"]["by_segment"][0]
    h = read_history(out / "history.csv")
    strains = h["strain"]
    quiet = np.column_stack([h["stress"], h["dilation"], h["band_width"]])
    floors = np.array([STRESS_FLOOR, 1e-3, 50.0 / 400])
    k145 = int(np.argmin(np.abs(strains - 1.45)))
    assert not settled_at(strains[: k145 + 1], quiet[: k145 + 1], floors, 0.0)
    assert seg["settled"] and seg["detected_strain"] > 1.45 + 1e-9
    k = int(np.argmin(np.abs(strains - seg["detected_strain"])))
    assert strains[k] == pytest.approx(seg["detected_strain"], abs=1e-12)
    assert settled_at(strains[: k + 1], quiet[: k + 1], floors, 0.0)
