"""Rate and tapping schedules: validation, the time of a nominal strain, the steps as frames,
the model switched between segments, and exact resume across a step (through the run directory)."""

from __future__ import annotations

import json
import math
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, history_rows, pvd_entries, write_case

from shearband.case.validation import case_from_dict, load_case
from shearband.cli import main
from shearband.errors import InputError
from shearband.io.checkpoint import read_checkpoint
from shearband.run import trackers
from shearband.run.frames import frame_strains
from shearband.run.simulation import Simulation
from shearband.solvers.registry import make_integrator

#: SMALL with a rate step up at 0.008, tapping on from 0.011 and the rate back down at 0.014.
STEPPED = (
    SMALL.replace(
        "strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.008, q = 3e-3 }, { strain = 0.014, q = 1e-3 }]\n"
    )
    + """
[tapping]
schedule = [{ strain = 0.011, preset = "on" }]
"""
)
STEP_STRAINS = (0.008, 0.011, 0.014)


@pytest.fixture(autouse=True)
def no_fsync(monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: None)


def stepped_case(tmp_path: Path, *sets: str):
    return load_case(write_case(tmp_path, STEPPED), list(sets))


def base_data() -> dict:
    return {"loading": {"q": 1e-3, "strain": 1.0}}


# --- validation --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("section", "schedule", "key", "words"),
    [
        ("loading", [{"strain": 0.5, "q": 1e-3}, {"strain": 0.2, "q": 1e-2}], "loading.schedule[1].strain", "previous"),
        ("loading", [{"strain": 0.5, "q": 1e-3}, {"strain": 0.5, "q": 1e-2}], "loading.schedule[1].strain", "previous"),
        ("loading", [{"strain": 1.0, "q": 1e-3}], "loading.schedule[0].strain", "< loading.strain"),
        ("loading", [{"strain": 0.0, "q": 1e-3}], "loading.schedule[0].strain", "> 0"),
        ("loading", [{"strain": 0.1, "q": 1e-3}, {"strain": 0.2, "q": 0.0}], "loading.schedule[1].q", "> 0"),
        ("loading", [{"strain": 0.1, "q": math.inf}], "loading.schedule[0].q", "finite"),
        ("loading", [{"strain": 0.1, "q": 1e3}], "loading.schedule[0].q", "q0"),
        ("loading", [{"strain": 0.1, "q": 1e-13}], "loading.schedule[0].q", "1e-12"),
        ("loading", [{"strain": 0.1, "q": "fast"}], "loading.schedule[0].q", "number"),
        ("loading", [{"strain": 0.1}], "loading.schedule[0].q", "q or omega"),
        ("loading", [{"strain": 0.1, "q": 1e-3, "omega": 1.0}], "loading.schedule[0].q", "q or omega"),
        ("loading", [{"strain": 0.1, "omega": 1.0}], "loading.schedule[0].omega", "loading.omega"),
        ("loading", [{"q": 1e-3}], "loading.schedule[0].strain", "missing"),
        ("loading", [{"strain": 0.1, "q": 1e-3, "rate": 1}], "loading.schedule[0].rate", "unknown key"),
        ("loading", 3, "loading.schedule", "list of tables"),
        ("loading", [1, 2], "loading.schedule", "list of tables"),
        ("tapping", [{"strain": 0.1, "preset": "of"}], "tapping.schedule[0].preset", "did you mean"),
        ("tapping", [{"strain": 0.1, "rho": -1.0}], "tapping.schedule[0].rho", "must lie"),
        ("tapping", [{"strain": 0.1, "theta": True}], "tapping.schedule[0].theta", "number"),
        ("tapping", [{"strain": 2.0, "preset": "on"}], "tapping.schedule[0].strain", "< loading.strain"),
    ],
)
def test_a_bad_schedule_is_one_line_naming_the_entry(section, schedule, key, words) -> None:
    data = base_data()
    data.setdefault(section, {})["schedule"] = schedule
    with pytest.raises(InputError) as err:
        case_from_dict(data, "case.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"case.toml: {key}: ") and words in text, text


def test_a_bad_schedule_given_by_set_names_set(tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        load_case(write_case(tmp_path), ["loading.schedule=[{strain = 0.01, q = -1}]"])
    assert str(err.value).startswith("--set: loading.schedule[0].q: must be > 0"), str(err.value)


def test_omega_entries_convert_through_the_experiment() -> None:
    data = {"loading": {"omega": 1.0, "strain": 1.0, "schedule": [{"strain": 0.5, "omega": 3.0}]}, "experiment": {}}
    case = case_from_dict(data)
    first, second = case.schedule.segments
    assert second.q_b == pytest.approx(3.0 * first.q_b, rel=1e-15) and second.omega == 3.0
    assert case.experiment.q_from_omega(3.0) == second.q_b


def test_segments_combine_both_schedules(tmp_path: Path) -> None:
    case = stepped_case(tmp_path)
    segs = case.schedule.segments
    assert [s.start for s in segs] == [0.0, *STEP_STRAINS] and [s.end for s in segs] == [*STEP_STRAINS, 0.02]
    assert [s.q_b for s in segs] == [1e-3, 3e-3, 3e-3, 1e-3]
    assert [s.params.tapped for s in segs] == [False, False, True, True]
    assert [s.changed for s in segs] == [(), ("q",), ("tapping",), ("q",)]
    # time: the integral of dt = de / q_b, segment by segment
    assert [s.t_start for s in segs] == pytest.approx(
        [0.0, 0.008 / 1e-3, 8.0 + 0.003 / 3e-3, 8.0 + 0.006 / 3e-3], rel=1e-14
    )


def test_the_case_builds_the_model_s_schedule(tmp_path: Path) -> None:
    """The case layer builds it from the file; the schedule itself is the model's (the run asks it)."""
    from shearband.model.schedule import Schedule, Segment

    schedule = stepped_case(tmp_path).schedule
    assert type(schedule) is Schedule and all(type(s) is Segment for s in schedule.segments)


@pytest.mark.parametrize("name", ["Schedule", "Segment"])
def test_the_old_path_of_the_schedule_warns(name: str) -> None:
    import shearband.case.schedule as old
    import shearband.model.schedule as new

    with pytest.warns(DeprecationWarning, match=f"shearband.case.schedule.{name} is deprecated"):
        assert getattr(old, name) is getattr(new, name)
    with pytest.raises(AttributeError):
        old.NoSuchName  # noqa: B018


def test_time_and_strain_are_inverse(tmp_path: Path) -> None:
    schedule = stepped_case(tmp_path).schedule
    for e in np.linspace(0.0, 0.02, 37):
        assert schedule.strain_at(schedule.time_at(e)) == pytest.approx(e, rel=1e-13, abs=1e-18)
    for seg in schedule.segments:  # a step's time is its segment's start, exactly
        assert schedule.time_at(seg.start) == seg.t_start


def test_without_a_schedule_the_case_and_its_times_are_unchanged(tmp_path: Path) -> None:
    case = load_case(write_case(tmp_path))
    empty = load_case(
        write_case(tmp_path, name="empty.toml"),
        ["loading.schedule=[]", "tapping.schedule=[]", "numerics.stop_when_steady=false"],
    )
    assert "schedule" not in case.raw and case.fingerprint() == empty.fingerprint()
    sim = Simulation(case)
    assert sim.times == [e / case.loading.q for e in sim.strains]  # bit for bit the old times
    assert not sim.schedule.stepped and len(sim.schedule.segments) == 1


def test_without_a_schedule_the_run_is_the_plain_integration(tmp_path: Path) -> None:
    """The frame loop without a schedule integrates exactly as one integrator to each e/q_b."""
    case = load_case(write_case(tmp_path))
    frames, result = Simulation(case).run_frames()
    sim = Simulation(case)
    n = case.numerics
    integrator = make_integrator(n.backend, n.stepper, sim.model, n.settings())
    state = sim.initial_state()
    states = [state.u.copy()]
    for e in sim.strains[1:]:
        integrator.advance_to(state, e / case.loading.q)
        states.append(state.u.copy())
    assert result.finished and result.segments is None
    for frame, u in zip(frames, states, strict=True):
        assert np.array_equal(frame.fields["chi"], u[:-1]) and frame.stress == u[-1]
        assert frame.strain == frame.time * case.loading.q


# --- the run -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def stepped_frames(tmp_path_factory):
    case = stepped_case(tmp_path_factory.mktemp("stepped"))
    sim = Simulation(case)
    frames, result = sim.run_frames()
    assert result.finished, result.detail
    return case, sim, frames, result


def test_every_step_is_a_frame_at_its_time(stepped_frames) -> None:
    case, sim, frames, _ = stepped_frames
    strains = [f.strain for f in frames]
    for seg in case.schedule.segments[1:]:
        k = sim.strains.index(seg.start)  # exactly
        assert frames[k].time == seg.t_start
        assert frames[k].strain == seg.start
    assert strains == sim.strains  # each frame at its scheduled strain, exactly
    # between frames, strain advances at the segment's rate
    for a, b in zip(frames, frames[1:]):
        seg = case.schedule.segment_at_time(b.time)
        assert (b.strain - a.strain) == pytest.approx(seg.q_b * (b.time - a.time), rel=1e-9)


def test_each_segment_runs_with_its_rate_and_tapping(stepped_frames) -> None:
    """After the rate step the layer carries the new rate: the mean plastic rate tends to q_b."""
    case, sim, frames, _ = stepped_frames
    assert sim.segment == len(case.schedule.segments) - 1
    assert sim.model.q_b == 1e-3 and sim.model.params.tapped
    k_up = sim.strains.index(0.008)
    k_tap = sim.strains.index(0.011)
    rate = [float(np.mean(f.fields["q"])) for f in frames]
    assert rate[k_tap] > 2e-3  # carrying 3e-3 before the tapping and the step down
    assert rate[k_up] < 2e-3


def test_a_rigid_drive_jumps_its_stress_at_a_rate_step(tmp_path: Path) -> None:
    case = stepped_case(tmp_path, "loading.mode=rigid", "numerics.stepper=bdf2")
    sim = Simulation(case)
    frames, result = sim.run_frames()
    assert result.finished, result.detail
    k = sim.strains.index(0.008)
    steps = result.segments["steps"][0]
    assert steps["direct_after"] > steps["direct_before"]  # faster: a higher stress at once
    assert steps["direct_before"] == pytest.approx(frames[k].stress, rel=1e-9)
    assert frames[k + 1].stress > frames[k].stress


# --- exact resume across a step -------------------------------------------------------
def interrupt_after(monkeypatch, steps: int | None = None, frame: int | None = None) -> None:
    """The run is interrupted (as by SIGTERM) after accepted step ``steps`` or after frame ``frame``."""
    original_step, original_frame = trackers.InterruptFlag.step, trackers.InterruptFlag.frame

    def step(self, sample):
        if steps is not None and sample.state.steps == steps:
            raise trackers.Interrupted(signal.SIGTERM)
        return original_step(self, sample)

    def on_frame(self, fr, sample):
        if frame is not None and fr.index == frame:
            raise trackers.Interrupted(signal.SIGTERM)
        return original_frame(self, fr, sample)

    monkeypatch.setattr(trackers.InterruptFlag, "step", step)
    monkeypatch.setattr(trackers.InterruptFlag, "frame", on_frame)


def run_dir(case: Path, out: Path, *extra: str) -> int:
    return main(["run", str(case), "--out", str(out), "--quiet", *extra])


def same_run(out: Path, reference: Path) -> None:
    assert history_rows(out) == history_rows(reference)
    assert pvd_entries(out) == pvd_entries(reference)
    for name in sorted(os.listdir(reference / "frames")):
        assert (out / "frames" / name).read_bytes() == (reference / "frames" / name).read_bytes(), name
    ours, theirs = (json.loads((d / "summary.json").read_text()) for d in (out, reference))
    assert ours["segments"] == theirs["segments"] and ours["band"] == theirs["band"]
    assert ours["final"] == theirs["final"] and ours["status"] == "finished"


@pytest.mark.parametrize("stepper", ["rodas4p", "bdf2"])
def test_resume_across_a_step_is_bit_for_bit(tmp_path: Path, monkeypatch, stepper: str) -> None:
    case = write_case(tmp_path, STEPPED.replace("[output]", f'[numerics]\nstepper = "{stepper}"\n\n[output]'))
    reference = tmp_path / "reference"
    assert run_dir(case, reference) == 0
    sim = Simulation(load_case(case))
    at_step = sim.strains.index(0.008)
    first_segment = read_checkpoint(reference).state.steps  # (only to know the run has steps)
    assert first_segment > 10
    # stopped on the step's frame, a few steps into the new segment, and just before the step
    for label, where in (("frame", {"frame": at_step}), ("frame+1", {"frame": at_step + 1}), ("steps", {"steps": 3})):
        with monkeypatch.context() as patch:
            interrupt_after(patch, **where)
            out = tmp_path / label
            assert run_dir(case, out) == 128 + signal.SIGTERM
        assert read_checkpoint(out).n_frames < len(sim.times)
        assert run_dir(case, out, "--resume") == 0
        same_run(out, reference)


def test_resume_from_a_checkpoint_inside_a_later_segment(tmp_path: Path, monkeypatch) -> None:
    """A state between frames in segment 2 continues in segment 2 (its stepper history kept)."""
    case = write_case(tmp_path, STEPPED)
    reference = tmp_path / "reference"
    assert run_dir(case, reference) == 0
    sim = Simulation(load_case(case))
    steps_by_frame = [int(r[-1]) for r in history_rows(reference)[1:]]
    k = sim.strains.index(0.011)
    inside = steps_by_frame[k] + 2  # two steps into the tapping segment
    assert inside < steps_by_frame[k + 1]
    with monkeypatch.context() as patch:
        interrupt_after(patch, steps=inside)
        out = tmp_path / "inside"
        assert run_dir(case, out) == 128 + signal.SIGTERM
    ck = read_checkpoint(out)
    assert sim.schedule.segment_at_time(ck.state.t).index == 2 and ck.state.t not in sim.times
    assert run_dir(case, out, "--resume") == 0
    same_run(out, reference)


@pytest.mark.parametrize("stepper", ["rodas4p", "scipy_bdf"])
def test_a_finished_run_that_lost_its_summary_gets_its_own_back(tmp_path: Path, stepper: str) -> None:
    """Killed between the last checkpoint and summary.json: --resume writes the summary the run
    wrote, the segments' settling and the steps' response included (all but the wall time)."""
    case = write_case(tmp_path, STEPPED.replace("[output]", f'[numerics]\nstepper = "{stepper}"\n\n[output]'))
    out = tmp_path / "out"
    assert run_dir(case, out) == 0
    expected = json.loads((out / "summary.json").read_text())
    (out / "summary.json").unlink()
    assert run_dir(case, out, "--resume") == 0
    summary = json.loads((out / "summary.json").read_text())
    for data in (expected, summary):
        data["run"].pop("wall_time_s")
    assert summary == expected and summary["segments"]["by_segment"][-1]["final_stress"] is not None


class Killed(BaseException):
    """A kill -9, as far as the process's own code can tell: nothing after it runs."""


RATE_STEPS = Path(__file__).resolve().parents[2] / "cases" / "sand_rate_steps.toml"


def _killed_before_the_summary(case: Path, out: Path, monkeypatch, *extra: str) -> None:
    """Run ``case`` into ``out``, killed as summary.json is about to be written (the last
    checkpoint and the kymograph written)."""
    from shearband.run import directory

    original = directory.atomic_write_json

    def write(path, obj, **kwargs):
        if Path(path).name == "summary.json":
            raise Killed
        return original(path, obj, **kwargs)

    with monkeypatch.context() as patch:
        patch.setattr(directory, "atomic_write_json", write)
        with pytest.raises(Killed):
            run_dir(case, out, *extra)
    assert not (out / "summary.json").exists() and (out / "kymograph.vtr").exists()


def _masked(path: Path) -> str:
    """summary.json's text with its one line that differs between processes, the wall time, blanked."""
    import re

    text = path.read_text()
    assert len(re.findall(r'"wall_time_s": [0-9.e+-]+', text)) == 1
    return re.sub(r'"wall_time_s": [0-9.e+-]+', '"wall_time_s": -', text)


@pytest.mark.parametrize(
    ("which", "stepper", "extra"),
    [
        ("stepped", "rodas4p", ()),
        ("stepped", "scipy_bdf", ()),
        ("rate steps", "rodas4p", ("--set", "numerics.stop_when_steady=true")),
        ("rate steps", "scipy_bdf", ("--set", "numerics.stop_when_steady=true")),
    ],
)
def test_a_run_killed_before_its_summary_gets_the_uninterrupted_one_byte_for_byte(
    tmp_path: Path, monkeypatch, which: str, stepper: str, extra: tuple[str, ...]
) -> None:
    """Killed between the last checkpoint and summary.json (a rate and a tapping schedule; a run
    that stops its settled segments, tapping switched on in the last): --resume writes, byte
    for byte, the summary the uninterrupted run wrote but for its wall time, which counts the
    resume's own seconds (the time spent on the run: the checkpoint's, then this process's)."""
    if which == "stepped":
        text = STEPPED
    else:
        text = RATE_STEPS.read_text().replace(
            'preset = "off"', 'preset = "off"\nschedule = [{ strain = 3.5, preset = "on" }]'
        )
    case = write_case(tmp_path, text.replace("[output]", f'[numerics]\nstepper = "{stepper}"\n\n[output]', 1))
    reference, out = tmp_path / "reference", tmp_path / "out"
    assert run_dir(case, reference, *extra) == 0
    _killed_before_the_summary(case, out, monkeypatch, *extra)
    assert run_dir(case, out, "--resume") == 0
    assert _masked(out / "summary.json") == _masked(reference / "summary.json")
    summary = json.loads((out / "summary.json").read_text())
    segments = summary["segments"]["by_segment"]
    assert all(s["final_stress"] is not None for s in segments) and summary["final"]["participation_width"] > 0
    if extra:
        stopped = [s["stopped_when_steady"] for s in segments]
        assert len(segments) == 4 and stopped[0], stopped  # (a settled segment cut short)
    assert summary["run"]["wall_time_s"] >= read_checkpoint(out).wall_time


def test_a_step_no_rigid_stress_can_carry_is_a_named_stop(tmp_path: Path) -> None:
    """Rigid drive, a compact layer stepped to a rate above its capacity: stop (exit 3), one line,
    the frames before the step kept."""
    text = SMALL.replace(
        "strain = 0.02\n", 'strain = 0.02\nmode = "rigid"\nq = 1e-4\nschedule = [{ strain = 0.004, q = 0.3 }]\n'
    ).replace("q = 1e-3\n", "", 1)
    text = text.replace("perturbation = 0.1", "perturbation = 0.0").replace(
        "[output]", '[numerics]\nstepper = "bdf2"\n\n[output]'
    )
    case = write_case(tmp_path, text)
    out = tmp_path / "out"
    assert run_dir(case, out) == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "stopped" and summary["reason"] == "no stress carries q_b"
    assert "segment 1" in summary["detail"]
    assert len(history_rows(out)) - 1 == Simulation(load_case(case)).strains.index(0.004) + 1


def test_a_scheduled_run_reports_its_nominal_strain(tmp_path: Path) -> None:
    """summary.json's final strain and the band's event strains are int q_b dt, not t q_b."""
    case = write_case(tmp_path, STEPPED)
    out = tmp_path / "out"
    assert run_dir(case, out) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["strain"] == pytest.approx(0.02, rel=1e-12)
    sim = Simulation(load_case(case))
    t_end = sim.times[-1]
    assert t_end * sim.case.loading.q != pytest.approx(0.02, rel=1e-3)  # t q_b would be wrong here
    band = summary["band"]
    assert 0.0 <= band["peak_stress_strain"] <= 0.02
    assert sim.strain_at(t_end) == pytest.approx(0.02, rel=1e-12)


def test_a_fixed_step_counts_the_time_of_every_segment(tmp_path: Path) -> None:
    """The fixed-step bound counts the run's time through its schedule, not loading.strain / loading.q:
    a slow last segment makes the run long enough to refuse a step the first rate alone would allow."""
    from shearband.case.schema import MAX_STEPS

    slow_end = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.001, q = 1e-6 }]\n")
    path = write_case(tmp_path, slow_end.replace("[output]", '[numerics]\nstepper = "bdf2"\n\n[output]'))
    t_end = Simulation(load_case(path)).times[-1]
    dt = 2.0 * t_end / MAX_STEPS  # half the bound's steps over the scheduled time: accepted
    assert load_case(path, [f"numerics.dt={dt!r}"]).numerics.dt == dt
    dt_refused = 0.5 * t_end / MAX_STEPS  # twice the bound's steps over the scheduled time
    assert 0.02 / 1e-3 / dt_refused < MAX_STEPS  # ... though strain / q_b alone would allow it
    with pytest.raises(InputError, match="numerics.dt"):
        load_case(path, [f"numerics.dt={dt_refused!r}"])


