"""Sensor clocks against the receive clock: each input's clock offset, and the receive clock
going back (pure; no ROS).

The receive clock is the node clock at receipt live and the log time offline (``received_s``),
the one time base the node has. A sensor's stamps may run on a clock of its own: an
unsynchronised logger or driver stamps every message a constant offset away from the receive
clock (seconds after an NTP fault). :class:`ClockOffsets` estimates that offset per input
(sensor) from the messages themselves and gives the correction to subtract from its stamps:

* **Estimate.** The receive clock is cut into bins of :data:`CLOCK_BIN_S` (by ``received_s``).
  In each bin, the input's *freshest* message gives ``stamp - received_s`` (for a block, the
  stamp of its last sample): latency and delivery in bursts only make a stamp older, never
  newer, so the freshest message of a bin is the one least delayed. Messages more than
  ``past_s`` (``stamp_past_tolerance_s``) newer than the bin's median are left out of it, so a
  minority of wild stamps (one message an hour off) cannot make the freshest. The offset is the
  median over the input's last :data:`CLOCK_BINS` bins.
* **Consistent.** The offset is consistent when at least :data:`CLOCK_AGREE` of those bins lie
  within ``bound_s`` of it. Stamps that drift or jump (a re-play at another rate, a clock
  that steps) are not consistent: their correction is left as it was.
* **Correction.** What the data need from the stamps is, first, that the sensors are aligned
  with each other (the mode-shape fit uses their phases: 0.25 s is 30 degrees at 0.33 Hz) and,
  second, that they are plausible against the receive clock (the stamp window
  ``-past_s..+future_s``). So the inputs' corrected stamps are to sit in one *frame*: the
  median offset of the largest group of inputs whose consistent offsets lie within ``bound_s``
  of each other (the majority's clock; a tie goes to the group at the receive clock), or the
  receive clock itself (0) when that frame lies outside the stamp window. An input's correction
  (subtracted from its stamps) changes only when its offset is consistent, within ``max_s``
  (larger offsets, a 1970 clock or one decades ahead, are never corrected: such stamps stay
  refused), every recent input (:data:`RECENT_BINS`) has an estimate, and its offset lies more
  than ``bound_s`` from the frame plus its correction; it then snaps to the nearest correction
  within ``bound_s`` among 0 and the other inputs' corrections, else it is its offset from the
  frame to the millisecond. Hence:

  - a stream within ``bound_s`` of the others is never corrected: latency, and a receive clock
    that lags (a node behind ``/clock`` on sim time), move every input alike and are not a
    clock fault; its stamps stay exactly as they came;
  - sensors that share one wrong clock share one correction: none while their common offset
    lies inside the stamp window (their relative timing is exactly the stamps'), and outside it
    (a logger 6 s ahead) one that moves them together onto the receive clock;
  - a sensor with a clock of its own is aligned with the others, to the accuracy of its
    estimate (a millisecond plus the difference of the latencies);
  - a correction does not follow latency jitter: it is a constant until a clock moves.
* **When.** A correction takes effect from the first message of the bin after the one that
  established it, for every later message of that input; :meth:`ClockOffsets.correction_at`
  gives the correction that applied to any message fed, so a caller may judge a message after
  later ones were fed (``vivride replay`` computes the data times of a chunk first) and get
  what one judging every message on arrival (the live node) gets.

The receive clock itself going back by more than ``jump_back_s`` (a re-play, a restarted
simulation, a stepped system clock) is :meth:`ReceiveClock.goes_back`: the pipeline restarts its
estimation from the new time.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

#: Width of the receive-clock bins of the offset estimate, s.
CLOCK_BIN_S = 1.0
#: Bins (with messages) the offset is the median of (odd).
CLOCK_BINS = 5
#: ... of which at least this many must lie within ``bound_s`` of it for it to be consistent.
CLOCK_AGREE = 4
#: The other inputs whose estimates make the reference: those with a bin this recent.
RECENT_BINS = 10
#: Messages of one bin kept for its median (the rest of a flood is not looked at).
MAX_BIN_VALUES = 1024
#: Corrections kept per input for :meth:`ClockOffsets.correction_at` (it needs the last few).
MAX_CHANGES_KEPT = 64
#: Estimates kept per input for :meth:`ClockOffsets.status` at an earlier receive time (a
#: replay feeds a chunk's messages before it steps through them: minutes at most).
MAX_ESTIMATES_KEPT = 256
#: Default bound: an input whose stamps are consistently further than this from the receive
#: clock is corrected and reported (WARN), s.
CLOCK_OFFSET_BOUND_S = 0.25
#: Default largest offset corrected, s (beyond it stamps are implausible and stay refused).
CLOCK_OFFSET_MAX_S = 3600.0
#: Default: the receive clock going back by more than this restarts the estimation, s.
CLOCK_JUMP_BACK_S = 1.0


@dataclass(frozen=True)
class ClockParams:
    """The clock rule's limits (node parameters ``clock_offset_bound_s``,
    ``clock_offset_max_s``, ``clock_jump_back_s``; the stamp window ``past_s``..``future_s`` is
    ``stamp_past_tolerance_s``, ``stamp_future_tolerance_s``)."""

    bound_s: float = CLOCK_OFFSET_BOUND_S
    max_s: float = CLOCK_OFFSET_MAX_S
    jump_back_s: float = CLOCK_JUMP_BACK_S
    past_s: float = 60.0
    future_s: float = 5.0

    def __post_init__(self) -> None:
        for name in ("bound_s", "max_s", "jump_back_s", "past_s", "future_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"ClockParams.{name}: must be > 0, got {v!r}")
        if self.max_s < self.bound_s:
            raise ValueError(f"ClockParams.max_s: must be >= bound_s {self.bound_s:g}, "
                             f"got {self.max_s:g}")


@dataclass(frozen=True)
class ClockStatus:
    """One input's clock as /diagnostics reports it.

    ``offset_s``: its stamps minus the receive clock (the estimate; NaN before
    :data:`CLOCK_BINS` bins), positive when the sensor's clock is ahead; ``correction_s``: what
    is subtracted from its stamps; ``level``: OK, WARN (corrected, or an offset beyond the bound
    that is not consistent) or ERROR (consistently beyond ``max_s``: its stamps are refused).
    """

    sensor_id: str
    offset_s: float
    correction_s: float
    consistent: bool
    level: str
    message: str

    def values(self) -> dict[str, str]:
        """The /diagnostics values of the sensor's status."""
        return {"clock_offset_s": ("unknown" if math.isnan(self.offset_s)
                                   else f"{round(self.offset_s, 3) + 0.0:.3f}"),
                "clock_correction_s": f"{self.correction_s + 0.0:.3f}",
                "clock_consistent": str(self.consistent).lower()}


