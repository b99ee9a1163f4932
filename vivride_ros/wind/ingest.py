"""Anemometer input: serialized messages -> each anemometer's bounded ring of samples (pure).

The live node and ``vivride replay`` hand every message of an anemometer's topic to
:meth:`WindInput.add_serialized` (or, offline, a chunk's rows at once to
:meth:`WindInput.add_serialized_batch`). Messages are kept as they came (bytes and receive time,
at most :data:`MAX_PENDING` per anemometer) and decoded together at :meth:`WindInput.flush`
(the pipeline's full update, which reads the wind), so a message costs an append live and
offline; all anemometers' at once where they are all of one type and length
(:func:`~vivride_ros.wind.joint.flush_joint`), else each anemometer's. Each is judged on its
own, in arrival order, by the rules the accelerometers follow (README "Bad, damaged and hostile
input"):

* a message that does not decode is one counted decode error (the last reason kept);
* each anemometer's clock offset is estimated and its stamps corrected by the accelerometers'
  rule (:class:`~vivride_ros.clock.ClockOffsets`, one per anemometer, on its own: freshest
  stamp per 1-s receive bin, median of 5 bins, consistent within ``clock_offset_bound_s``),
  before they are judged: an anemometer whose logger runs seconds ahead (outside the stamp
  window) is moved onto the receive clock, not refused;
* a (corrected) stamp outside ``[received - stamp_past_tolerance_s, received +
  stamp_future_tolerance_s]`` is refused and counted (the node clock live, the log time
  offline; not judged while the clock has not started);
* a component that is not finite or beyond :data:`MAX_WIND_COMPONENT_MPS` is implausible:
  counted and dropped;
* a sample stamped less than ``1 / MAX_WIND_RATE_HZ`` after the newest one taken (late, repeated
  or faster than any anemometer) is counted and dropped.

What is taken is kept, as east/north/up components (:func:`~vivride_ros.wind.stats.
earth_components`), for :data:`KEEP_S` of data time in a ring of fixed capacity
(:data:`MAX_WIND_RATE_HZ` x :data:`KEEP_S` samples, 32 bytes each, and 48 bytes of prefix sums
each (:meth:`WindRing.stats`: a stretch's statistics in O(1)), in arrays of twice that: 5 MiB
per anemometer).
Wind never drives the step schedule; nothing here depends on the accelerometers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..bag.cdr_fast import CdrError, decode_stamped_vector_many, decode_stamped_vector_rows
from ..clock import ClockOffsets, ClockParams
from ..config import ConfigError
from .config import WIND_TYPES, AnemometerConfig
from .joint import flush_joint
from .stats import (WindStats, coverage_of, earth_components, moment_rows, spacing_of,
                    stats_from_moments)

#: Largest plausible wind velocity component, m/s (the record gust is 113 m/s).
MAX_WIND_COMPONENT_MPS = 120.0
#: Highest anemometer rate kept, Hz: samples closer than 1 / this are dropped (bounds the ring).
MAX_WIND_RATE_HZ = 50.0
#: Data time a ring keeps, s: 10 minutes plus a margin for the stamps' tolerance.
KEEP_S = 660.0
#: Characters of the last decode error kept.
_ERROR_CHARS = 200
#: Most messages held per anemometer before they are decoded (a flush comes sooner then).
MAX_PENDING = 4096


def _resolve_default(name: str) -> str:
    from ..ingest import resolve_topic
    return resolve_topic(name)


@dataclass
class AnemometerCounters:
    """What one anemometer's input was: messages, samples taken, and each kind refused."""

    messages: int = 0
    samples: int = 0
    decode_errors: int = 0
    stamp_rejected: int = 0
    implausible: int = 0
    out_of_order: int = 0
    last_error: str = ""

    @property
    def refused(self) -> int:
        return self.decode_errors + self.stamp_rejected + self.implausible + self.out_of_order

    def values(self) -> dict[str, int | str]:
        return {"messages": self.messages, "samples": self.samples,
                "decode_errors": self.decode_errors, "stamp_rejected": self.stamp_rejected,
                "implausible": self.implausible, "out_of_order": self.out_of_order,
                "last_decode_error": self.last_error}


