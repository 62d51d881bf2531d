"""The command line's :class:`~shearband.sweep.result.SweepReporter`: lines on stderr, a bar.

Each point that ends without finishing is one line, ``shearband: error: sweep
point LABEL failed: REASON`` (or ``stopped (resumable): REASON`` for a point
that ``--resume`` continues, e.g. after ``numerics.max_wall``); on a terminal
a tqdm bar counts the points (the lines are written above it).
"""

from __future__ import annotations

import sys
from typing import Any

from .result import PointOutcome, SweepReporter


def point_line(outcome: PointOutcome) -> str | None:
    """The stderr line for a point that ended without finishing (None for the others)."""
    if not outcome.unsuccessful:
        return None
    why = outcome.reason or f"exit code {outcome.code}"
    if outcome.status == "stopped" and outcome.resumable:
        return f"shearband: error: sweep point {outcome.label} stopped (resumable): {why}"
    return f"shearband: error: sweep point {outcome.label} failed: {why}"


class ConsoleReporter(SweepReporter):
    """Lines on stderr for the points that did not finish, and a progress bar if ``bar``."""

    def __init__(self, bar: bool = False):
        self.bar = bar
        self.progress: Any = None

    def say(self, line: str) -> None:
        from tqdm import tqdm

        tqdm.write(line, file=sys.stderr)

    def workers_capped(self, requested: int, cores: int) -> None:
        self.say(f"shearband: --workers {requested} capped at {cores}, the cores available")

    def begin(self, total: int, done: list[PointOutcome]) -> None:
        from tqdm import tqdm

        for outcome in done:
            self.point(outcome, advance=False)
        self.progress = tqdm(total=total, initial=len(done), unit="point", disable=not self.bar, file=sys.stderr)

    def point(self, outcome: PointOutcome, advance: bool = True) -> None:
        line = point_line(outcome)
        if line is not None:
            self.say(line)
        if advance and self.progress is not None:
            self.progress.update(1)

    def end(self) -> None:
        if self.progress is not None:
            self.progress.close()
            self.progress = None
