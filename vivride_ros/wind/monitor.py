"""The wind branch of the pipeline: statistics, the VIV watch and the persistence prior (pure).

:class:`WindMonitor` holds the anemometers' input (:class:`~vivride_ros.wind.ingest.WindInput`)
and, at every full update of the pipeline (:meth:`WindMonitor.update`), gives a
:class:`WindReport`:

* per anemometer, its statistics over the estimator window and over 10 minutes (both ending at
  the update's time; :func:`~vivride_ros.wind.stats.wind_statistics`, from the rings' prefix
  sums: :meth:`~vivride_ros.wind.ingest.WindRing.stats_ending`) and its health (STALE without a sample for ``stale_timeout_s``, WARN when the window's samples cover less than
  :data:`~vivride_ros.wind.stats.MIN_COVERAGE` of it or input was refused since the last update;
  its clock as an accelerometer's, :func:`~vivride_ros.clock.with_clock_status`: WARN while its
  stamps are corrected, with ``clock_offset_s``/``clock_correction_s`` among its values);
* the deck's wind, the mean of the healthy anemometers' (:func:`~vivride_ros.wind.stats.
  mean_wind`), over the window and over 10 minutes;
* the VIV watch: each mode whose lock-in window (:mod:`~vivride_ros.wind.lockin`) holds the deck
  wind over the estimator window, held ``hold_s`` after the wind leaves it. A watch is an
  information, never a restriction;
* the persistence prior for the classifier (:class:`~vivride_ros.estimation.evidence.
  PersistencePrior`): ``watch_persistence_scale`` for a watched mode; ``storm_persistence_scale`` (1: off)
  (time and fast amplitude of the persistence curve) for every mode when no window holds the
  wind and the deck wind's turbulence intensity over :data:`STORM_AVERAGING_S` is at least
  ``storm_turbulence_intensity`` (held ``hold_s`` after it falls below); none without a valid
  deck wind (then the classifier is the one without anemometers).

Everything that decides something (the watch, the prior) is a function of the last estimator
window (the storm's turbulence: the last :data:`STORM_AVERAGING_S`) of wind data and of the
updates of the last ``hold_s`` (420 s in all by default, less than the catalogue's 480 s
warm-up), so a catalogue slice that warms up reproduces it. :meth:`WindMonitor.events` keeps each VIV event's mean wind (a track
out of QUIET, from its first update out of it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

from ..clock import ClockParams, ClockStatus, with_clock_status
from ..estimation.evidence import PersistencePrior, PersistenceScale
from .config import AnemometerConfig
from .ingest import WindInput
from .lockin import LockinMap, LockinWindow
from .stats import WindMean, WindStats, mean_wind

#: The convention of wind statistics, s.
TEN_MINUTES_S = 600.0
#: Averaging time of the turbulence intensity that decides the storm prior, s: over the 90 s
#: estimator window a turbulence intensity of 0.2 (integral time 10 s) reads 0.09-0.27 (0.5 and
#: 99.5 % of the windows), over 300 s 0.14-0.25, while a lock-in wind's 0.05 stays below 0.07
#: (bench/bench_wind.py's winds).
STORM_AVERAGING_S = 300.0
#: Most VIV events whose mean wind is kept at once (the tracker's tracks are fewer).
MAX_EVENT_WINDS = 64


@dataclass(frozen=True)
class WindParams:
    """Settings of the wind branch (node parameters ``wind.*`` and the estimator's window)."""

    window_s: float = 90.0
    stale_timeout_s: float = 10.0
    watch_persistence_scale: float = 0.25
    #: 1: off, and not a node parameter: above 1 it delays the VIV classification in storms,
    #: and since issue 21 the comfort restriction of classified motion follows the
    #: classification, so it could delay a SPEED_LIMIT (tests/wind/test_wind_replay.py);
    #: bench/bench_wind.py measures it at 2
    storm_persistence_scale: float = 1.0
    storm_turbulence_intensity: float = 0.12
    hold_s: float = 120.0
    #: the cadence of the statistics, watches and prior, s (node parameter
    #: ``wind_update_period_s``): computed at a full update at least this long after the last
    #: computed one, else the last report is carried (0: at every full update)
    update_period_s: float = 0.0


@dataclass(frozen=True)
class HealthInputs:
    """What an anemometer's health at one update is made of (plain data): the update's time and
    its newest sample's (s; None: none yet), the limits it was judged by, the messages refused
    since the last update, its counters' values then, its topic, type, height and clock."""

    now_s: float
    newest_s: float | None
    stale_timeout_s: float
    window_s: float
    refused: int
    counters: dict[str, Any]
    topic: str
    type_name: str
    height_m: float
    clock: ClockStatus
    #: (start, end) stamps, s, of the longest silence (no sample for more than
    #: ``stale_timeout_s``) since the last report that no report saw as STALE (None: none)
    silence: tuple[float, float] | None = None


def _health_level(h: HealthInputs, win: WindStats) -> tuple[str, str]:
    """The level of an anemometer's health before its clock is taken in, and its text's
    beginning."""
    if h.newest_s is None:
        return "STALE", "no wind data yet"
    if h.now_s - h.newest_s > h.stale_timeout_s:
        return "STALE", f"no wind sample for {h.now_s - h.newest_s:.0f} s"
    if not win.valid:
        return "WARN", ""
    return "OK", ""


def health_text(h: HealthInputs, win: WindStats, ten: WindStats) -> tuple[str, dict[str, Any]]:
    """An anemometer's /diagnostics message and values at one update (written when they are
    read: a replay reads few of them)."""
    level, msg = _health_level(h, win)
    if level != "STALE":
        msg = f"{win.describe()} ({h.window_s:g} s); 10 min: {ten.describe()}"
        if level == "WARN":
            msg += f"; samples cover {win.coverage:.0%} of the window"
    c = h.counters
    if h.refused:
        msg += (f"; {h.refused} message(s) refused since the last update (decode "
                f"{c['decode_errors']}, stamp {c['stamp_rejected']}, implausible "
                f"{c['implausible']}, late or repeated {c['out_of_order']} in all)")
    if h.silence is not None:
        a, b = h.silence
        msg += f"; no wind sample for {b - a:.0f} s ({a:.1f} to {b:.1f} s) since the last report"
    values: dict[str, Any] = {"kind": "anemometer", **c, "topic": h.topic, "type": h.type_name,
                              # (recorded and reported, not used: docs/wind.md "Height")
                              "height_m": f"{h.height_m:g}",
                              "last_sample_time_s": "none" if h.newest_s is None
                              else f"{h.newest_s:.3f}",
                              "window_coverage": f"{win.coverage:.2f}"}
    if h.silence is not None:
        values["silence_s"] = f"{h.silence[1] - h.silence[0]:.1f}"
    for tag, s in (("", win), ("10min_", ten)):
        values[f"{tag}speed_mps"] = f"{s.speed_mps:.2f}"
        values[f"{tag}direction_deg"] = f"{s.direction_deg:.1f}"
        values[f"{tag}turbulence_intensity"] = f"{s.turbulence_intensity:.3f}"
    # (as an accelerometer's; its text depends on the level only by STALE, which neither a
    # refusal nor a silence changes: the level itself is health_level's)
    _, msg = with_clock_status(level, msg, h.clock)
    values.update(h.clock.values())
    return msg, values


def health_level(h: HealthInputs, win: WindStats) -> str:
    """An anemometer's health level at one update (OK, WARN, STALE, or its clock's ERROR): WARN
    at least when input was refused or a silence went unseen since the last report; its clock
    taken in as an accelerometer's (:func:`~vivride_ros.clock.with_clock_status`)."""
    level, _ = _health_level(h, win)
    if (h.refused or h.silence is not None) and level == "OK":
        level = "WARN"
    return with_clock_status(level, "", h.clock)[0]


@dataclass(frozen=True)
class AnemometerReport:
    """One anemometer at one update: health (OK, WARN, STALE), its statistics; its
    /diagnostics ``message`` and ``values`` (:func:`health_text` of ``health``, written when
    first read)."""

    id: str
    level: str
    window: WindStats
    ten_minute: WindStats
    health: HealthInputs

    @cached_property
    def _text(self) -> tuple[str, dict[str, Any]]:
        return health_text(self.health, self.window, self.ten_minute)

    @property
    def message(self) -> str:
        return self._text[0]

    @property
    def values(self) -> dict[str, Any]:
        return self._text[1]


@dataclass(frozen=True)
class Watch:
    """A VIV watch: the deck wind lies in ``window`` (``held``: it left it less than
    ``hold_s`` ago; ``wind`` is then the last wind that lay in it)."""

    window: LockinWindow
    mode_frequency_hz: float
    wind: WindStats
    since_s: float
    held: bool
    persistence_scale: float

    @property
    def text(self) -> str:
        """``V8 lock-in wind: 7.9 m/s from 278°`` (the dashboard's and /diagnostics' line)."""
        held = " (held)" if self.held else ""
        return (f"{self.window.mode} lock-in wind: {self.wind.speed_mps:.1f} m/s from "
                f"{self.wind.direction_deg:.0f}\N{DEGREE SIGN}{held}")


@dataclass(frozen=True)
class EventWind:
    """The mean deck wind over a VIV event so far (a track out of QUIET since ``since_s``)."""

    track_id: int
    mode_index: int
    since_s: float
    wind: WindStats


@dataclass(frozen=True)
class WindReport:
    """The wind at one full update (maps onto vivride_msgs/WindState)."""

    time_s: float
    anemometers: tuple[AnemometerReport, ...]
    deck: WindStats
    deck_10min: WindStats
    watches: tuple[Watch, ...] = ()
    #: the prior's scale for every mode without a watch (1, or storm_persistence_scale)
    persistence_scale: float = 1.0
    prior: PersistencePrior | None = None
    events: tuple[EventWind, ...] = ()

    def watch_for(self, mode_index: int) -> Watch | None:
        return next((w for w in self.watches if w.window.mode_index == mode_index), None)


@dataclass
class _WatchState:
    since_s: float
    last_in_s: float
    wind: WindStats


@dataclass
class _EventState:
    since_s: float
    mode_index: int
    mean: WindMean = field(default_factory=WindMean)


class WindMonitor:
    """The wind branch (see the module docstring). ``modes``: (name, frequency_hz) of the bridge
    file's modes, in index order; ``deck_axis_azimuth_deg``: the bridge file's (None: unknown,
    incidences NaN)."""

    def __init__(self, anemometers: Sequence[AnemometerConfig], params: WindParams = WindParams(),
                 lockin: LockinMap | None = None,
                 modes: Sequence[tuple[str, float]] = (),
                 deck_axis_azimuth_deg: float | None = None,
                 resolve: Callable[[str], str] | None = None,
                 stamp_future_tolerance_s: float = 5.0,
                 stamp_past_tolerance_s: float = 60.0,
                 clock: ClockParams | None = None) -> None:
        kw: dict[str, Any] = {} if resolve is None else {"resolve": resolve}
        self.input = WindInput(anemometers, stamp_future_tolerance_s=stamp_future_tolerance_s,
                               stamp_past_tolerance_s=stamp_past_tolerance_s, clock=clock, **kw)
        self.params = params
        self.lockin = lockin if lockin is not None else LockinMap()
        self.modes = tuple(modes)
        self.deck_axis_azimuth_deg = deck_axis_azimuth_deg
        self._watches: dict[int, _WatchState] = {}  # window index -> state
        self._events: dict[int, _EventState] = {}  # track id -> its event's wind
        self._refused_seen: dict[str, int] = {}
        #: anemometer id -> its newest sample's stamp at the last report (silences: _silence)
        self._newest_seen: dict[str, float | None] = {}
        self._turbulent_s: float | None = None  # the last update at high turbulence (storm)
        #: anemometer id -> its topic (absolute)
        self._topics = {x.config.id: t for t, x in self.input.by_topic.items()}
        self.last: WindReport | None = None
        #: called first at every update: a reader that holds anemometer messages back hands
        #: them to :attr:`input` there (``vivride replay``: what came before the update)
        self.source: Callable[[], None] | None = None

    # -- the report of an update ----------------------------------------------------------------
    def due(self, now_s: float) -> bool:
        """Whether the full update at ``now_s`` computes the wind afresh: the first, the first
        at or after each multiple of ``update_period_s`` in data time (a grid, so a catalogue
        slice computes at the same updates as the whole archive once warmed up), one before
        the last computed report (a restart on a clock that went back); every one at 0."""
        p = self.params.update_period_s
        if self.last is None or p <= 0.0:
            return True
        last = self.last.time_s
        return now_s < last or math.floor(now_s / p + 1e-9) > math.floor(last / p + 1e-9)

    def update(self, now_s: float) -> WindReport:
        """Statistics, health, watches and prior at the full update at ``now_s`` (data time),
        when it is due (:meth:`due`); else the last report, as it was (its ``time_s``, the end
        of its statistics, tells its age), with its pending messages still held (judged at the
        next due update, in arrival order, as they would have been now)."""
        if not self.due(now_s):
            return self.last  # type: ignore[return-value]
        p = self.params
        axis = self.deck_axis_azimuth_deg
        prev_s = self.last.time_s if self.last is not None else -math.inf
        if self.source is not None:
            self.source()
        self.input.flush()
        reports, storm = [], []
        # (the storm's turbulence decides nothing while the storm prior is off)
        stormy = p.storm_persistence_scale != 1.0
        for a in self.input.anemometers.values():
            ring = a.ring  # (prefix sums: each statistic in O(1), whatever its length)
            win, ten = ring.stats_ending(now_s, (p.window_s, TEN_MINUTES_S), axis)
            reports.append(self._health(a, now_s, win, ten, prev_s))
            if stormy and reports[-1].level != "STALE":
                storm.append(ring.stats(now_s - STORM_AVERAGING_S, now_s, STORM_AVERAGING_S))
        healthy = [r for r in reports if r.level != "STALE"]
        deck = mean_wind([r.window for r in healthy], axis, p.window_s)
        deck10 = mean_wind([r.ten_minute for r in healthy], axis, TEN_MINUTES_S)
        watches = self._watch(now_s, deck)
        turbulent = stormy and (mean_wind(storm).turbulence_intensity
                                >= p.storm_turbulence_intensity)
        if deck.valid and turbulent:
            self._turbulent_s = now_s
        elif not deck.valid or (self._turbulent_s is not None
                                and now_s - self._turbulent_s > p.hold_s):
            self._turbulent_s = None
        prior, scale = None, 1.0
        if deck.valid:
            by_mode = {w.window.mode_index: PersistenceScale(w.persistence_scale)
                       for w in watches}
            if not watches and self._turbulent_s is not None:
                scale = p.storm_persistence_scale
            if by_mode or scale != 1.0:
                prior = PersistencePrior(by_mode, PersistenceScale(scale, scale))
        self.last = WindReport(now_s, tuple(reports), deck, deck10, watches, scale, prior)
        return self.last

    def _silence(self, a: Any, prev_s: float) -> tuple[float, float] | None:
        """The longest silence of ``a`` (consecutive samples more than ``stale_timeout_s``
        apart) among its samples since its newest at the last report (at ``prev_s``) that the
        last report could not see as STALE (it began less than ``stale_timeout_s`` before it):
        a silence between two reports is reported whatever the cadence. Searched only when the
        samples since then span more than ``stale_timeout_s``."""
        timeout = self.params.stale_timeout_s
        newest = a.ring.newest_s
        seen = self._newest_seen.get(a.config.id)
        self._newest_seen[a.config.id] = newest
        if newest is None or (seen is not None and newest - seen <= timeout):
            return None
        gap = a.ring.longest_gap(seen if seen is not None else -math.inf)
        if gap is None or gap[1] - gap[0] <= timeout or gap[0] + timeout <= prev_s:
            return None
        return gap

    def _health(self, a: Any, now_s: float, win: WindStats, ten: WindStats,
                prev_s: float = -math.inf) -> AnemometerReport:
        c = a.counters
        p = self.params
        refused = c.refused - self._refused_seen.get(a.config.id, 0)
        self._refused_seen[a.config.id] = c.refused
        h = HealthInputs(now_s, a.ring.newest_s, p.stale_timeout_s, p.window_s, refused,
                         c.values(), self._topics.get(a.config.id, a.config.topic),
                         a.type_name or "unknown", a.config.height_m,
                         self.input.clocks[a.config.id].status(a.config.id),
                         self._silence(a, prev_s))
        return AnemometerReport(a.config.id, health_level(h, win), win, ten, h)

    def _watch(self, now_s: float, deck: WindStats) -> tuple[Watch, ...]:
        """The watches at ``now_s``: windows that hold the deck wind, or held it within
        ``hold_s``; one per mode (its first window in the file's order)."""
        p = self.params
        if not deck.valid:
            self._watches.clear()
            return ()
        out: dict[int, Watch] = {}
        for k, w in enumerate(self.lockin.windows):
            st = self._watches.get(k)
            if w.contains(deck):
                if st is None:
                    st = self._watches[k] = _WatchState(now_s, now_s, deck)
                st.last_in_s, st.wind = now_s, deck
            elif st is not None and now_s - st.last_in_s > p.hold_s:
                del self._watches[k]
                st = None
            if st is None or w.mode_index in out:
                continue
            f = self.modes[w.mode_index][1] if 0 <= w.mode_index < len(self.modes) else math.nan
            out[w.mode_index] = Watch(w, f, st.wind, st.since_s, st.last_in_s < now_s,
                                      p.watch_persistence_scale)
        return tuple(out[i] for i in sorted(out))

    # -- events ---------------------------------------------------------------------------------
    def events(self, report: WindReport, tracks: Sequence[Any]) -> WindReport:
        """``report`` with each VIV event's mean deck wind after this update's tracks
        (objects with ``track_id``, ``state`` (0: QUIET), ``bridge_mode_index``,
        ``event_start_s``): a track out of QUIET adds the update's deck wind to its event's."""
        live = {}
        for t in tracks:
            if int(t.state) == 0:
                continue
            st = self._events.get(t.track_id)
            if st is None:
                if len(self._events) >= MAX_EVENT_WINDS:
                    continue
                start = t.event_start_s if t.event_start_s is not None else report.time_s
                st = self._events[t.track_id] = _EventState(float(start), int(t.bridge_mode_index))
            st.mode_index = int(t.bridge_mode_index)
            st.mean.add(report.deck)
            live[t.track_id] = st
        self._events = live
        if not live and not report.events:  # (no event: the report as it is, not a copy)
            self.last = report
            return report
        ev = tuple(EventWind(k, st.mode_index, st.since_s,
                             st.mean.result(self.deck_axis_azimuth_deg, self.params.window_s))
                   for k, st in sorted(live.items()))
        self.last = replace(report, events=ev)
        return self.last