class WindRing:
    """One anemometer's samples (stamps, east/north/up m/s) in stamp order, bounded.

    Appends are vectorised; the arrays hold twice the capacity and are compacted when full, so
    each sample is copied at most once more. Samples older than :data:`KEEP_S` before the newest
    are dropped.
    """

    def __init__(self, capacity: int = int(MAX_WIND_RATE_HZ * KEEP_S)) -> None:
        self.capacity = int(capacity)
        self._cols = np.zeros((4, 2 * self.capacity))
        #: prefix sums of e, n, u, e^2, n^2, e n from the arrays' start: column k sums the
        #: samples at indices < k (so any stretch's moments are two columns apart: O(1))
        self._cum = np.zeros((6, 2 * self.capacity + 1))
        self._lo = 0
        self._hi = 0
        #: the median spacing of the newest (at most 64) samples of the last append of at least 3,
        #: s (NaN: none)
        self.spacing_s = math.nan

    def __len__(self) -> int:
        return self._hi - self._lo

    @property
    def newest_s(self) -> float | None:
        return float(self._cols[0, self._hi - 1]) if self._hi > self._lo else None

    def append(self, t: np.ndarray, e: np.ndarray, n: np.ndarray, u: np.ndarray) -> None:
        """Add samples newer than every one held (the caller checks the order)."""
        k = int(t.size)
        if k == 0:
            return
        if k > self.capacity:
            t, e, n, u = t[-self.capacity:], e[-self.capacity:], n[-self.capacity:], u[-self.capacity:]
        vals = moment_rows(e, n, u)
        self.append_moments(t, vals, np.cumsum(vals, axis=1),
                            spacing_of(t) if k >= 3 else math.nan)

    def append_moments(self, t: np.ndarray, vals: np.ndarray, sums: np.ndarray,
                       spacing_s: float) -> None:
        """:meth:`append` of samples (at most :attr:`capacity`) prepared by the caller:
        ``vals`` their :func:`moment_rows` (at least the first 3 rows: e, n, u), ``sums`` the
        cumulative sums of all 6 along the samples, ``spacing_s`` :func:`spacing_of` their
        stamps (NaN: fewer than 3, the spacing kept). The same state as :meth:`append`."""
        k = int(t.size)
        if k == 0:
            return
        if k >= 3:  # (of the newest 64 at most: the spacing, not the gaps, at a bounded cost)
            self.spacing_s = spacing_s
        if self._hi + k > self._cols.shape[1]:
            keep = min(len(self), self.capacity - k)
            self._cols[:, :keep] = self._cols[:, self._hi - keep:self._hi]
            self._lo, self._hi = 0, keep
            self._cum[:, 0] = 0.0
            self._sums_from(0, keep)
        cols, hi = self._cols, self._hi
        cols[0, hi:hi + k] = t
        cols[1:4, hi:hi + k] = vals[:3]
        np.add(sums, self._cum[:, hi:hi + 1], out=self._cum[:, hi + 1:hi + k + 1])
        self._hi += k
        if len(self) > self.capacity:
            self._lo = self._hi - self.capacity
        first = float(t[-1]) - KEEP_S
        if cols[0, self._lo] < first:
            self._lo += int(np.searchsorted(cols[0, self._lo:self._hi], first, side="left"))

    def _sums_from(self, i0: int, i1: int) -> None:
        """Prefix sums of the samples at indices [i0, i1) (those before i0 summed already)."""
        if i1 <= i0:
            return
        vals = moment_rows(*self._cols[1:4, i0:i1])  # (e, n, u and their products)
        out = self._cum[:, i0 + 1:i1 + 1]
        np.cumsum(vals, axis=1, out=out)
        out += self._cum[:, i0:i0 + 1]

    def stats(self, t0_s: float, t1_s: float, averaging_s: float,
              deck_axis_azimuth_deg: float | None = None) -> WindStats:
        """:func:`~vivride_ros.wind.stats.wind_statistics` of the samples stamped in
        (t0_s, t1_s], from the prefix sums (O(1) but for the two searches; the coverage from
        :attr:`spacing_s`, else the samples' median spacing)."""
        t = self._cols[0, self._lo:self._hi]
        a = self._lo + int(np.searchsorted(t, t0_s, side="right"))
        b = self._lo + int(np.searchsorted(t, t1_s, side="right"))
        k = b - a
        if k <= 0:
            return WindStats(float(averaging_s))
        se, sn, su, see, snn, sen = (self._cum[:, b] - self._cum[:, a]).tolist()
        me, mn = se / k, sn / k
        return stats_from_moments(
            averaging_s, k, coverage_of(self._cols[0, a:b], averaging_s, self.spacing_s), me, mn,
            su / k, see / k - me * me, snn / k - mn * mn, sen / k - me * mn,
            deck_axis_azimuth_deg)

    def stats_ending(self, t1_s: float, averaging_s: Sequence[float],
                     deck_axis_azimuth_deg: float | None = None) -> list[WindStats]:
        """:meth:`stats` over each of ``averaging_s`` (s) ending at ``t1_s``: ``stats(t1_s - T,
        t1_s, T, ...)`` for each T, the searches and the sums' differences for all at once."""
        t = self._cols[0, self._lo:self._hi]
        at = (self._lo + np.searchsorted(t, [t1_s - x for x in averaging_s] + [t1_s],
                                         side="right")).tolist()
        b = at[-1]
        diffs = (self._cum[:, [b]] - self._cum[:, at[:-1]]).T.tolist()
        out = []
        for avg, a, (se, sn, su, see, snn, sen) in zip(averaging_s, at, diffs):
            k = b - a
            if k <= 0:
                out.append(WindStats(float(avg)))
                continue
            me, mn = se / k, sn / k
            out.append(stats_from_moments(
                avg, k, coverage_of(self._cols[0, a:b], avg, self.spacing_s), me, mn, su / k,
                see / k - me * me, snn / k - mn * mn, sen / k - me * mn, deck_axis_azimuth_deg))
        return out

    def longest_gap(self, t0_s: float) -> tuple[float, float] | None:
        """(start, end) stamps, s, of the longest spacing between consecutive samples from the
        newest one stamped at or before ``t0_s`` (else the oldest held) on; None with fewer
        than 2 such samples. O(samples after ``t0_s``)."""
        t = self._cols[0, self._lo:self._hi]
        i = max(int(np.searchsorted(t, t0_s, side="right")) - 1, 0)
        if t.size - i < 2:
            return None
        d = np.diff(t[i:])
        k = int(np.argmax(d))
        return float(t[i + k]), float(t[i + k + 1])

    def between(self, t0_s: float, t1_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray]:
        """(t, east, north, up) of the samples stamped in (t0_s, t1_s] (views: do not keep)."""
        t = self._cols[0, self._lo:self._hi]
        i0 = int(np.searchsorted(t, t0_s, side="right"))
        i1 = int(np.searchsorted(t, t1_s, side="right"))
        a, b = self._lo + i0, self._lo + i1
        return (self._cols[0, a:b], self._cols[1, a:b], self._cols[2, a:b], self._cols[3, a:b])


