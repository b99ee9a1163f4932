"""What a vehicle entering now would feel over its crossing (issue 21), pure (no ROS).

The comfort limits are limits over a crossing: OVTV is an r.m.s. over the exposure and MSDV
integrates over it (ISO 2631-1 §6.2 and Annex D; the paper evaluates both over the crossing
time ``L / v``: 74 s at 80 km/h, 148 s at 40 km/h on 1650 m). A narrow-band deck motion whose
envelope ``A(t)`` wanders weighs over a crossing like a steady tone of its equivalent amplitude
``sqrt(mean A^2)`` over that time (a tone's mean square is ``A^2 / 2`` at every instant), not
like its peak: buffeting of r.m.s. ``sigma`` has ``mean A^2 = 2 sigma^2``.

So the policy judges comfort on, per candidate speed ``v``:

* a component that is *sustained* — classified as VIV (a self-sustained lock-in), or whose growth
  has been significant for ``AdvisoryConfig.sustained_growth_s`` (a growing lock-in the
  classifier has not named yet), and stays so while its amplitude holds
  (:meth:`ExposureHistory.note_growth`) — at its amplitude of now: it stays, so the next vehicle feels it
  all the way (and the closure forecast covers its growth);
* any other component at its equivalent amplitude over the last crossing time ``L / v``, from the
  amplitudes of now of the last ``L / v`` (:func:`equivalent_amplitude_m`, :class:`ExposureHistory`).

Closure is not judged here: it stays a limit on the amplitude of now (:mod:`~vivride_ros.advisory`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .advisory import AdvisoryConfig, CrossingMotion
from .buffeting import growth_beyond_chance
from .estimation.nowcast import ComponentNow
from .safety import ComponentStatus

#: Histories kept at most (components plus those just ended), then the oldest are dropped.
MAX_HISTORIES = 64
#: A history whose component ended is kept this long for a component that takes it over (a peak
#: the tracker starts to follow gets a track id; a track re-found after a short loss), s.
KEEP_ENDED_S = 30.0
#: Before the full window, comfort waits for a component whose support leaves a configured
#: mode closer than this many cycles (:func:`waiting_for_hz`): the fit's response to it can
#: then reach 0.8-1.4 of its amplitude (:func:`~vivride_ros.estimation.nowcast.leak_bound`). At 2
#: cycles (RESOLVE_CYCLES) the same buffeting starts waited (40 starts at 12 mm, seeds 30-69,
#: 60 s each: 7 unfounded either way, main 23) and lock-ins beside a quiet mode waited twice
#: as long (0.276 + 0.328 Hz started inside: SPEED_LIMIT at 81.5 s, at 1.5 at 41.5 s).
WAIT_CYCLES = 1.5
#: A growth is established only on at least this many amplitudes of now over its time
#: (:meth:`ExposureHistory.followed`; the growth rate's line needs 4, GrowthHistory).
FOLLOWED_POINTS = 4
#: Amplitudes of now kept for the modes' levels before a rise (several dozen components over
#: two longest crossing times at one update per 5 s), at most.
MAX_LEVELS = 4096


def _samples(t_s: np.ndarray, amplitude_m: np.ndarray, std_m: np.ndarray, support_s: np.ndarray,
             windows_s: np.ndarray) -> tuple[list[float], list[float], list[float], list[float],
                                             list[float], np.ndarray]:
    """The samples as plain floats (a few dozen samples and windows per call, every step), with
    each square's variance ``4 A^2 s^2 + 4 s^4`` (``s`` the 1-sigma of each quadrature of a
    complex Gaussian error, so of the amplitude), and the windows as an array."""
    t = np.asarray(t_s, dtype=float).tolist()
    a = np.asarray(amplitude_m, dtype=float).tolist()
    sd = np.asarray(std_m, dtype=float).tolist()
    sup = np.asarray(support_s, dtype=float).tolist()
    v = [4.0 * x * x * e * e + 4.0 * e**4 for x, e in zip(a, sd)]
    return t, a, sd, sup, v, np.atleast_1d(np.asarray(windows_s, dtype=float))


def _equivalents(ms: list[float], var: list[float], cover: list[float], windows_s: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(equivalent amplitude m, its 1-sigma m, coverage) per window from the mean squares and
    their variances (NaN and no coverage without samples): the 1-sigma is ``sqrt(M + sd M) -
    sqrt(M)``."""
    if not ms:
        nan = np.full(windows_s.shape, math.nan)
        return nan, nan, np.zeros(windows_s.shape)
    m = np.maximum(np.array(ms), 0.0)
    eq = np.sqrt(m)
    return eq, np.sqrt(m + np.sqrt(np.maximum(np.array(var), 0.0))) - eq, np.array(cover)