@dataclass
class _Input:
    """One input's bins and correction."""

    bin: int | None = None
    values: list[float] = field(default_factory=list)
    closed: deque[float] = field(default_factory=lambda: deque(maxlen=CLOCK_BINS))
    correction_s: float = 0.0
    #: (receive time from which, correction), oldest first
    changes: list[tuple[float, float]] = field(default_factory=lambda: [(-math.inf, 0.0)])
    #: (receive time from which, offset, consistent) of each estimate, oldest first
    estimates: deque[tuple[float, float, bool]] = field(
        default_factory=lambda: deque(maxlen=MAX_ESTIMATES_KEPT))
    #: the last estimate (the reference of the others)
    offset_s: float = math.nan
    consistent: bool = False


def _median(values: list[float]) -> float:
    """The median of a short non-empty list (plain Python: a bin holds a few messages)."""
    v = sorted(values)
    n = len(v)
    return v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])


def freshest_offset_s(offsets_s: list[float], spread_s: float) -> float:
    """The offset of the freshest message of one bin: the largest ``stamp - received_s``
    (``offsets_s``, s) among those at most ``spread_s`` above their median (a minority of wild
    stamps is left out)."""
    hi = max(offsets_s)
    if hi - min(offsets_s) <= spread_s:  # (then hi is within spread_s of the median)
        return hi
    top = _median(offsets_s) + spread_s
    return max(x for x in offsets_s if x <= top)


