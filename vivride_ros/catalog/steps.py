"""What the catalogue records of a replay, step by step (pure; shared by the slice tasks and the
tests' and bench's sequential reference): one ``updates.parquet`` row per step
(:func:`row_of`) and, per VIV event, one row per full update of the component it is about
(:class:`EventTracks`), dated with hindsight by the VIV gate.

**An event, with hindsight.** The live classifier declares VIV for a track (its state leaves
QUIET) only once the motion has persisted: minutes after it passed the VIV gate for a small
lock-in. An event is the stretch of one track (one component, one mode) that runs from the
update at which its amplitude passed the gate on the way to a declaration, through the
declaration(s), to the last update at which it was still above the gate: while the track is
out of QUIET, and after it is back in QUIET for as long as its amplitude stays above the gate
(a track declared again while still above the gate is the same event). The gate is the
tracker's (:func:`~vivride_ros.estimation.evidence.amplitude_gate_m` with ``accel_rms_on_ms2``
and ``amplitude_on_m``: README "VIV detection"), applied to the track's amplitude and frequency
at the updates at which the track was observed. Everything comes from the pipeline's outputs
(:class:`~vivride_ros.estimation.tracker.TrackEstimate`); nothing of the tracker is re-done.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from ..estimation.evidence import PersistenceScale, amplitude_gate_m
from ..estimation.params import MAX_HISTORY_S, TrackerParams
from ..estimation.tracker import TrackState
from ..pipeline import PipelineOutput
from ..wind.tables import update_columns

#: The scale of a track without a persistence prior.
_NO_PRIOR = PersistenceScale()


def _dominant(out: PipelineOutput) -> Any:
    i = out.dominant_index
    return out.tracks[i] if 0 <= i < len(out.tracks) else None


def row_of(out: PipelineOutput, vehicles: Sequence[str]) -> dict[str, Any]:
    """One ``updates.parquet`` row of a step."""
    dom = _dominant(out)
    adv = out.advisory
    row: dict[str, Any] = {
        "time_unix_s": float(out.time_s),
        "full_update": bool(out.full_update),
        "frequency_hz": float(dom.frequency_hz) if dom is not None else math.nan,
        "amplitude_m": float(dom.amplitude_m) if dom is not None else math.nan,
        "state": dom.state_name if dom is not None else "none",
        "bridge_mode_index": int(dom.bridge_mode_index) if dom is not None else -1,
        "is_viv": bool(out.is_viv),
        "stale": bool(out.stale),
        "level": adv.level.name if adv is not None else "NONE",
        "min_speed_kmh": float(adv.min_speed_kmh) if adv is not None else math.nan,
        "max_speed_kmh": float(adv.max_speed_kmh) if adv is not None else math.nan,
        "advisory_frequency_hz": float(adv.frequency_hz) if adv is not None else math.nan,
        "advisory_amplitude_m": float(adv.amplitude_m) if adv is not None else math.nan,
        **update_columns(out.wind),  # the deck wind (issue 25; NaN without anemometers)
    }
    for v in vehicles:
        rows = [r for r in out.comfort_rows if r.vehicle == v]
        row[f"{v}_ovtv"] = max((r.ovtv for r in rows), default=math.nan)
        row[f"{v}_msi_percent"] = max((r.msi_percent for r in rows), default=math.nan)
    return row


#: The states in which the live classifier calls a track VIV (``is_viv``).
VIV_STATES = (TrackState.ONSET, TrackState.LOCKED)


class EventTracks:
    """The catalogue's follow-up of every track's gate runs and events over one replay (fed
    every step, in order; acts at full updates).

    Per track id (ids count from the replay's start, so they stay inside this object):
    ``gate since``, the first update of the current run of observed updates above the gate; the
    open event (the run's start, the first declaration's update time and the declaration's
    rank among the tracks declared at that update, by frequency: its key across replays); and
    ``seen since``, the first update of the current run of updates at which the track was
    observed (the tracker keeps a track's history over such a run: it clears it at an update
    that does not observe the track). Rows (:attr:`rows`) are kept for the full updates in
    ``[keep_start_s, keep_end_s)``.

    :attr:`history_from_s`: a replay begun after the archive's start holds less of a track's
    history than the sequential replay when the track was already observed when the replay
    began; below ``amplitude_on_m`` the tracker keeps or releases an event on the coherence of
    up to :meth:`history_span_s` of it (23 min at 0.197 Hz, longer than a warm-up; longer again
    where the update's persistence prior, the wind's, lengthens the persistence). So at every
    kept full update, for every track out of QUIET and below ``amplitude_on_m`` (times the
    prior's amplitude scale for its mode) whose run of
    observations began with this replay (within one window and two updates of its first
    update) and whose span reaches back beyond that run, the earliest time the span reaches is
    noted: the catalogue runs the slice on from a replay begun before it
    (:func:`~vivride_ros.catalog.engine.run_catalog`).
    """

    def __init__(self, params: TrackerParams, keep_start_s: float = -math.inf,
                 keep_end_s: float = math.inf) -> None:
        self.params = params
        self.accel_rms_ms2 = float(params.accel_rms_on_ms2)
        self.amplitude_m = float(params.amplitude_on_m)
        self.keep = (keep_start_s, keep_end_s)
        self.rows: list[dict[str, Any]] = []
        self._since: dict[int, float] = {}  # track id -> first update of its gate run
        self._open: dict[int, tuple[float, float, int]] = {}  # -> (since, declared, rank)
        self._seen: dict[int, float] = {}  # track id -> first update of its run of observations
        self._first_update_s: float | None = None  # this replay's first full update
        #: the earliest time a kept step's decisions may read history from that this replay
        #: may not hold (None: none such)
        self.history_from_s: float | None = None
        self._lead_s = float(params.window_s + 2 * params.update_period_s)

    def above_gate(self, track: Any, time_s: float) -> bool:
        """The track was observed at this update with its amplitude at or above the VIV gate at
        its frequency."""
        return (track.last_seen_s >= time_s and track.amplitude_m
                >= amplitude_gate_m(track.frequency_hz, self.accel_rms_ms2, self.amplitude_m))

    def step(self, out: PipelineOutput) -> None:
        """Follow the tracks of one step (a safety step changes no track: ignored)."""
        if not out.full_update:
            return
        t = float(out.time_s)
        keep = self.keep[0] <= t < self.keep[1]
        if self._first_update_s is None:
            self._first_update_s = t
        present = {tr.track_id for tr in out.tracks}
        # the persistence prior the tracker's decisions of this update used (the wind's)
        prior = out.wind.prior if out.wind is not None else None
        for d in (self._since, self._open, self._seen):
            for tid in [k for k in d if k not in present]:
                del d[tid]  # (a track is dropped only when quiet and unseen)
        new = sorted((tr.frequency_hz, tr.track_id) for tr in out.tracks
                     if tr.track_id not in self._open and tr.state != TrackState.QUIET)
        rank = {tid: k for k, (_, tid) in enumerate(new)}
        for tr in out.tracks:
            tid = tr.track_id
            if tr.last_seen_s >= t:
                self._seen.setdefault(tid, t)
            else:
                self._seen.pop(tid, None)
            above = self.above_gate(tr, t)
            if above:
                self._since.setdefault(tid, t)
            else:
                self._since.pop(tid, None)
            if tid in rank:
                self._open[tid] = (self._since.get(tid, t), t, rank[tid])
            if keep and tr.state != TrackState.QUIET:
                # (below the fast amplitude, amplitude_on_m as the update's prior scales it, its
                # decisions read history: as far back as the prior lengthens the span)
                sc = _NO_PRIOR if prior is None else prior.scale(int(tr.bridge_mode_index))
                if tr.amplitude_m < self.amplitude_m * sc.amplitude_scale:
                    self._check_history(tr, t, sc.time_scale)
            ev = self._open.get(tid)
            if ev is None:
                continue
            if keep:
                self.rows.append({
                    "time_unix_s": t, "gate_since_unix_s": ev[0], "declared_unix_s": ev[1],
                    "rank": ev[2], "state": tr.state_name, "is_viv": tr.state in VIV_STATES,
                    "frequency_hz": float(tr.frequency_hz), "amplitude_m": float(tr.amplitude_m),
                    "bridge_mode_index": int(tr.bridge_mode_index), "above_gate": above})
            if tr.state == TrackState.QUIET and not above:
                del self._open[tid]  # back in QUIET and below the gate: the event is over

    def history_span_s(self, frequency_hz: float, time_scale: float = 1.0) -> float:
        """How far back the tracker's decisions for an active track at ``frequency_hz`` read its
        history at an update whose persistence prior scales the track's persistence time by
        ``time_scale`` (the wind prior; 1: none): the history the tracker keeps
        (:meth:`~vivride_ros.estimation.params.TrackerParams.history_keep_s`, the tracker's
        own: the slowest span, lengthened by the prior, plus one window, at most
        ``MAX_HISTORY_S``), s."""
        if not (math.isfinite(frequency_hz) and frequency_hz > 0):
            return MAX_HISTORY_S
        return self.params.history_keep_s(frequency_hz, time_scale)

    def _check_history(self, track: Any, time_s: float, time_scale: float = 1.0) -> None:
        """Note the time an active track's decisions read history from when this replay may
        not hold it (see the class; ``time_scale``: the update's prior for the track's mode)."""
        seen = self._seen.get(track.track_id)
        assert self._first_update_s is not None
        if seen is None or seen > self._first_update_s + self._lead_s:
            return  # (observed from after this replay began: the sequential replay saw no more)
        need = time_s - self.history_span_s(track.frequency_hz, time_scale)
        if need < seen and (self.history_from_s is None or need < self.history_from_s):
            self.history_from_s = need

    def state_of(self, track: Any, time_s: float) -> tuple[Any, ...]:
        """What later steps and rows of a track depend on beyond its estimate, for the stitch's
        signature (times in µs, compared exactly; -1 where none): its gate run's start, its open
        event and the start of the held span its declaration is judged on (from its evidence).
        (The history its release reads: :attr:`history_from_s`.)"""
        tid = track.track_id
        since = self._since.get(tid)
        ev = self._open.get(tid)
        e = track.evidence
        held = time_s - e.persistence_s if e is not None and e.persistence_s > 0 else None
        return (exact_time(since), (-1, -1, -1) if ev is None
                else (exact_time(ev[0]), exact_time(ev[1]), ev[2]), exact_time(held))


def exact_time(t: float | None) -> int:
    """A time as integer µs, for comparisons that must be exact (-1: none)."""
    return -1 if t is None else int(round(t * 1e6))


class StepRecorder:
    """The update rows and event rows of the steps in ``[keep_start_s, keep_end_s)`` of one
    replay (feed it every step: the event rows need the gate runs from the replay's start)."""

    def __init__(self, params: TrackerParams, vehicles: Sequence[str],
                 keep_start_s: float = -math.inf, keep_end_s: float = math.inf) -> None:
        self.vehicles = tuple(vehicles)
        self.keep = (keep_start_s, keep_end_s)
        self.rows: list[dict[str, Any]] = []
        self.events = EventTracks(params, keep_start_s, keep_end_s)

    def step(self, out: PipelineOutput) -> None:
        self.events.step(out)
        if self.keep[0] <= out.time_s < self.keep[1]:
            self.rows.append(row_of(out, self.vehicles))

    @property
    def event_rows(self) -> list[dict[str, Any]]:
        return self.events.rows
