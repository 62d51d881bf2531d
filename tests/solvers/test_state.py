"""The solver state and its typed history (``shearband.solvers.state``).

* each entry of :meth:`History.entries` lands back in the part that owns it
  (the stepper's or the controller's) through :meth:`History.from_entries`,
  and only kept entries (not None) are listed;
* a name that is no entry is refused, naming it;
* :meth:`SolverState.copy` is independent of the original: editing the
  copy's arrays in place leaves the original alone (what a snapshot of the
  run needs), with the same values and counters.
"""

from __future__ import annotations

import numpy as np
import pytest

from shearband.solvers.state import ControlHistory, History, SolverState, StepperHistory


def test_entries_go_back_to_the_part_that_owns_them():
    """``F`` and ``dt_prev`` are the stepper's, ``regrowth_cap`` the controller's; None entries are not listed."""
    history = History(StepperHistory(F=np.arange(3.0), dt_prev=0.5), ControlHistory(regrowth_cap=0.25))
    entries = history.entries()
    assert list(entries) == ["F", "dt_prev", "regrowth_cap"]
    back = History.from_entries(entries)
    assert back.stepper.dt_prev == 0.5 and back.stepper.u_prev is None and back.stepper.sweep_rate is None
    assert np.array_equal(back.stepper.F, np.arange(3.0))
    assert back.control == ControlHistory(regrowth_cap=0.25)
    assert History().entries() == {} and History.from_entries({}) == History()
    assert set(History.keys()) == {
        "F",
        "u_prev",
        "dt_prev",
        "sweep_rate",
        "accepted_dt",
        "accepted_error",
        "regrowth_cap",
        "regrowth_release",
    }


def test_an_unknown_entry_is_refused():
    with pytest.raises(ValueError, match="unknown stepper history entry 'jacobian'"):
        History.from_entries({"F": np.ones(2), "jacobian": np.ones(2)})


def test_a_copy_of_the_state_is_independent():
    """Editing the copy's ``u`` and history arrays in place changes nothing in the original."""
    u = np.array([0.1, 0.2, 0.45])
    history = History(StepperHistory(F=np.ones(3), u_prev=u * 0.9, dt_prev=0.1, sweep_rate=np.zeros(3)))
    state = SolverState(t=1.0, u=u, dt=0.01, history=history, steps=4, rejected=1, newton_iterations=9)
    copy = state.copy()
    assert (copy.t, copy.dt, copy.stats()) == (state.t, state.dt, state.stats())
    for array in (copy.u, copy.history.stepper.F, copy.history.stepper.u_prev, copy.history.stepper.sweep_rate):
        array += 1.0
    assert np.array_equal(state.u, [0.1, 0.2, 0.45]) and np.array_equal(state.history.stepper.F, np.ones(3))
    assert np.array_equal(state.history.stepper.u_prev, u * 0.9) and np.array_equal(
        state.history.stepper.sweep_rate, np.zeros(3)
    )
    assert copy.history.stepper.dt_prev == 0.1 and copy.history.control == state.history.control