def equivalent_amplitude_m(t_s: np.ndarray, amplitude_m: np.ndarray, amplitude_std_m: np.ndarray,
                           support_s: np.ndarray, end_s: float, windows_s: np.ndarray,
                           observed_since_s: float = math.inf
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Equivalent amplitude ``sqrt(mean A^2)`` of an envelope over the windows ``(end_s - T,
    end_s]`` for each ``T`` in ``windows_s``, from amplitudes of now (m) at times ``t_s``
    (ascending, ``<= end_s``) with their 1-sigma and fit supports (s). Returns
    ``(amplitude m, its 1-sigma m, fraction of the window the samples cover)`` per window.

    Each amplitude of now stands for the data its fit saw: the ``support_s`` before it, up to
    the previous sample. Before the first sample, from ``observed_since_s`` on (the deck was
    observed and the component was not there to be followed: it was no larger than when it was
    first found), the first sample stands for the time too. Any other time no sample covers
    (before the deck was observed: a start, a gap in the data) is unknown: the window's mean
    square is then that of the time the samples stand for — the crossing that ended now over
    what there is, as the truth's oracle takes it (``scenarios.truth.equivalent_envelope_m``);
    with one sample, the equivalent is the amplitude of now. (Taken at the largest amplitude
    in the window, as before, a buffeting peak in the first seconds after a start weighed for
    the whole crossing: on bench_decision's 12 mm stream, '0.033 m now, 0.047 m equivalent over
    a 132 s crossing' 35 s after the start, a restriction the truth does not found.)

    The mean square ``M`` of the window is the time-weighted mean of ``A_i^2`` (not debiased:
    ``E[A_i^2]`` exceeds the true square by the noise power, on the safe side). Its variance:
    each ``A_i^2`` has ``v_i = 4 A_i^2 s_i^2 + 4 s_i^4`` (``s_i`` its 1-sigma: of each
    quadrature of a complex Gaussian error, so of the amplitude), errors are shared by the samples within one support (overlapping fits)
    and independent beyond (fits of disjoint data), so ``var M = sum_i c_i min(max(c_i,
    support_i), T) v_i / T^2`` (``c_i`` the time sample ``i`` stands for); the time a sample is copied into
    carries that sample's error in full. The 1-sigma of the amplitude is ``sqrt(M + sd M) -
    sqrt(M)`` (``sd M / (2 sqrt M)`` for a small error, finite at M = 0). For one window of one
    support this is the amplitude of now and its own sigma. With unknown time, ``M`` and its
    variance are those of the known part (its duration in place of ``T``).
    """
    t, a, _, sup, v, w = _samples(t_s, amplitude_m, amplitude_std_m, support_s, windows_s)
    if not t:
        return _equivalents([], [], [], w)
    n = len(t)
    lo = [max(t[i] - sup[i], t[i - 1] if i else -math.inf) for i in range(n)]  # (lo_i, t_i]
    ms_out, var_out, cover_out = [], [], []
    for T in w.tolist():
        start = end_s - T
        acc = var = covered = 0.0
        fill = n - 1  # the largest amplitude the window holds (the newest when it holds none)
        for i in range(n - 1, -1, -1):
            if t[i] <= start:
                break
            c = t[i] - max(lo[i], start)
            if c > 0.0:
                acc += c * a[i] * a[i]
                var += c * min(max(c, sup[i]), T) * v[i]
                covered += c
            if a[i] > a[fill] or t[fill] <= start:
                fill = i
        # before the first sample, while observed: the first sample's amplitude
        first = max(lo[0] - max(start, observed_since_s), 0.0)
        acc += first * a[0] * a[0]
        var += first * first * v[0]
        known = covered + first
        if known > 0.0:  # the rest (before the data: a start) weighs as the data seen do
            ms_out.append(acc / known)
            var_out.append(var / (known * known))
        else:  # (a window that ends before its own sample: that sample)
            ms_out.append(a[fill] * a[fill])
            var_out.append(v[fill])
        cover_out.append(min(known / T, 1.0))
    return _equivalents(ms_out, var_out, cover_out, w)


def band_equivalent_m(t_s: np.ndarray, band_m: np.ndarray, band_std_m: np.ndarray,
                      support_s: np.ndarray, end_s: float, windows_s: np.ndarray,
                      observed_since_s: float = math.inf
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Equivalent amplitude ``sqrt(mean A^2)`` over the windows ``(end_s - T, end_s]`` from
    the band equivalents of the fits (:attr:`~vivride_ros.estimation.nowcast.ComponentNow.
    band_amplitude_m`: ``sqrt(mean A^2)`` over each band's span ``support_s`` — the fit's
    support, or at a start all the data since, :attr:`~vivride_ros.estimation.nowcast.
    ComponentNow.band_support_s` — up to its time ``t_s``, ascending, ``<= end_s``), m, with
    their 1-sigma; returns as :func:`equivalent_amplitude_m`.

    The window is tiled back from ``end_s`` with disjoint supports: the sample whose support
    holds the tile's end (the oldest at or after it) stands for its support, down to the
    window's start; the tiles' data are disjoint, so their errors are independent: ``var M =
    sum_j L_j^2 v_j / T^2`` (``L_j`` the tile's length, ``v_j = 4 B_j^2 s_j^2 + 4 s_j^4`` as
    for an amplitude of now). Time no support holds (a gap between samples longer than a
    support) is left out; before the first sample the first sample stands for the time the
    deck was observed (``observed_since_s``), the rest is unknown (the mean square is that of
    the known part), as in :func:`equivalent_amplitude_m`. Unlike a mean of squared endpoint
    fits, this holds no extrapolation's inflation (module :mod:`~vivride_ros.estimation.
    meansquare`)."""
    t, b, _, sup, v, w = _samples(t_s, band_m, band_std_m, support_s, windows_s)
    if not t:
        return _equivalents([], [], [], w)
    n = len(t)
    ms_out, var_out, cover_out = [], [], []
    for T in w.tolist():
        start = end_s - T
        acc = var = known = 0.0
        end, j = end_s, n - 1
        while end > start and j >= 0:
            while j > 0 and t[j - 1] >= end:  # the oldest sample at or after the tile's end
                j -= 1
            if t[j] < end:  # (end after every remaining sample: a gap; from the newest before)
                end = t[j]
            lo = max(t[j] - sup[j], start)
            if lo < end:
                length = end - lo
                acc += length * b[j] * b[j]
                var += length * length * v[j]
                known += length
            end = t[j] - sup[j]
            j -= 1
        first = max(min(end, t[0] - sup[0]) - max(start, observed_since_s), 0.0)
        acc += first * b[0] * b[0]
        var += first * first * v[0]
        known += first
        if known > 0.0:
            ms_out.append(acc / known)
            var_out.append(var / (known * known))
        else:
            ms_out.append(b[-1] * b[-1])
            var_out.append(v[-1])
        cover_out.append(min(known / T, 1.0))
    return _equivalents(ms_out, var_out, cover_out, w)


def _sample(c: ComponentNow) -> tuple[float, float, float, float, float, float, float]:
    """What a history records of an amplitude of now (:attr:`_History.samples`); the band's
    span is the fit's support unless the band covers more (a start:
    :attr:`~vivride_ros.estimation.nowcast.ComponentNow.band_support_s`)."""
    span = c.band_support_s if math.isfinite(c.band_support_s) else c.support_s
    return (c.time_s, c.amplitude_m, c.amplitude_std_m, c.support_s, c.band_amplitude_m,
            c.band_amplitude_std_m, span)


@dataclass
class _History:
    key: int
    frequency_hz: float
    #: (time s, amplitude m, its 1-sigma m, support s, band equivalent m, its 1-sigma m, the
    #: band's span s), ascending in time
    samples: list[tuple[float, float, float, float, float, float, float]] = field(
        default_factory=list)
    #: its amplitude when its growth became established (:meth:`ExposureHistory.note_growth`)
    grown_at_m: float | None = None
    #: the last time its growth was significant, s
    growing_at_s: float = -math.inf
    #: the last full update at which it was sustained (classified as VIV, or marked grown), s:
    #: its equivalent after that is taken from the samples since (:meth:`ExposureHistory.equivalent`)
    sustained_at_s: float = -math.inf


class ExposureHistory:
    """Each component's amplitudes of now over the last ``span_s`` (the longest crossing time).

    Keyed by component key, and followed by frequency: a component whose key has no history
    (or, for an untracked peak, whose key is reused, a history at another frequency) takes over the history
    within ``match_hz`` of its frequency that no live component holds — the same motion under a
    new key (a peak the tracker starts to follow, a track re-found). Bounded: samples of the last
    ``span_s`` (plus one), ``MAX_HISTORIES`` histories, ended ones kept ``KEEP_ENDED_S``.
    """

    def __init__(self, span_s: float, match_hz: float, damping_ratio: float = 0.005,
                 rate_window_s: float = 50.0) -> None:
        self.span_s = float(span_s)
        self.match_hz = float(match_hz)
        #: the least damped buffeting mode's damping ratio and the growth rate's fit window, s:
        #: the growth a buffeting envelope shows by chance (:meth:`established`)
        self.damping_ratio = float(damping_ratio)
        self.rate_window_s = float(rate_window_s)
        self._by_key: dict[int, _History] = {}
        self._ended: list[_History] = []
        #: the start of the current stretch of full updates with evidence (:meth:`observed`)
        self.observed_since_s = math.inf
        self._observed_until_s = -math.inf
        #: every recorded (time s, frequency Hz, amplitude m, key) of the last ``2 span_s``,
        #: whatever its key: a mode's level before a rise (:meth:`level_before_m`), also while
        #: the estimator lost it and found it again under another key; a key's updates
        #: (:meth:`followed`)
        self._levels: deque[tuple[float, float, float, int]] = deque(maxlen=MAX_LEVELS)

    def observed(self, time_s: float, period_s: float, evidence: bool) -> None:
        """Note a full update at ``time_s``: with ``evidence`` (the estimator held a full
        window, so every component the deck held was followed) the deck is observed since the
        stretch of such updates began (``period_s`` apart at most), else not."""
        if not evidence:
            self.observed_since_s = math.inf
        elif not (time_s - self._observed_until_s <= period_s + 1e-6 and time_s >= self._observed_until_s):
            self.observed_since_s = time_s
        self._observed_until_s = time_s if evidence else -math.inf

    def add(self, now: Sequence[ComponentNow], live: Mapping[int, float]) -> None:
        """Record the amplitudes of now of a full update. ``live``: every component's key and
        frequency at this update (also those not estimated now, whose histories are theirs)."""
        if not now:
            self._forget(live, math.nan)
            return
        t_now = max(c.time_s for c in now)
        claimed: dict[int, _History] = {}
        pending = []
        for c in now:
            h = self._by_key.get(c.key)
            if h is not None and self._same(c.key, h, c.frequency_hz):
                claimed[c.key] = h
            else:
                pending.append(c)
        # the histories a pending component may take over: ended ones, and those whose key now
        # names another motion (its frequency moved away), nearest in frequency first
        free = [h for h in self._ended] + [
            h for k, h in self._by_key.items()
            if k not in claimed and not (k in live and self._same(k, h, live[k]))]
        for c in pending:
            near = [h for h in free if abs(h.frequency_hz - c.frequency_hz) <= self.match_hz]
            if near:
                h = min(near, key=lambda x: abs(x.frequency_hz - c.frequency_hz))
                free.remove(h)
            else:
                h = _History(c.key, c.frequency_hz)
            h.key = c.key
            claimed[c.key] = h
        for c in now:
            h = claimed[c.key]
            if h.samples and c.time_s <= h.samples[-1][0]:
                continue
            h.frequency_hz = c.frequency_hz
            self._levels.append((c.time_s, c.frequency_hz, c.amplitude_m, c.key))
            if waiting_for_hz(c, self):
                continue  # (the sum of modes it cannot tell apart: not its envelope's sample)
            h.samples.append(_sample(c))
            # keep the newest sample older than the span too: it stands for the window's start
            while len(h.samples) > 2 and h.samples[1][0] <= c.time_s - self.span_s:
                h.samples.pop(0)
        while self._levels and self._levels[0][0] < t_now - 2.0 * self.span_s:
            self._levels.popleft()
        # histories of live components not estimated now (minor ones) stay theirs
        for k, h in self._by_key.items():
            if k not in claimed and k in live and self._same(k, h, live[k]):
                claimed[k] = h
        ended = [h for h in list(self._ended) + list(self._by_key.values())
                 if all(h is not x for x in claimed.values())]
        self._by_key = claimed
        self._ended = ended
        self._forget(live, t_now)

    def _same(self, key: int, h: _History, frequency_hz: float) -> bool:
        """Is ``h`` the history of component ``key`` at ``frequency_hz``? A track's id names one
        motion for good (its frequency may wander); an untracked key (< 0) is reused, so there
        the frequency must match."""
        return h.key == key and (key > 0 or abs(h.frequency_hz - frequency_hz) <= self.match_hz)

    def _forget(self, live: Mapping[int, float], t_now: float) -> None:
        if math.isfinite(t_now):
            self._ended = [h for h in self._ended
                           if h.samples and h.samples[-1][0] >= t_now - KEEP_ENDED_S]
        else:
            self._by_key = {k: h for k, h in self._by_key.items() if k in live}
        excess = len(self._by_key) + len(self._ended) - MAX_HISTORIES
        if excess > 0:
            self._ended.sort(key=lambda h: h.samples[-1][0] if h.samples else -math.inf)
            del self._ended[:excess]

    def level_before_m(self, frequency_hz: float, end_s: float) -> float:
        """Root-mean-square amplitude, m, of the amplitudes of now recorded within ``match_hz``
        of ``frequency_hz`` (any component: the same mode under another key too) over the
        ``span_s`` up to ``end_s``; with none there, 0 if the deck was observed at ``end_s``
        (no motion there for the estimator to follow), else (a start, a gap) NaN: no level is
        known."""
        lo = end_s - self.span_s
        amps = [a for t, f, a, _ in self._levels
                if lo < t <= end_s and abs(f - frequency_hz) <= self.match_hz]
        if amps:
            return math.sqrt(math.fsum(a * a for a in amps) / len(amps))
        return 0.0 if self.observed_since_s <= end_s else math.nan

    def established(self, status: ComponentStatus, after_s: float, growth_sigma: float) -> bool:
        """Is ``status``'s growth established: significant for ``after_s`` (its own fit's test,
        ``status.growing_for_s``) and beyond what buffeting does by chance
        (:func:`~vivride_ros.buffeting.growth_beyond_chance` at ``growth_sigma``, its level the
        root-mean-square amplitude at its frequency before the growth began, :meth:`level_before_m`:
        before the rate's window that first found it significant, ``rate_window_s`` before
        ``growing_for_s``, since the rise it found lies in that window; after a start without
        one, its first recorded amplitude), and followed over that time (:meth:`followed`)? A
        buffeting envelope
        rises significantly by its fit's own test for tens of seconds a few times an hour; a
        lock-in's growth passes both."""
        if status.growing_for_s < after_s or not self.followed(status, after_s):
            return False
        now = status.now
        end = now.time_s - status.growing_for_s - self.rate_window_s
        level = self.level_before_m(now.frequency_hz, end)
        if not math.isfinite(level):  # (a start: no level before the rise; the first seen)
            h = self._by_key.get(status.key)
            level = h.samples[0][1] if h is not None and h.samples else now.amplitude_m
        return growth_beyond_chance(now.growth_rate_m_s, now.growth_rate_std_m_s, level,
                                    now.frequency_hz, self.damping_ratio, self.rate_window_s,
                                    growth_sigma)

    def followed(self, status: ComponentStatus, after_s: float) -> bool:
        """Were ``status``'s amplitudes of now recorded (full updates) over its growth: at least
        ``FOLLOWED_POINTS`` in its last ``after_s``, and one ``after_s`` back? A component near no
        limit is not re-estimated at every update (the pipeline carries its last status), and
        its growth's start is kept meanwhile, so "significant for 30 s" can rest on two fits
        30 s apart: on bench_decision's 12 mm starts (seed 24) a 0.583 Hz component estimated
        42 and 72 s after the start (8.5 and 22.5 mm; the fit's own trend 1.5 +- 0.25 mm/s) was
        "growing ... not yet classified" at 0.032 m for a true equivalent of 13 mm, three
        unfounded SPEED_LIMITs. The growth rate's own line needs as many points
        (:class:`~vivride_ros.safety.GrowthHistory`)."""
        now = status.now
        times = [t for t, _, _, k in self._levels
                 if k == now.key and now.time_s - status.growing_for_s - 1e-6 <= t <= now.time_s]
        times.append(now.time_s)
        recent = {t for t in times if t >= now.time_s - after_s - 1e-6}
        return len(recent) >= FOLLOWED_POINTS and min(times) <= now.time_s - after_s + 1e-6

    def note_growth(self, statuses: Sequence[ComponentStatus], after_s: float,
                    growth_sigma: float) -> None:
        """At a full update: a component whose growth has been significant for ``after_s`` is
        marked (at its amplitude of now); the mark stays until its decay is significant (a
        growth rate below ``-growth_sigma`` of its 1-sigma: the envelope falls, as a buffeting
        one does after a rise), or until ``span_s`` (the longest crossing time) has passed
        since its growth was last significant: a lock-in that grew and now holds stays
        sustained while the crossing windows still hold its growth, and after that its
        equivalent over the crossing is its amplitude (a buffeting envelope that rose and
        wanders is judged on its mean square again)."""
        for st in statuses:
            h = self._by_key.get(st.key)
            if h is None:
                continue
            g, g_sd = st.now.growth_rate_m_s, st.now.growth_rate_std_m_s
            t = st.now.time_s
            if st.growing_for_s > 0.0:
                h.growing_at_s = max(h.growing_at_s, t)
            if self.established(st, after_s, growth_sigma):
                if h.grown_at_m is None:
                    h.grown_at_m = st.now.amplitude_m
            elif h.grown_at_m is not None and (
                    t - h.growing_at_s > self.span_s
                    or (math.isfinite(g)
                        and g < -growth_sigma * max(g_sd if math.isfinite(g_sd) else 0.0, 0.0))):
                h.grown_at_m = None
            if st.classified or h.grown_at_m is not None:
                h.sustained_at_s = max(h.sustained_at_s, t)

    def grown(self, key: int) -> bool:
        """Is component ``key`` marked by :meth:`note_growth`?"""
        h = self._by_key.get(key)
        return h is not None and h.grown_at_m is not None

    def samples(self, key: int) -> list[tuple[float, float, float, float, float, float, float]]:
        """The recorded (time s, amplitude m, 1-sigma m, support s, band equivalent m, its
        1-sigma m, the band's span s) of component ``key``."""
        h = self._by_key.get(key)
        return list(h.samples) if h is not None else []

    def equivalent(self, now: ComponentNow, windows_s: np.ndarray, band: bool = True
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The equivalent amplitude of component ``now.key`` over each window ending at
        ``now.time_s``, its newest estimate included (a safety step's, not yet recorded): from
        the band equivalents of its fits (:func:`band_equivalent_m`) where every sample holds
        one (and ``band``), else from its amplitudes of now (:func:`equivalent_amplitude_m`).

        Only the samples since the component was last sustained count (a lock-in released by
        the classifier, or a growth mark that ended): while sustained it was judged on its
        amplitude of now, and the motion it had then is not a stationary envelope to average
        (a decayed lock-in's past would restrict a quiet deck for a crossing time). The first
        sample since stands for the time before it, as the first sample of an observed deck
        does (:func:`equivalent_amplitude_m`)."""
        h = self._by_key.get(now.key)
        ok = h is not None and self._same(now.key, h, now.frequency_hz)
        after = h.sustained_at_s if ok else -math.inf
        pts = [p for p in (h.samples if ok else ()) if after < p[0] < now.time_s]
        pts.append(_sample(now))
        arr = np.array(pts, dtype=float)
        if band and np.all(np.isfinite(arr[:, 4:6])):
            return band_equivalent_m(arr[:, 0], arr[:, 4], arr[:, 5], arr[:, 6], now.time_s,
                                     windows_s, self.observed_since_s)
        return equivalent_amplitude_m(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], now.time_s,
                                      windows_s, self.observed_since_s)


def waiting_for_hz(now: ComponentNow, history: ExposureHistory) -> tuple[float, ...]:
    """The configured bridge modes (Hz) comfort waits for before judging ``now``: while the
    deck is not yet observed (a start, the return after a gap: no full window,
    :meth:`ExposureHistory.observed`), those its support leaves unresolved
    (``now.unresolved_modes_hz``: no component follows them yet) or fits jointly with it
    (``now.joint_hz``) closer than ``WAIT_CYCLES``; else none. Such an amplitude of now is the
    sum of those modes' motions, not one mode's envelope (a 15 s fit read 39.0 +- 0.8 mm at
    0.549 Hz for true envelopes of 17.3 mm at 0.496 Hz and 22.8 mm at 0.557 Hz: bench_decision's
    10 mm stream, seed 12, 22 s), or a joint fit of nearly collinear tones whose 1-sigma is
    several times a lone tone's (12 mm, seed 18, 27 s: 0.061 and 0.070 m conservative for true
    envelopes of 27 and 28 mm, comfort at no speed); comfort waits for a support or the full
    window whose tracks resolve them (:func:`crossing_motion`); closure does not wait."""
    if math.isfinite(history.observed_since_s):
        return ()
    return tuple(f for f in (*now.unresolved_modes_hz, *now.joint_hz)
                 if abs(f - now.frequency_hz) * now.support_s < WAIT_CYCLES)


def crossing_motion(status: ComponentStatus, history: ExposureHistory, cfg: AdvisoryConfig,
                    note: str = "") -> CrossingMotion:
    """One component as a vehicle entering now would feel it over its crossing at each
    candidate speed (module doc): sustained (classified as VIV, or growing significantly for
    ``cfg.sustained_growth_s``, and holding since: :meth:`ExposureHistory.note_growth`) at its conservative amplitude of now, or at its equivalent over
    the last crossing where that is more; otherwise at its equivalent mean square over the last
    crossing time ``L / v`` and that one's 1-sigma."""
    viv = status.viv_input()
    if note:
        viv = replace(viv, note=note)
    now = status.now
    n = cfg.speeds_kmh().size
    grown = (history.grown(status.key)
             or history.established(status, cfg.sustained_growth_s, cfg.growth_sigma))
    # (an unknown sigma is taken as large as the amplitude)
    sd = now.amplitude_std_m if math.isfinite(now.amplitude_std_m) else now.amplitude_m
    if status.classified or grown:  # it stays: the next vehicle feels it all the way
        cons = now.amplitude_m + cfg.uncertainty_sigma * max(sd, 0.0)
        ms, ms_sd = np.full(n, cons * cons), np.zeros(n)
    elif wait_hz := waiting_for_hz(now, history):
        # comfort waits (NORMAL is refused until the full window: no NORMAL without evidence);
        # closure stays on this amplitude of now, and its reason names the modes
        wait = (", ".join(f"{f:.3f} Hz" for f in wait_hz)
                + f" not resolved over {now.support_s:.0f} s: comfort waits")
        viv = replace(viv, note=f"{viv.note}; {wait}" if viv.note else wait)
        ms, ms_sd = np.zeros(n), np.zeros(n)
    else:
        eq, eq_sd, _ = history.equivalent(now, cfg.crossing_times_s())
        if not np.all(np.isfinite(eq) & np.isfinite(eq_sd)):
            eq, eq_sd = np.full(n, now.amplitude_m), np.full(n, max(sd, 0.0))
        ms, ms_sd = eq * eq, (eq + eq_sd) ** 2 - eq * eq
    return CrossingMotion(viv, tuple(ms.tolist()), tuple(ms_sd.tolist()),
                          status.classified or grown, grown and not status.classified, status.key,
                          status.evaluate(cfg))
