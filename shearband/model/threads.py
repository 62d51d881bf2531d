"""Whether the compiled kernel shares a layer's cells among threads: chosen by measuring both.

The kernel's cell pass (:mod:`shearband.model.kernel`) runs on one thread or
on every thread numba has, and the two give the same numbers to the last
bit (each cell is computed on its own; the sums are taken afterwards on one
thread).  Which one is faster depends on the machine at the moment: on an
idle 2-core machine the threads halve a large layer's cost, but when the
other core is busy the pass waits for the thread that lost its core, and
costs two to four times the serial pass on average
(``docs/performance.md``, "Threads").  So :class:`FasterOf` times the calls
as they happen (wall clock) and runs the cheaper variant, trying the other
one now and then, so it follows a machine whose load changes during a run.

The choice changes only the time, never a result, so a run is reproducible
and its resume exact whichever variant ran.
"""

from __future__ import annotations

import math

#: Below this many cells the kernel stays on one thread (launching threads costs more than it saves).
MIN_PARALLEL_CELLS = 128
#: The other variant is chosen only when it costs less than this fraction of the current one.
MARGIN = 0.9
#: Each variant's cost is the mean of its last this many timings but the largest (one outlier does not count).
RECENT = 8


class FasterOf:
    """Pick, call by call, the cheaper of two equivalent variants (0: one thread, 1: threads).

    ``pick()`` says which variant to run; ``record(variant, seconds)`` feeds
    back its wall time.  Each variant's cost is the mean of its last
    :data:`RECENT` timings without the largest of them (the first timing of
    each is dropped: it pays for starting the threads).  The mean, because
    on a busy machine the threads' cost is mostly fast calls and some very
    slow ones, and it is the mean that a run pays (a median would pick the
    threads there); without the largest, because on an idle machine one
    call that lost its core is five or ten times the others, and would run
    the slower variant until several probes had pulled the mean back.  The
    cheaper is run (the other only once it costs less than :data:`MARGIN`
    of the current one, so that noise does not flip the choice), except
    every ``probe_every``-th call, which runs the other: a probe that loses
    doubles that interval (up to ``longest``), one that wins sets it back to
    ``probe_every``.
    """

    def __init__(self, probe_every: int = 32, longest: int = 512) -> None:
        self.shortest = self.probe_every = int(probe_every)
        self.longest = int(longest)
        self.cost = [math.nan, math.nan]
        self._recent: list[list[float]] = [[], []]
        #: timings received of each variant
        self.seen = [0, 0]
        self.choice = 0
        self._since = 0

    def pick(self) -> int:
        for variant in (0, 1):
            if self.seen[variant] < 2:  # the first timing is dropped, so two are needed
                return variant
        self._since += 1
        if self._since >= self.probe_every:
            self._since = 0
            return 1 - self.choice
        return self.choice

    def record(self, variant: int, seconds: float) -> None:
        self.seen[variant] += 1
        if self.seen[variant] == 1:
            return
        recent = self._recent[variant]
        recent.append(seconds)
        del recent[:-RECENT]
        kept = sorted(recent)[:-1] if len(recent) > 2 else recent
        self.cost[variant] = sum(kept) / len(kept)
        if math.isnan(self.cost[0]) or math.isnan(self.cost[1]):
            return
        other = 1 - self.choice
        choice = other if self.cost[other] < MARGIN * self.cost[self.choice] else self.choice
        if variant != self.choice and self.seen[variant] > 2:  # a probe: try again sooner if it won, later if it lost
            won = choice != self.choice
            self.probe_every = self.shortest if won else min(2 * self.probe_every, self.longest)
        self.choice = choice


class Serial:
    """The chooser of a layer too small for threads, or of a machine with one thread: always 0."""

    def pick(self) -> int:
        return 0

    def record(self, variant: int, seconds: float) -> None:
        pass


def chooser_for(cells: int, threads: int) -> FasterOf | Serial:
    """A :class:`FasterOf` where ``cells`` and ``threads`` make threads worth trying, else :class:`Serial`."""
    return FasterOf() if cells >= MIN_PARALLEL_CELLS and threads > 1 else Serial()


def limit_kernel_threads(count: int) -> None:
    """At most ``count`` threads (at least one) for the kernel's cell pass in this process, from
    the calling thread on (a sweep worker's share of the cores); nothing where numba is missing."""
    from .layer import compiled_kernel

    kernel = compiled_kernel()
    if kernel is not None:
        kernel.limit_threads(count)