def test_the_absurd_step_warning_counts_every_segment(tmp_path: Path) -> None:
    """A step cap is warned about over the run's time through its schedule (19001 tau here), not
    over loading.strain / loading.q (20 tau)."""
    from shearband.run.forecast import ABSURD_STEPS, projected_steps_warning

    slow_end = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.001, q = 1e-6 }]\n")
    case = load_case(write_case(tmp_path, slow_end), ["numerics.dt_max=1e-2"])
    assert 0.02 / 1e-3 / 1e-2 < ABSURD_STEPS < case.schedule.duration / 1e-2
    warning = projected_steps_warning(case)
    assert warning is not None and "the run's time" in warning
    assert projected_steps_warning(load_case(write_case(tmp_path, SMALL), ["numerics.dt_max=1e-2"])) is None


# --- steps a rounding step apart -----------------------------------------------------------
ULP = math.nextafter(0.01, 1.0)  # 0.010000000000000002


@pytest.mark.parametrize(
    ("loading", "tapping", "key", "words"),
    [
        (
            "[{ strain = 0.01, q = 3e-3 }]",
            f'[{{ strain = {ULP!r}, preset = "on" }}]',
            "loading.schedule[0].strain",
            "tapping.schedule[0].strain",
        ),
        (
            f"[{{ strain = 0.01, q = 3e-3 }}, {{ strain = {ULP!r}, q = 1e-3 }}]",
            None,
            "loading.schedule[0].strain",
            "loading.schedule[1].strain",
        ),
        (
            f"[{{ strain = {math.nextafter(0.02, 0.0)!r}, q = 3e-3 }}]",
            None,
            "loading.schedule[0].strain",
            "before loading.strain",
        ),
        (
            "[{ strain = 0.01, q = 3e-3 }]",
            '[{ strain = 0.01000000000001, preset = "on" }]',
            "loading.schedule[0].strain",
            "tapping.schedule[0].strain",
        ),
    ],
)
def test_steps_a_rounding_step_apart_are_refused_in_one_line(
    tmp_path: Path, capsys, loading: str, tapping: str | None, key: str, words: str
) -> None:
    """Two steps so close (or a step so close to the end) that the segment between them lasts no
    time the run's clock can tell (1e-12 of the time there): refused at validation, one line
    naming both entries (exit 2), never merged into one frame."""
    text = SMALL.replace("strain = 0.02\n", f"strain = 0.02\nschedule = {loading}\n")
    if tapping:
        text += f"\n[tapping]\nschedule = {tapping}\n"
    case = write_case(tmp_path, text)
    assert main(["check", str(case)]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and key in lines[0] and words in lines[0] and "run's clock" in lines[0], lines
    assert main(["run", str(case), "--out", str(tmp_path / "out")]) == 2
    assert not (tmp_path / "out").exists()


def test_steps_closer_than_the_frames_tolerance_are_frames_of_their_own(tmp_path: Path) -> None:
    """Steps 1e-13 apart at output.every = 0.002 (within the frames' tolerance, 2e-12; a segment of
    3e-11 tau): two frames, three segments, each frame at its step's strain and time; it runs."""
    e2 = 0.01 + 1e-13
    text = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.01, q = 3e-3 }]\n")
    text += f'\n[tapping]\nschedule = [{{ strain = {e2!r}, preset = "on" }}]\n'
    sim = Simulation(load_case(write_case(tmp_path, text)))
    segments = sim.schedule.segments
    assert len(segments) == 3 and len(sim.strains) == 12
    for seg in segments[1:]:
        k = sim.strains.index(seg.start)
        assert sim.times[k] == seg.t_start and sim.frame_segments[k] == seg.index - 1
        assert sim.frame_segments[k + 1] == seg.index
    frames, result = sim.run_frames()
    assert result.finished and [f.strain for f in frames] == sim.strains


