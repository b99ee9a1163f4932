"""A track's VIV state machine QUIET -> ONSET -> LOCKED -> DECAYING -> QUIET
(:class:`~vivride_ros.estimation.tracker.VivTracker`, step 6 of an update; the criteria and
their durations are :class:`~vivride_ros.estimation.params.TrackerParams`').

Pure: the tracker judges the criteria of one update (``declared``: the onset decision of
:mod:`~vivride_ros.estimation.evidence`; ``on``: the one-window criteria; ``sustain``: an
event's hysteresis; ``strict``: the criteria whose absence lets DECAYING return to QUIET), and
these functions turn them into the running timers (:func:`run_timers`) and the next state
(:func:`next_state`):

* QUIET -> ONSET when declared (the event starts);
* ONSET -> DECAYING when the sustain criteria have failed for ``release_min_s``; ONSET ->
  LOCKED when the one-window criteria hold and ``lock_min_s`` has passed in ONSET;
* LOCKED -> DECAYING when the sustain criteria have failed for ``release_min_s``;
* DECAYING -> LOCKED when declared again; DECAYING -> QUIET when the strict criteria have
  been absent for ``quiet_min_s`` (the event ends).
"""

from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple


class TrackState(IntEnum):
    """VIV state of a track (values as in vivride_msgs/VivMode)."""

    QUIET = 0
    ONSET = 1
    LOCKED = 2
    DECAYING = 3


class Timers(NamedTuple):
    """Since when (s) a track's criteria have run: ``on_since`` the one-window criteria held
    continuously, ``fail_since`` the sustain criteria failed continuously, ``off_since`` the
    strict criteria were absent continuously (None: not running)."""

    on_since: float | None
    fail_since: float | None
    off_since: float | None


def run_timers(t: Timers, now_s: float, on: bool, sustain: bool, strict: bool) -> Timers:
    """The timers after an update at ``now_s`` with these criteria: a timer starts at the first
    update its condition holds, keeps its start while it holds, and stops (None) when not."""
    return Timers(
        (t.on_since if t.on_since is not None else now_s) if on else None,
        None if sustain else (t.fail_since if t.fail_since is not None else now_s),
        None if strict else (t.off_since if t.off_since is not None else now_s),
    )


def next_state(state: TrackState, state_since_s: float, now_s: float, declared: bool,
               t: Timers, lock_min_s: float, release_min_s: float,
               quiet_min_s: float) -> TrackState:
    """The state after an update at ``now_s`` (module docstring), from ``state`` (entered at
    ``state_since_s``), the onset decision ``declared`` and the timers ``t`` already run for
    this update (:func:`run_timers`). Returns ``state`` itself when nothing changes."""
    if state == TrackState.QUIET:
        return TrackState.ONSET if declared else state
    if state == TrackState.ONSET:
        if t.fail_since is not None and now_s - t.fail_since >= release_min_s:
            return TrackState.DECAYING
        if t.on_since is not None and now_s - state_since_s >= lock_min_s:
            return TrackState.LOCKED
        return state
    if state == TrackState.LOCKED:
        if t.fail_since is not None and now_s - t.fail_since >= release_min_s:
            return TrackState.DECAYING
        return state
    if state == TrackState.DECAYING:
        if declared:
            return TrackState.LOCKED
        if t.off_since is not None and now_s - t.off_since >= quiet_min_s:
            return TrackState.QUIET
    return state
