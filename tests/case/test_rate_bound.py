"""The slowest nominal rate (docs/model.md, "Parameter ranges"): ``loading.q >= MIN_RATE``, and the
same bound on the q a ``loading.omega`` converts to.

``run --set loading.q=1e-30`` (and 1e-300, ``loading.omega=1e-300``) used to pass ``check`` and then
stop with exit 3: "step size below the time resolution: dt = 7.13e+10 at t = 1.33333e+27".
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shearband import cli
from shearband.case.schema import MAX_TIME, MIN_RATE

ROOT = Path(__file__).resolve().parents[2]
CASE = str(ROOT / "cases" / "sand_localizing.toml")
#: The small layer of the attack: 16 cells to strain 0.02, a frame every 0.01.
SMALL = ["--set", "layer.cells=16", "--set", "loading.strain=0.02", "--set", "output.every=0.01"]
#: tau r / h of the default [experiment]: omega (rad/s) -> q.
Q_PER_OMEGA = 1.673e-4 * 9.5e-3 / 1e-3


@pytest.mark.parametrize(
    "setting, key",
    [
        (f"loading.q={MIN_RATE * (1 - 1e-9)!r}", "loading.q"),
        ("loading.q=1e-30", "loading.q"),
        ("loading.q=1e-300", "loading.q"),
        ("loading.omega=1e-300", "loading.omega"),
        (f"loading.omega={0.99 * MIN_RATE / Q_PER_OMEGA!r}", "loading.omega"),
    ],
)
def test_below_the_slowest_rate_is_refused_with_one_line(capsys, tmp_path, setting, key):
    """check and run refuse it: exit 2, one line naming --set and the key, nothing created."""
    for argv in (
        ["check", CASE, *SMALL, "--set", setting],
        ["run", CASE, *SMALL, "--set", setting, "--out", str(tmp_path / "run"), "--quiet"],
    ):
        assert cli.main(argv) == 2
        out, err = capsys.readouterr()
        assert err.count("\n") == 1 and f"--set: {key}: " in err and "1e-12" in err, err
    assert not (tmp_path / "run").exists()


def test_a_case_file_below_the_rate_names_the_file(capsys, tmp_path):
    case = tmp_path / "slow.toml"
    case.write_text(Path(CASE).read_text().replace("q = 1e-3 ", "q = 1e-30 ", 1))
    assert cli.main(["check", str(case)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{case}: loading.q: must be >= 1e-12" in err, err


@pytest.mark.parametrize("setting", [f"loading.q={MIN_RATE!r}", f"loading.omega={1.0001 * MIN_RATE / Q_PER_OMEGA!r}"])
def test_the_slowest_rate_runs_to_the_end(capsys, tmp_path, setting):
    """At the bound the small layer runs to its strain (t = 2e10 tau): exit 0, status finished."""
    out = tmp_path / "run"
    assert cli.main(["run", CASE, *SMALL, "--set", setting, "--out", str(out), "--quiet"]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "finished" and summary["final"]["strain"] == pytest.approx(0.02)
    assert MIN_RATE <= summary["q_b"] < 1.001 * MIN_RATE


@pytest.mark.parametrize(
    "sets, accepted",
    [
        (["loading.strain=1e300", "output.every=1e299"], False),  # passed check, then overflowed at t = 0
        (["loading.strain=1e12", "output.every=1e11"], False),  # t = 1e15 tau
        ([f"loading.q={MIN_RATE!r}", f"loading.strain={MAX_TIME * MIN_RATE!r}", "output.every=0.5"], True),
        ([f"loading.q={MIN_RATE!r}", f"loading.strain={MAX_TIME * MIN_RATE * 1.01!r}", "output.every=0.5"], False),
    ],
)
def test_a_run_longer_than_the_clock_resolves_is_refused(capsys, sets, accepted):
    """t = strain/q_b at the end of the run is at most MAX_TIME tau; beyond, one line naming loading.strain."""
    argv = ["check", CASE, *[a for s in sets for a in ("--set", s)]]
    assert cli.main(argv) == (0 if accepted else 2)
    err = capsys.readouterr().err
    if not accepted:
        assert err.count("\n") == 1 and "--set: loading.strain: at loading.q the run lasts" in err, err


def test_a_schedule_counts_every_segment(capsys):
    """With loading.schedule the time is summed over the segments' rates."""
    steps = str(ROOT / "cases" / "sand_rate_steps.toml")
    assert cli.main(["check", steps, "--set", f"loading.q={MIN_RATE!r}"]) == 0  # 1.5e12 tau, then fast
    capsys.readouterr()
    assert (
        cli.main(
            [
                "check",
                steps,
                "--set",
                f"loading.q={MIN_RATE!r}",
                "--set",
                "loading.strain=1e12",
                "--set",
                "output.every=1e11",
            ]
        )
        == 2
    )
    assert "at the rates of loading.schedule the run lasts t = 1e+15 tau" in capsys.readouterr().err


@pytest.mark.parametrize(
    "omega, bound, reason",
    [
        (2.0 / Q_PER_OMEGA * 1.5, "must be < q0 = 2", "eq:vft has no chihat"),
        (0.5 * MIN_RATE / Q_PER_OMEGA, "must be >= 1e-12", "outgrows the steps the clock resolves"),
    ],
)
def test_an_omega_out_of_range_is_told_the_bound_it_broke(capsys, omega, bound, reason):
    """A rotation rate too fast is told q0 and why, not the slowest rate's reason (the clock)."""
    assert cli.main(["check", CASE, *SMALL, "--set", f"loading.omega={omega!r}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--set: loading.omega: gives q = " in err and f"which {bound} (" in err, err
    assert reason in err
    other = "clock" if "q0" in bound else "q0"
    assert other not in err, err