@dataclass
class Anemometer:
    """One anemometer's configuration, ring and counters."""

    config: AnemometerConfig
    ring: WindRing = field(default_factory=WindRing)
    counters: AnemometerCounters = field(default_factory=AnemometerCounters)
    #: its topic's message type (configured, or found in the graph / the recording)
    type_name: str | None = None
    #: messages not decoded yet: bytes or a chunk's rows, their receive times, their types
    pending: list[tuple[Any, Any, str]] = field(default_factory=list)
    pending_n: int = 0


class WindInput:
    """The anemometers' inputs: topic -> anemometer, decoding, judging, rings (see the module
    docstring). ``resolve`` makes the configured topics absolute (the node's namespace);
    ``clock``: the clock rule's limits (default: :class:`~vivride_ros.clock.ClockParams`'s with
    the stamp window given), as the pipeline's for the accelerometers."""

    def __init__(self, anemometers: Sequence[AnemometerConfig],
                 resolve: Callable[[str], str] = _resolve_default,
                 stamp_future_tolerance_s: float = 5.0, stamp_past_tolerance_s: float = 60.0,
                 clock: ClockParams | None = None,
                 ) -> None:
        self.anemometers = {a.id: Anemometer(a, type_name=a.type) for a in anemometers}
        self.by_topic: dict[str, Anemometer] = {}
        for a in self.anemometers.values():
            topic = resolve(a.config.topic)
            if topic in self.by_topic:
                raise ConfigError(f"anemometers: {a.config.id!r} and "
                                  f"{self.by_topic[topic].config.id!r} both read topic {topic}")
            self.by_topic[topic] = a
        self.future_s = float(stamp_future_tolerance_s)
        self.past_s = float(stamp_past_tolerance_s)
        self._min_dt = 1.0 / MAX_WIND_RATE_HZ
        #: each anemometer's clock offset and the correction of its stamps, one estimate per
        #: anemometer on its own: a wind statistic needs its stamps plausible against the
        #: receive clock, not aligned with other inputs' (so an anemometer is corrected only
        #: when its offset lies outside the stamp window, and the order in which anemometers
        #: are decoded cannot matter); apart from the accelerometers' (wind never moves them)
        params = clock if clock is not None else ClockParams(past_s=self.past_s,
                                                             future_s=self.future_s)
        self.clocks = {aid: ClockOffsets(params) for aid in self.anemometers}

    @property
    def topics(self) -> dict[str, str | None]:
        """Each anemometer topic (absolute) and its type (None: not known yet)."""
        return {t: a.type_name for t, a in self.by_topic.items()}

    def set_type(self, topic: str, type_name: str) -> None:
        """The type found for a topic whose type was not configured (graph or recording)."""
        a = self.by_topic[topic]
        if a.type_name is None and type_name in WIND_TYPES:
            a.type_name = type_name

    # -- ingest ---------------------------------------------------------------------------------
    def add_serialized(self, data: bytes, topic: str, type_name: str | None = None,
                       received_s: float | None = None) -> None:
        """One serialized Vector3Stamped / TwistStamped of ``topic`` (nothing for a topic that is
        no anemometer's); judged at the next :meth:`flush`."""
        a = self.by_topic.get(topic)
        if a is None:
            return
        a.pending.append((data, math.nan if received_s is None else received_s,
                          type_name or a.type_name or ""))
        a.pending_n += 1
        if a.pending_n >= MAX_PENDING:
            self._flush(a)

    def add_serialized_batch(self, datas: Sequence[bytes] | np.ndarray, topic: str,
                             type_name: str | None = None,
                             received_s: np.ndarray | None = None) -> None:
        """Many messages of one topic in arrival order (a list of bytes, or a chunk's (n,
        length) rows), each judged exactly as :meth:`add_serialized` judges it."""
        a = self.by_topic.get(topic)
        n = len(datas)
        if a is None or n == 0:
            return
        r = (np.full(n, math.nan) if received_s is None
             else np.asarray(received_s, dtype=float).reshape(-1))
        a.pending.append((datas if isinstance(datas, (np.ndarray, list)) else list(datas), r,
                          type_name or a.type_name or ""))
        a.pending_n += n
        if a.pending_n >= MAX_PENDING:
            self._flush(a)

    def flush(self) -> None:
        """Decode and judge every pending message (in arrival order) into the rings: the
        anemometers' messages at once (:func:`~vivride_ros.wind.joint.flush_joint`) where they
        are all of one type and one length, else each anemometer's on its own; the same
        counters, stamps and samples either way."""
        ready = [a for a in self.anemometers.values() if a.pending]
        if len(ready) > 1 and flush_joint(self, ready, MAX_WIND_COMPONENT_MPS):
            return
        for a in ready:
            self._flush(a)

    def _flush(self, a: Anemometer) -> None:
        """``a``'s pending messages (single messages, lists of them, a chunk's rows), in arrival
        order: each run of one type decoded at once, as (n, length) rows when all its messages
        are of one length (one decode and one ring append per run, however the messages came:
        one by one live, in chunks offline)."""
        items, a.pending, a.pending_n = a.pending, [], 0
        k = 0
        while k < len(items):
            what = items[k][2]
            # the run's parts: lists of messages (single ones gathered) or rows, with their
            # receive times
            parts: list[tuple[Any, Any]] = []
            singles: list[bytes] = []
            times: list[float] = []
            while k < len(items) and items[k][2] == what:
                d, r, _ = items[k]
                k += 1
                if type(d) is bytes:
                    singles.append(d)
                    times.append(r)
                    continue
                if singles:
                    parts.append((singles, times))
                    singles, times = [], []
                parts.append((d, r))
            if singles:
                parts.append((singles, times))
            lengths: set[int] = set()
            for d, _ in parts:
                if isinstance(d, np.ndarray):
                    lengths.add(d.shape[1])
                else:
                    lengths.update(map(len, d))
            r_all = np.concatenate([np.asarray(r, dtype=float).reshape(-1) for _, r in parts])
            datas: Any
            if len(lengths) == 1:  # one length (the usual run): rows, decoded at once
                (size,) = lengths
                rows = [d if isinstance(d, np.ndarray) else
                        np.frombuffer(b"".join(d), dtype=np.uint8).reshape(-1, size)
                        for d, _ in parts]
                datas = rows[0] if len(rows) == 1 else np.concatenate(rows)
            else:  # (each still judged on its own)
                datas = []
                for d, _ in parts:
                    datas.extend([row.tobytes() for row in d] if isinstance(d, np.ndarray) else d)
            self._decode(a, datas, r_all, what)

    def _decode(self, a: Anemometer, datas: Sequence[bytes] | np.ndarray, r: np.ndarray,
                type_name: str) -> None:
        n = len(datas)
        a.counters.messages += n
        what = type_name.rsplit("/", 1)[-1]
        if isinstance(datas, np.ndarray) and what in ("Vector3Stamped", "TwistStamped"):
            fast = decode_stamped_vector_rows(datas, what)  # every row a good message
            if fast is not None:
                self._take(a, fast[0].astype(np.float64) * 1e-9, fast[1], r)
                return
        try:
            batch, bad = decode_stamped_vector_many(datas, what)
        except ValueError as exc:  # not a wind type at all: every message is a decode error
            for _ in range(n):
                self._decode_error(a, exc)
            return
        for _, why in bad:
            self._decode_error(a, CdrError(why))
        if bad:
            keep = np.ones(n, dtype=bool)
            keep[[i for i, _ in bad]] = False
            r = r[keep]
        self._take(a, batch.stamp_ns.astype(np.float64) * 1e-9, batch.accel, r)

    def add_samples(self, anemometer_id: str, t_s: np.ndarray, v_mps: np.ndarray,
                    received_s: np.ndarray | None = None) -> int:
        """Samples (stamps ``t_s``, s; velocities ``v_mps`` (n, 3) in the anemometer's frame,
        m/s) of one anemometer, judged as messages are; returns how many were taken."""
        a = self.anemometers[anemometer_id]
        if a.pending:  # (in arrival order)
            self._flush(a)
        t = np.asarray(t_s, dtype=float).reshape(-1)
        a.counters.messages += int(t.size)
        r = (np.full(t.size, math.nan) if received_s is None
             else np.asarray(received_s, dtype=float).reshape(-1))
        return self._take(a, t, np.asarray(v_mps, dtype=float).reshape(-1, 3), r)

    def _decode_error(self, a: Anemometer, exc: Exception) -> None:
        a.counters.decode_errors += 1
        a.counters.last_error = str(exc)[:_ERROR_CHARS]

    def _take(self, a: Anemometer, t: np.ndarray, v: np.ndarray, r: np.ndarray) -> int:
        """Judge samples (stamps, velocities (n, 3), receive times: NaN not judged) in order."""
        if not t.size:
            return 0
        return self._judge(a, self._corrected(a, t, r), v, r)

    def _corrected(self, a: Anemometer, t: np.ndarray, r: np.ndarray) -> np.ndarray:
        """The stamps ``t`` (s) of ``a``'s messages received at ``r`` corrected for its clock:
        its clock estimate fed in arrival order, the correction subtracted before the stamps are
        judged (a message without a receive time is neither fed nor judged)."""
        return t - self.clocks[a.config.id].take_many(a.config.id, r, t - r)

    def _judge(self, a: Anemometer, t: np.ndarray, v: np.ndarray, r: np.ndarray) -> int:
        """:meth:`_take` of stamps corrected already (:meth:`_corrected`): the stamp window,
        plausibility and order, in arrival order; what passes into the ring."""
        c = a.counters
        d = t - r  # (NaN where either is: judged below)
        ok = (d >= -self.past_s) & (d <= self.future_s)
        if not ok.all():  # a stamp refused, or a receive time not known (not judged)
            ok |= ~np.isfinite(r) & np.isfinite(t)
        c.stamp_rejected += int(t.size - np.count_nonzero(ok))
        # finite and within the bound (NaN compares False)
        plausible = (np.abs(v) <= MAX_WIND_COMPONENT_MPS).all(axis=1)
        if not plausible.all():
            c.implausible += int(np.count_nonzero(ok & ~plausible))
            ok &= plausible
        if not ok.all():
            t, v = t[ok], v[ok]
        if not t.size:
            return 0
        last = a.ring.newest_s
        if (t.size > 1 and not (np.diff(t) >= self._min_dt).all()) or (
                last is not None and not t[0] - last >= self._min_dt):
            # something late, repeated or too fast: in turn
            keep = np.zeros(t.size, dtype=bool)
            newest = -math.inf if last is None else last
            for i, ti in enumerate(t.tolist()):
                if ti - newest >= self._min_dt:
                    keep[i] = True
                    newest = ti
            c.out_of_order += int(t.size - keep.sum())
            t, v = t[keep], v[keep]
        e, n, u = earth_components(v[:, 0], v[:, 1], v[:, 2], a.config.azimuth_deg)
        a.ring.append(t, e, n, u)
        c.samples += int(t.size)
        return int(t.size)
