"""The most steps a run may take (``MAX_STEPS``), for a fixed step and for a step cap alike.

``--set numerics.dt_max=1e-11`` (2e10 steps at least over the small layer's 20 tau) used to be
warned about and then run without end; it is refused as ``numerics.dt`` is.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from run_helpers import SMALL, write_case

from shearband import cli
from shearband.case.schema import MAX_STEPS
from shearband.case.validation import load_case
from shearband.errors import InputError

#: SMALL lasts loading.strain / loading.q = 20 tau.
DURATION = 20.0


@pytest.mark.parametrize("key", ["numerics.dt_max", "numerics.dt"])
def test_a_step_too_small_for_the_run_is_refused_with_one_line(capsys, tmp_path: Path, key: str) -> None:
    """check and run refuse it before anything runs: exit 2, one line naming --set and the key."""
    case = write_case(tmp_path)
    for argv in (
        ["check", str(case), "--set", f"{key}=1e-11"],
        ["run", str(case), "--set", f"{key}=1e-11", "--out", str(tmp_path / "run"), "--quiet"],
    ):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--set: {key}: " in err and "2e+12 steps" in err, err
        assert f"raise {key}" in err and "warning" not in err
    assert not (tmp_path / "run").exists()


def test_a_step_cap_at_the_bound_is_accepted_and_one_below_refused(tmp_path: Path) -> None:
    case = write_case(tmp_path)
    at = DURATION / MAX_STEPS
    assert load_case(case, [f"numerics.dt_max={at!r}"]).numerics.dt_max == at
    with pytest.raises(InputError, match=r"numerics\.dt_max: .* steps at least .* is more than a run may take"):
        load_case(case, [f"numerics.dt_max={0.5 * at!r}"])


def test_a_case_file_with_the_cap_names_the_file(tmp_path: Path) -> None:
    case = write_case(tmp_path, SMALL.replace("[output]", "[numerics]\ndt_max = 1e-11\n\n[output]"))
    with pytest.raises(InputError) as caught:
        load_case(case)
    assert str(caught.value).startswith(f"{case}: numerics.dt_max: ")


def test_a_fixed_step_takes_over_the_cap(tmp_path: Path) -> None:
    """With a fixed numerics.dt the cap does not bound the steps: only dt counts."""
    case = write_case(tmp_path)
    sets = ['numerics.stepper="bdf2"', "numerics.dt=1e-3", "numerics.dt_max=1e-11", "numerics.dt_min=1e-12"]
    assert load_case(case, sets).numerics.dt == 1e-3


def test_the_cap_counts_every_segment_of_a_schedule(tmp_path: Path) -> None:
    """Over a schedule the run's time is its segments' (19001 tau here), not strain / q_b (20 tau)."""
    slow_end = SMALL.replace("strain = 0.02\n", "strain = 0.02\nschedule = [{ strain = 0.001, q = 1e-6 }]\n")
    case = write_case(tmp_path, slow_end)
    cap = 1e-3  # 2e4 steps over 20 tau, 1.9e7 over the schedule
    assert DURATION / cap < MAX_STEPS
    with pytest.raises(InputError, match="the run's time / numerics.dt_max"):
        load_case(case, [f"numerics.dt_max={cap!r}"])
