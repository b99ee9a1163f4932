"""When the pipeline steps (pure, no ROS): the one step grid of the live node and of
``vivride replay`` (:class:`StepSchedule`), the empty stretches it skips (:class:`ScheduleGap`)
and the absolute index of a full update on its grid (:func:`update_index`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ScheduleGap", "StepSchedule", "update_index"]


def update_index(now_s: float, update_period_s: float) -> int:
    """The absolute index of a full update at ``now_s`` (s, data time) on the grid of
    ``update_period_s``: ``round(now_s / update_period_s)``. Successive full updates (at least a
    period apart, on the one step grid) have successive or increasing indices, and a replay that
    starts later on the same grid gives the same update the same index, so the cadences that
    count full updates (the nowcast's, the minor components') do not depend on where a replay
    started (a catalogue slice)."""
    return round(now_s / update_period_s)


@dataclass(frozen=True)
class ScheduleGap:
    """An empty stretch of data time the schedule skipped: ``skipped_steps`` grid times between
    ``from_s`` and ``to_s`` (the data time that ended it) were not stepped."""

    from_s: float
    to_s: float
    skipped_steps: int


class StepSchedule:
    """When the pipeline steps: at every ``period_s`` of data time, driven by the data.

    The first data time ``t0`` fixes the grid ``t0 + k * period_s``; :meth:`advance` returns the
    grid times that the data time ``t_s`` has reached since the last call. The live node and
    ``vivride replay`` both step through this one schedule, so they step at the same data times.

    Steps happen only where there is data. ``max_catch_up`` bounds the steps one call may return
    (None: unbounded): when the data jumps further ahead (an empty stretch of a recording, one
    message logged decades off), only the first ``max_catch_up`` grid times after the previous
    data are due (they report the data as stale), the rest of the stretch is skipped in O(1)
    keeping the grid's phase, and the skip is recorded (:attr:`gaps`, the first
    :data:`MAX_GAPS_KEPT`; :attr:`gap_count`, :attr:`skipped_steps` in total). Non-finite data
    times are ignored.
    """

    #: Gaps kept in :attr:`gaps` (the counters go on).
    MAX_GAPS_KEPT = 100

    def __init__(self, period_s: float, max_catch_up: int | None = None) -> None:
        if not (math.isfinite(period_s) and period_s > 0):
            raise ValueError(f"period_s: must be > 0, got {period_s!r}")
        if max_catch_up is not None and max_catch_up < 1:
            raise ValueError(f"max_catch_up: must be >= 1 or None, got {max_catch_up!r}")
        self.period_s = float(period_s)
        self.max_catch_up = max_catch_up
        self.next_s: float | None = None
        self.gaps: list[ScheduleGap] = []
        self.gap_count = 0
        self.skipped_steps = 0

    def reset(self) -> None:
        """Start afresh: the next data time fixes a new grid (the receive clock went back and
        the estimation restarted; the gap record is kept)."""
        self.next_s = None

    def advance(self, t_s: float) -> list[float]:
        """Step times due now that the data has reached ``t_s`` (oldest first)."""
        if not math.isfinite(t_s):
            return []
        if self.next_s is None:
            self.next_s = t_s + self.period_s
            return []
        if t_s < self.next_s:
            return []
        n_due = int((t_s - self.next_s) // self.period_s) + 1
        limit = n_due if self.max_catch_up is None else min(n_due, self.max_catch_up)
        due: list[float] = []
        for _ in range(limit):
            due.append(self.next_s)
            self.next_s += self.period_s
        if n_due > limit:  # an empty stretch: skip it in O(1), on the same grid
            skipped = n_due - limit
            gap_from = self.next_s
            self.next_s += skipped * self.period_s
            while self.next_s <= t_s:  # float rounding of the multiplication
                self.next_s += self.period_s
            self.gap_count += 1
            self.skipped_steps += skipped
            if len(self.gaps) < self.MAX_GAPS_KEPT:
                self.gaps.append(ScheduleGap(gap_from, t_s, skipped))
        return due