def test_an_output_strain_next_to_a_step_leaves_the_step_its_frame(tmp_path: Path) -> None:
    """An output.strains entry 1e-12 after a step (within the frames' tolerance): one frame, at the
    step's strain and time, so the new segment begins at its step, not a frame early."""
    text = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.0101, q = 3e-3 }]\n")
    text = text.replace("every = 0.002\n", "every = 0.002\nstrains = [0.0101000000000001]\n")
    sim = Simulation(load_case(write_case(tmp_path, text)))
    step = sim.schedule.segments[1]
    assert 0.0101 in sim.strains and 0.0101000000000001 not in sim.strains
    k = sim.strains.index(0.0101)
    assert sim.times[k] == step.t_start and sim.frame_segments[k] == 0 and sim.frame_segments[k + 1] == 1


def test_frame_strains_keep_each_step_at_its_strain() -> None:
    every, tol = 0.002, 1e-9 * 0.002
    # a step next to a regular frame replaces it; an extra next to that step is the step's frame
    assert 0.004 + 0.5 * tol in frame_strains(0.02, every, (0.004 + 0.9 * tol,), (0.004 + 0.5 * tol,))
    assert 0.004 + 0.9 * tol not in frame_strains(0.02, every, (0.004 + 0.9 * tol,), (0.004 + 0.5 * tol,))
    # an extra before a step, within the tolerance: the step's strain is the frame
    frames = frame_strains(0.02, every, (0.0051,), (0.0051 + 0.5 * tol,))
    assert 0.0051 + 0.5 * tol in frames and 0.0051 not in frames
    # two steps within the tolerance: two frames; a step next to the final strain: its own frame
    assert {0.0051, 0.0051 + 0.5 * tol} <= set(frame_strains(0.02, every, (), (0.0051, 0.0051 + 0.5 * tol)))
    assert frame_strains(0.02, every, (), (0.02 - 0.5 * tol,))[-2:] == [0.02 - 0.5 * tol, 0.02]
    assert frame_strains(0.02, every, (0.005,)) == frame_strains(0.02, every, (), (0.005,))


def test_the_schedule_finds_a_segment_without_scanning_them() -> None:
    """2001 segments: a lookup (time_at, strain_at, segment_at_time) reads a few of them, not all
    (a run asks at every step and frame)."""
    from dataclasses import dataclass

    from shearband.model.schedule import Schedule, Segment
    from shearband.physics.params import make_parameters

    reads = [0]

    @dataclass(frozen=True)
    class Counted(Segment):
        def __getattribute__(self, name):
            if name in ("start", "t_start", "q_b", "end"):
                reads[0] += 1
            return object.__getattribute__(self, name)

    p = make_parameters("sand", "off")
    segments = tuple(Counted(k, 0.001 * k, 0.001 * (k + 1), 1.0 * k, 1e-3, p) for k in range(2001))
    schedule = Schedule(segments)
    reads[0] = 0
    for k in range(1000):
        t = 1.7 * k + 0.3
        assert schedule.segment_at_time(t).index == min(int(math.ceil(t)) - 1, 2000)
        assert schedule.strain_at(t) == pytest.approx(
            segments[int(math.ceil(t)) - 1].start + (t - int(math.ceil(t)) + 1) * 1e-3
        )
        schedule.time_at(0.001 * k + 0.0005)
    assert reads[0] < 20 * 1000
