"""The trackers' state in a checkpoint: a resume checks every entry before it writes anything
(one line, exit 2, naming the checkpoint and the entry), and every state a run writes passes."""

from __future__ import annotations

import io
import math
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from run_helpers import SMALL, tree, write_case

from shearband.case.validation import load_case
from shearband.cli import main
from shearband.io.checkpoint import read_checkpoint
from shearband.io.layout import CHECKPOINT
from shearband.run import trackers
from shearband.run.band import BandTracker
from shearband.run.simulation import Simulation
from shearband.run.steady import SteadyTracker

#: SMALL with a rate step at 0.01: two segments, so the steady tracker's arrays have two rows.
STEPPED = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.01, q = 3e-3 }]\n")


def run(case: Path, out: Path, *extra: str) -> int:
    return main(["run", str(case), "--out", str(out), "--quiet", *extra])


def interrupt(monkeypatch, steps: int | None = None, frame: int | None = None) -> None:
    """The run is interrupted (as by SIGTERM) after accepted step ``steps`` or after frame ``frame``."""
    step, on_frame = trackers.InterruptFlag.step, trackers.InterruptFlag.frame

    def stop_step(self, sample):
        if getattr(sample, "state", sample).steps == steps:  # (a sample; the state itself in older trackers)
            raise trackers.Interrupted(signal.SIGTERM)
        return step(self, sample)

    def stop_frame(self, fr, sample):
        if fr.index == frame:
            raise trackers.Interrupted(signal.SIGTERM)
        return on_frame(self, fr, sample)

    monkeypatch.setattr(trackers.InterruptFlag, "step", stop_step)
    monkeypatch.setattr(trackers.InterruptFlag, "frame", stop_frame)


@pytest.fixture(scope="module")
def stopped(tmp_path_factory) -> tuple[Path, Path]:
    """A run of STEPPED interrupted after frame 6 (in the second segment): its case and directory."""
    base = tmp_path_factory.mktemp("stopped")
    case, out = write_case(base, STEPPED), base / "run"
    with pytest.MonkeyPatch.context() as patch:
        interrupt(patch, frame=6)
        assert run(case, out) == 128 + signal.SIGTERM
    return case, out


def _rewrite(path: Path, key: str, value) -> None:
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    assert key in arrays, sorted(arrays)
    arrays[key] = np.asarray(value)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("band.peak_stress", math.inf, "inf, not a finite number"),
        ("band.peak_stress", math.nan, "nan, not a finite number"),
        ("band.peak_stress", np.zeros(3), "has shape (3,), not a number"),
        ("band.narrowest", np.zeros((2, 3)), "has shape (2, 3), not shape (6,)"),
        ("band.narrowest_width", math.nan, "not a finite number"),
        ("band.narrowest_width", -math.inf, "not a finite number"),
        ("band.last_margin", 3.0, "above 1"),
        ("band.episodes", 1.5, "not a whole number"),
        ("band.episodes", -1.0, "below 0"),
        ("band.zero_d", 2.0, "above 1"),
        ("band.length", -5.0, "below 0"),
        ("segments.samples", np.zeros(7), "has shape (7,), not shape (n, 4)"),
        ("segments.samples", np.full((3, 4), math.inf), "not a finite number"),
        ("segments.by_segment", np.zeros((3, 10)), "has shape (3, 10), not shape (2, 10)"),
        ("segments.steps", np.zeros(7), "has shape (7,), not shape (2, 7)"),
        ("segments.current", 2.0, "above 1"),
        ("segments.current", "x", "is not numeric"),
        ("netcdf.digest", np.zeros(3, dtype=np.int64), "has shape (3,), not shape (4,)"),
        ("netcdf.digest", np.array([1.0, 2.0, 0.5, 3.0]), "not a whole number"),
    ],
)
def test_a_bad_tracker_entry_is_refused_in_one_line_before_anything_is_written(
    tmp_path: Path, stopped: tuple[Path, Path], capsys, key: str, value, words: str
) -> None:
    case, source = stopped
    out = tmp_path / "run"
    shutil.copytree(source, out)
    _rewrite(out / CHECKPOINT, f"tracker_{key}", value)
    before = tree(out)
    capsys.readouterr()
    assert run(case, out, "--resume") == 2
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert str(out / CHECKPOINT) in lines[0] and f"tracker entry '{key}'" in lines[0] and words in lines[0], lines[0]
    assert tree(out) == before


def test_a_tracker_entry_left_out_is_named(tmp_path: Path, stopped: tuple[Path, Path], capsys) -> None:
    case, source = stopped
    out = tmp_path / "run"
    shutil.copytree(source, out)
    with np.load(out / CHECKPOINT) as data:
        arrays = {k: data[k] for k in data.files if k != "tracker_band.peak_stress_strain"}
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    (out / CHECKPOINT).write_bytes(buffer.getvalue())
    assert run(case, out, "--resume") == 2
    assert "tracker entry 'band.peak_stress_strain' is missing" in capsys.readouterr().err


@pytest.mark.parametrize("after", ["step 1", "frame 6", "the end"])
def test_every_state_a_run_checkpoints_passes_its_spec(tmp_path: Path, monkeypatch, after: str) -> None:
    """The trackers' state checkpointed after the first step (no band yet: NaN crossings, an
    infinite narrowest width), in the second segment and at the end is valid, and resumes."""
    from shearband.run.files import StoreTracker
    from shearband.run.trackers import check_state

    case, out = write_case(tmp_path, STEPPED), tmp_path / "run"
    where, at = after.split(" ", 1)
    if where != "the":
        interrupt(monkeypatch, **{"steps" if where == "step" else "frame": int(at)})
        assert run(case, out) == 128 + signal.SIGTERM
        monkeypatch.undo()
    else:
        assert run(case, out) == 0
    sim = Simulation(load_case(case))
    specs = {t.name: t.state_spec(sim.context) for t in (BandTracker(), SteadyTracker())}
    specs[StoreTracker.name] = StoreTracker.STATE
    entries = read_checkpoint(out).trackers
    for name, spec in specs.items():
        mine = {k[len(name) + 1 :]: v for k, v in entries.items() if k.startswith(f"{name}.")}
        assert set(mine) == set(spec), name
        check_state(name, mine, spec)
    if where == "step":
        assert math.isnan(entries["band.band_start_strain"]) and math.isinf(entries["band.narrowest_width"])
    assert run(case, out, "--resume") == 0


def test_the_entry_rules() -> None:
    from shearband.run.trackers import BadEntry, Entry, check_state

    assert Entry().problem(1.0) is None and Entry().problem(np.float64(2)) is None
    assert Entry(missing=True).problem(math.nan) is None and Entry().problem(math.nan) is not None
    assert Entry(infinite=True).problem(math.inf) is None and Entry(infinite=True).problem(-math.inf) is not None
    assert Entry(shape=(None, 2)).problem(np.zeros((0, 2))) is None
    assert Entry(shape=(None, 2)).problem(np.zeros((3, 3))) == "has shape (3, 3), not shape (n, 2)"
    assert Entry(shape=(2,), whole=True, least=0.0).problem(np.array([0, 3], dtype=np.int64)) is None
    with pytest.raises(BadEntry, match="'x.a' is missing"):
        check_state("x", {"b": 1.0}, {"a": Entry()})
    check_state("x", {}, {"a": Entry()})  # a checkpoint of the initial state: no entries