class ClockOffsets:
    """Each input's clock offset and the correction of its stamps (see the module text).

    Feed every message once, in arrival order, with :meth:`take` (or :meth:`take_many`,
    :meth:`take_coded`: many at once, the same results); :meth:`correction_at` looks the
    correction of a message fed earlier up. Memory is bounded: per input
    :data:`MAX_BIN_VALUES` values, :data:`CLOCK_BINS` bins, :data:`MAX_CHANGES_KEPT`
    corrections and :data:`MAX_ESTIMATES_KEPT` estimates.
    """

    def __init__(self, params: ClockParams = ClockParams()) -> None:
        self.params = params
        self._inputs: dict[str, _Input] = {}

    def reset(self) -> None:
        """Forget every input (the receive clock went back: the bins are in the old time)."""
        self._inputs.clear()

    def _state(self, key: str) -> _Input:
        st = self._inputs.get(key)
        if st is None:
            st = self._inputs[key] = _Input()
        return st

    def take(self, key: str, received_s: float, offset_s: float) -> float:
        """Feed one message of input ``key``: received at ``received_s``, its (newest) stamp
        ``offset_s`` from it (s). Returns the correction in force for it (s, to subtract from
        its stamps). A non-finite time is not fed."""
        st = self._inputs.get(key)
        if st is None:
            st = self._state(key)
        if not (math.isfinite(received_s) and math.isfinite(offset_s)):
            return st.correction_s
        b = math.floor(received_s / CLOCK_BIN_S)
        if st.bin != b:
            if st.bin is not None:
                self._close(key, st, received_s)
            st.bin = b
        values = st.values
        if len(values) < MAX_BIN_VALUES:
            values.append(offset_s)
        return st.correction_s

    def take_many(self, key: str, received_s: np.ndarray, offset_s: np.ndarray) -> np.ndarray:
        """:meth:`take` of many messages of one input, in their order."""
        r = np.asarray(received_s, dtype=float)
        return self.take_coded([key], np.zeros(r.size, dtype=np.intp), r, offset_s)

    def take_coded(self, keys: list[str], codes: np.ndarray, received_s: np.ndarray,
                   offset_s: np.ndarray) -> np.ndarray:
        """:meth:`take` of many messages of several inputs in their arrival order: message
        ``i`` is of input ``keys[codes[i]]`` (a negative code: of none, not fed, 0 returned).
        The same corrections, and the same state after, as one :meth:`take` per message in
        that order: the bins of every input end in the order of the messages that end them
        (where the inputs look at each other), the rest at once."""
        r = np.asarray(received_s, dtype=float)
        d = np.asarray(offset_s, dtype=float)
        codes = np.asarray(codes)
        out = np.zeros(r.size)
        fed = (codes >= 0) & np.isfinite(r) & np.isfinite(d)
        all_fed = bool(fed.all())
        bins = np.floor((r if all_fed else np.where(fed, r, 0.0)) / CLOCK_BIN_S)
        plans = []
        events: list[tuple[int, int, int, float, int]] = []  # (message, input, its k-th bin
        for j, key in enumerate(keys):                      # start, received, that bin)
            st = self._state(key)
            idx = np.flatnonzero((codes == j) if all_fed else fed & (codes == j))
            b = bins[idx]
            prev = np.concatenate(([math.nan if st.bin is None else st.bin], b[:-1]))
            starts = np.flatnonzero(b != prev)  # a message of another bin than the one before
            at = idx[starts]
            events.extend(zip(at.tolist(), [j] * len(at), range(len(at)), r[at].tolist(),
                              b[starts].astype(np.int64).tolist()))
            plans.append((key, st, idx, starts, self._freshest_of_bins(d[idx], starts),
                          st.correction_s))
        events.sort()
        after: list[list[tuple[int, float]]] = [[] for _ in keys]  # (message, correction)
        for i, j, k, r_i, b_i in events:
            key, st, idx, starts, fresh, _c0 = plans[j]
            if k == 0:  # the end of the bin open before this batch
                self._append(st, d[idx[:starts[0]]])
                if st.bin is not None:
                    self._close(key, st, r_i)
            else:  # a bin wholly in this batch
                self._close(key, st, r_i, fresh[k - 1])
            st.bin = b_i
            after[j].append((i, st.correction_s))
        for j, (key, st, idx, starts, fresh, c0) in enumerate(plans):
            self._append(st, d[idx[starts[-1] if starts.size else 0:]])
            mine = idx if all_fed else np.flatnonzero(codes == j)
            changes = [(i, c) for i, c in after[j] if c != c0] if after[j] else []
            if not changes:  # (mostly: the correction in force throughout)
                out[mine] = c0
                continue
            at_i = np.array([i for i, _c in after[j]])
            values = np.array([c for _i, c in after[j]])
            k = np.searchsorted(at_i, mine, side="right") - 1
            out[mine] = np.where(k >= 0, values[np.maximum(k, 0)], c0)
        return out

    def _freshest_of_bins(self, offsets_s: np.ndarray, starts: np.ndarray) -> list[float]:
        """:func:`freshest_offset_s` of each bin between two of ``starts`` (positions in
        ``offsets_s`` of one input's messages where a bin begins), of its first
        :data:`MAX_BIN_VALUES` messages as :meth:`take` keeps them; vectorised where a bin's
        offsets spread less than ``past_s`` (then the freshest is their maximum)."""
        if starts.size < 2:
            return []
        a, z = starts[:-1], starts[1:]
        # (over every start: the bins between two starts, and the open one after the last)
        hi = np.maximum.reduceat(offsets_s, starts)[:-1]
        lo = np.minimum.reduceat(offsets_s, starts)[:-1]
        out = hi.tolist()
        slow = np.flatnonzero((hi - lo > self.params.past_s) | (z - a > MAX_BIN_VALUES))
        for m in slow.tolist():
            out[m] = freshest_offset_s(offsets_s[a[m]:min(z[m], a[m] + MAX_BIN_VALUES)].tolist(),
                                       self.params.past_s)
        return out

    @staticmethod
    def _append(st: _Input, offsets_s: np.ndarray) -> None:
        """Offsets of messages of the input's current bin (at most :data:`MAX_BIN_VALUES`)."""
        room = MAX_BIN_VALUES - len(st.values)
        if room > 0 and offsets_s.size:
            st.values.extend(offsets_s[:room].tolist())

    def correction_at(self, key: str, received_s: float) -> float:
        """The correction that applied to a message of ``key`` fed with ``received_s`` (the one
        in force now for a later or NaN time)."""
        st = self._inputs.get(key)
        if st is None:
            return 0.0
        if math.isnan(received_s) or received_s >= st.changes[-1][0]:
            return st.correction_s
        i = bisect.bisect_right(st.changes, received_s, key=lambda c: c[0]) - 1
        return st.changes[max(i, 0)][1]

    def corrections_at(self, key: str, received_s: np.ndarray) -> np.ndarray:
        """:meth:`correction_at` of many receive times."""
        r = np.asarray(received_s, dtype=float)
        st = self._inputs.get(key)
        if st is None:
            return np.zeros(r.size)
        if len(st.changes) == 1:
            return np.full(r.size, st.correction_s)
        starts = np.array([c[0] for c in st.changes])
        values = np.array([c[1] for c in st.changes])
        i = np.maximum(np.searchsorted(starts, r, side="right") - 1, 0)
        out = values[i]
        out[~np.isfinite(r)] = st.correction_s
        return out

    def memory(self, since_s: float) -> tuple[tuple[str, int, tuple[tuple[int, int], ...]], ...]:
        """The corrections' state that a replay begun later may not share, for the catalogue's
        stitch: per input (by key) the correction in force and the corrections taken at a
        receive time from ``since_s`` on (look-ups of messages fed earlier may still meet
        those), as (receive time, correction) in integer µs. The rest is a function of the data
        of the last :data:`RECENT_BINS` bins (its bins, estimates and whether an estimate is
        consistent), which any replay holding those bins reproduces; which correction is in
        force is not: it is kept while the offset stays within ``bound_s`` of it, so a clock
        that moved by less than that since the correction was taken is corrected by another
        amount in a replay begun after it moved."""
        def us(x: float) -> int:
            return round(x * 1e6)

        return tuple((k, us(st.correction_s),
                      tuple((us(r), us(c)) for r, c in st.changes if r >= since_s))
                     for k, st in sorted(self._inputs.items()))

    def ever_corrected(self, keys: list[str]) -> bool:
        """Whether any of ``keys`` has had a correction other than 0 (in what is kept)."""
        return any(len(st.changes) > 1 for k in keys if (st := self._inputs.get(k)) is not None)

    def correction(self, key: str) -> float:
        """The correction in force for input ``key`` (0 when unknown)."""
        st = self._inputs.get(key)
        return 0.0 if st is None else st.correction_s

    def corrections(self, received_s: float = math.inf) -> Mapping[str, float]:
        """Every input's correction in force (as :meth:`status` gives it)."""
        return {k: self.status(k, received_s).correction_s for k in self._inputs}

    def _close(self, key: str, st: _Input, received_s: float,
               freshest_s: float | None = None) -> None:
        """End the input's bin (a message of another bin arrived at ``received_s``): its
        freshest offset (``freshest_s``, else of the values it holds) joins the last bins, and
        the correction is judged again."""
        values = st.values
        if freshest_s is not None:
            st.closed.append(freshest_s)
        elif values:
            st.closed.append(values[0] if len(values) == 1
                             else freshest_offset_s(values, self.params.past_s))
            st.values = []
        if len(st.closed) < CLOCK_BINS:
            return
        p = self.params
        v = sorted(st.closed)
        est = v[CLOCK_BINS // 2]  # (an odd count: the middle one)
        lo, hi = est - p.bound_s, est + p.bound_s
        consistent = sum(1 for x in v if lo <= x <= hi) >= CLOCK_AGREE
        st.estimates.append((received_s, est, consistent))
        st.offset_s, st.consistent = est, consistent
        if not consistent or abs(est) > p.max_s:
            return
        wanted = self._wanted(key, st, est)  # the correction that aligns it
        if wanted is None or abs(wanted - st.correction_s) <= p.bound_s:
            return
        new = self._snap(key, wanted)
        if new != st.correction_s:
            st.correction_s = new
            st.changes.append((received_s, new))
            if len(st.changes) > MAX_CHANGES_KEPT:
                del st.changes[0]

    def _wanted(self, key: str, st: _Input, offset_s: float) -> float | None:
        """The correction that puts input ``key`` (its consistent ``offset_s``) in the frame
        (:meth:`_frame`); None: not yet (a recent input has no estimate yet)."""
        assert st.bin is not None
        if len(self._inputs) == 1:  # (its own estimate alone: the frame is its offset, or 0)
            p = self.params
            return offset_s - (offset_s if -p.past_s <= offset_s <= p.future_s else 0.0)
        oldest, top = st.bin - RECENT_BINS, self.params.max_s
        offsets = []
        for o in self._inputs.values():
            if o.bin is None or o.bin < oldest:
                continue
            if o.offset_s != o.offset_s:  # NaN: no estimate yet
                return None
            if o.consistent and abs(o.offset_s) <= top:
                offsets.append(o.offset_s)
        return offset_s - self._frame(offsets)

    def _frame(self, offsets_s: list[float]) -> float:
        """Where the inputs' corrected stamps should sit against the receive clock, from their
        consistent offsets ``offsets_s``: the median of the largest group of offsets within the
        bound of each other (ties: the group at the receive clock, else the nearer one), or the
        receive clock (0) when that lies outside the stamp window (or there is none)."""
        p = self.params
        if len(offsets_s) == 1:  # (one input: its own offset, the median of one)
            frame = offsets_s[0]
            return frame if -p.past_s <= frame <= p.future_s else 0.0
        v = sorted(offsets_s)
        if not v:
            return 0.0
        cuts = [i for i in range(1, len(v)) if v[i] - v[i - 1] > p.bound_s]
        if not cuts:
            frame = _median(v)
        else:
            groups = [v[a:z] for a, z in zip([0, *cuts], [*cuts, len(v)])]
            medians = [_median(g) for g in groups]
            best = min(range(len(groups)), key=lambda k: (-len(groups[k]),
                                                         abs(medians[k]) > p.bound_s,
                                                         abs(medians[k])))
            frame = medians[best]
        return frame if -p.past_s <= frame <= p.future_s else 0.0

    def _snap(self, key: str, offset_s: float) -> float:
        """The correction for a consistent ``offset_s`` of ``key``: the nearest of 0 and the
        other inputs' corrections within the bound, else the offset to the millisecond."""
        cands = [0.0] + [st.correction_s for k, st in self._inputs.items() if k != key]
        best = min(cands, key=lambda c: (abs(c - offset_s), c))
        return best if abs(best - offset_s) <= self.params.bound_s else round(offset_s, 3)

    def status(self, key: str, received_s: float = math.inf) -> ClockStatus:
        """Input ``key``'s clock for /diagnostics, as it was once the messages received before
        ``received_s`` were fed (default: all fed). (Strictly before: of the messages received
        at one time, which were fed first is not known to a caller that fed some ahead.)"""
        st = self._inputs.get(key) or _Input()
        p = self.params
        off, consistent = math.nan, False
        for r, est, ok in reversed(st.estimates):
            if r < received_s:
                off, consistent = est, ok
                break
        corr = next((c for r, c in reversed(st.changes) if r < received_s), st.changes[0][1])
        where = ("ahead of" if off > 0 else "behind") if math.isfinite(off) else ""
        level, text = "OK", ""
        if math.isnan(off):
            pass
        elif consistent and abs(off) > p.max_s:
            level = "ERROR"
            text = (f"stamps {abs(off):.4g} s {where} the receive clock, beyond "
                    f"clock_offset_max_s {p.max_s:g} s: refused")
        elif corr != 0:
            level = "WARN"
            text = (f"sensor clock {abs(corr):.3f} s {'ahead of' if corr > 0 else 'behind'} "
                    f"the receive clock (offset {off:+.3f} s, bound {p.bound_s:g} s): stamps "
                    "corrected")
        elif abs(off) > p.bound_s:
            level = "WARN"
            text = (f"stamps {abs(off):.3f} s {where} the receive clock (bound {p.bound_s:g} s)"
                    + (", not steady: not corrected" if not consistent else
                       ": inside the stamp window and with the other sensors: used as they come"))
        return ClockStatus(key, off, corr, consistent, level, text)


def take_each(clocks: Sequence[ClockOffsets], keys: Sequence[str],
              spans: Sequence[tuple[int, int]], received_s: np.ndarray, offset_s: np.ndarray
              ) -> np.ndarray:
    """:meth:`ClockOffsets.take_many` of several clocks at once: ``clocks[k]`` is fed the
    messages ``spans[k]`` (``[i, j)`` positions, in their order) of ``received_s`` and
    ``offset_s`` as input ``keys[k]``; returns every message's correction. The same corrections
    and the same state after as one ``take_many`` per clock (the clocks are independent: each
    closes its bins in its messages' order), with the bins of all found by one set of array
    operations (the anemometers, :mod:`~vivride_ros.wind.joint`: one clock each). Clocks that
    repeat, or a message that is not fed (a non-finite time), take each clock's ``take_many``."""
    r = np.asarray(received_s, dtype=float)
    d = np.asarray(offset_s, dtype=float)
    out = np.zeros(r.size)
    if len({id(c) for c in clocks}) != len(clocks) or not (np.isfinite(r).all()
                                                          and np.isfinite(d).all()):
        for clk, key, (i, j) in zip(clocks, keys, spans):
            out[i:j] = clk.take_many(key, r[i:j], d[i:j])
        return out
    states = [clk._state(key) for clk, key in zip(clocks, keys)]
    b = np.floor(r / CLOCK_BIN_S)
    prev = np.empty_like(b)
    prev[1:] = b[:-1]
    firsts = [i for i, j in spans if j > i]
    for st, (i, j) in zip(states, spans):
        if j > i:
            prev[i] = math.nan if st.bin is None else st.bin  # (NaN: a bin starts there)
    begins = b != prev
    starts = np.flatnonzero(begins)
    # the segments: a bin's messages within one span (a span's first messages may continue
    # the bin open before it); their largest and smallest offsets
    begins[firsts] = True
    edges = np.flatnonzero(begins)
    hi = np.maximum.reduceat(d, edges).tolist() if edges.size else []
    lo = np.minimum.reduceat(d, edges).tolist() if edges.size else []
    at = {e: m for m, e in enumerate(edges.tolist())}
    starts_l = starts.tolist()
    r_at = r[starts].tolist()
    b_at = b[starts].astype(np.int64).tolist()
    # each clock's bin starts in this batch, and the freshest offsets of the bins it closes
    plans = []
    s0 = 0  # (the first start of the span in starts_l)
    for clk, key, st, (i, j) in zip(clocks, keys, states, spans):
        s1 = s0
        while s1 < len(starts_l) and starts_l[s1] < j:
            s1 += 1
        mine = starts_l[s0:s1]
        fresh: list[float | None] = []
        for k in range(1, len(mine)):  # the bins wholly in this batch
            a, z = mine[k - 1], mine[k]
            m = at[a]
            f = hi[m]
            if hi[m] - lo[m] > clk.params.past_s or z - a > MAX_BIN_VALUES:
                f = freshest_offset_s(d[a:min(z, a + MAX_BIN_VALUES)].tolist(),
                                      clk.params.past_s)
            fresh.append(f)
        plans.append((clk, key, st, i, j, mine, s0, fresh))
        s0 = s1
    steady = _steady_closes(plans, d, r_at)
    for (clk, key, st, i, j, mine, s0, fresh), quiet in zip(plans, steady):
        c0 = st.correction_s
        if not mine:
            clk._append(st, d[i:j])
            out[i:j] = c0
            continue
        if quiet is not None:  # (the usual: every close an estimate, none a new correction)
            first, est, consistent = quiet
            if st.bin is not None:
                st.values = []
            st.closed.extend(([] if first is None else [first]) + fresh)
            st.estimates.extend(zip(r_at[s0 + (st.bin is None):s0 + len(mine)], est,
                                    consistent))
            st.offset_s, st.consistent = est[-1], consistent[-1]
            st.bin = b_at[s0 + len(mine) - 1]
            clk._append(st, d[mine[-1]:j])
            out[i:j] = c0
            continue
        after: list[float] = []
        for k, pos in enumerate(mine):
            if k == 0:  # the end of the bin open before this batch
                clk._append(st, d[i:pos])
                if st.bin is not None:
                    clk._close(key, st, r_at[s0])
            else:  # a bin wholly in this batch: its freshest offset
                clk._close(key, st, r_at[s0 + k], fresh[k - 1])
            st.bin = b_at[s0 + k]
            after.append(st.correction_s)
        clk._append(st, d[mine[-1]:j])
        if all(c == c0 for c in after):  # (mostly: the correction in force throughout)
            out[i:j] = c0
        else:
            k = np.searchsorted(np.array(mine), np.arange(i, j), side="right") - 1
            out[i:j] = np.where(k >= 0, np.array(after)[np.maximum(k, 0)], c0)
    return out


def _steady_closes(plans: list[tuple], d: np.ndarray, r_at: list[float]
                   ) -> list[tuple[float | None, list[float], list[bool]] | None]:
    """For :func:`take_each`: the closes of each plan's clock computed for all clocks at once
    where they are steady -- the clock has this one input, its last :data:`CLOCK_BINS` bins
    full, the bin open before the batch holding offsets, the first plan's limits -- and none
    of them gives a new
    correction: (the freshest offset of the open bin it closes first, or None; each close's
    estimate and whether it is consistent), exactly what :meth:`ClockOffsets._close` computes
    for each. None for a plan that closes nothing, is not steady, or where a close corrects
    (then its closes are made one by one)."""
    out: list[tuple[float | None, list[float], list[bool]] | None] = [None] * len(plans)
    seq: list[float] = []
    rows: list[int] = []  # each close's window: seq[x - CLOCK_BINS + 1 .. x]
    which: list[tuple[int, int, int, float | None]] = []  # (plan, first close, count, first)
    for n, (clk, key, st, i, _j, mine, _s0, fresh) in enumerate(plans):
        if (not mine or len(clk._inputs) != 1 or len(st.closed) != CLOCK_BINS
                or (st.bin is not None and not st.values) or clk.params != plans[0][0].params):
            continue
        first = None
        if st.bin is not None:  # (its offsets and the batch's first ones, as _append keeps)
            values = st.values + d[i:mine[0]][:max(0, MAX_BIN_VALUES - len(st.values))].tolist()
            first = values[0] if len(values) == 1 else freshest_offset_s(values, clk.params.past_s)
        new = ([] if first is None else [first]) + fresh
        if not new:
            continue
        base = len(seq)
        seq.extend(st.closed)
        seq.extend(new)
        rows.extend(range(base + CLOCK_BINS, base + CLOCK_BINS + len(new)))
        which.append((n, len(rows) - len(new), len(new), first))
    if not which:
        return out
    vals = np.array(seq)
    win = np.sort(vals[np.array(rows)[:, None] + np.arange(1 - CLOCK_BINS, 1)], axis=1)
    est = win[:, CLOCK_BINS // 2]
    p = plans[0][0].params  # (every steady clock's)
    lo, hi = est - p.bound_s, est + p.bound_s
    consistent = ((win >= lo[:, None]) & (win <= hi[:, None])).sum(axis=1) >= CLOCK_AGREE
    # a new correction (ClockOffsets._close, one input: _wanted is the offset less the frame,
    # the offset itself when inside the stamp window, else 0)
    est_l, cons_l = est.tolist(), consistent.tolist()
    for n, k0, count, first in which:
        clk, st = plans[n][0], plans[n][2]
        q = clk.params
        for e, c in zip(est_l[k0:k0 + count], cons_l[k0:k0 + count]):
            if c and abs(e) <= q.max_s:
                wanted = e - (e if -q.past_s <= e <= q.future_s else 0.0)
                if abs(wanted - st.correction_s) > q.bound_s:
                    break
        else:
            out[n] = (first, est_l[k0:k0 + count], cons_l[k0:k0 + count])
    return out


#: Levels of a status, least to most severe (STALE: no data; a clock fault does not hide it).
_LEVEL_RANK = {"OK": 0, "WARN": 1, "ERROR": 2, "STALE": 3}


def with_clock_status(level: str, message: str, st: ClockStatus) -> tuple[str, str]:
    """An input's status (``level``: OK, WARN, ERROR or STALE; ``message``, "ok" for none)
    with its clock's (:meth:`ClockOffsets.status`) taken in: a WARN or ERROR of the clock
    raises the level and is named (a STALE one stays STALE, the clock named beside it). The
    one rule for accelerometers and anemometers."""
    if st.level == "OK":
        return level, message
    if level == "STALE":
        return level, f"{message}; {st.message}"
    return (max(level, st.level, key=_LEVEL_RANK.__getitem__),
            st.message if message == "ok" else f"{message}; {st.message}")


class ReceiveClock:
    """The newest receive time seen, and whether a new one goes back (see the module text)."""

    def __init__(self, jump_back_s: float = CLOCK_JUMP_BACK_S) -> None:
        self.jump_back_s = jump_back_s
        self.newest_s = -math.inf
        #: jumps seen, and the last one (from, to), s
        self.jumps = 0
        self.last_jump: tuple[float, float] | None = None

    def goes_back(self, received_s: float | None) -> bool:
        """Whether ``received_s`` lies more than ``jump_back_s`` before the newest seen."""
        return received_s is not None and received_s < self.newest_s - self.jump_back_s

    def note(self, received_s: float | None) -> bool:
        """Note a receive time; True when it went back (a jump: counted, the newest restarts
        from it). Non-finite times are not noted."""
        if received_s is None or not math.isfinite(received_s):
            return False
        if received_s < self.newest_s - self.jump_back_s:
            self.jumps += 1
            self.last_jump = (self.newest_s, received_s)
            self.newest_s = received_s
            return True
        if received_s > self.newest_s:
            self.newest_s = received_s
        return False

    def first_back(self, received_s: np.ndarray) -> int | None:
        """The index of the first of ``received_s`` (in arrival order) that :meth:`note` would
        call a jump, without noting any; None when none is."""
        r = np.asarray(received_s, dtype=float)
        if not r.size:
            return None
        finite = np.where(np.isfinite(r), r, -math.inf)
        hi = np.maximum.accumulate(np.concatenate(([self.newest_s], finite)))[:-1]
        back = np.flatnonzero(np.isfinite(r) & (r < hi - self.jump_back_s))
        return int(back[0]) if back.size else None
