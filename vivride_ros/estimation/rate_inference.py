"""The sampling rate of a sensor whose configuration does not give ``fs_hz`` (pure, no ROS).

:class:`RateInference` keeps a running estimate from the declared rates of blocks or from the
timestamps of per-sample messages (sensor_msgs/Imu), and adds the samples to the sensor's
:class:`~vivride_ros.estimation.buffer.SensorBuffer` on the way. Moved out of
:mod:`~vivride_ros.estimation.tracker` (issue 24: one concern, one room); the tracker routes an
unconfigured sensor's input through it (:meth:`VivTracker.add_block`,
:meth:`VivTracker.add_samples`).
"""

from __future__ import annotations

import math

import numpy as np

from vivride_ros.estimation.buffer import MAX_SAMPLE_RATE_HZ, RATE_TOLERANCE, SensorBuffer

__all__ = ["STANDARD_RATES_HZ", "RATE_PROBE_SAMPLES", "RATE_CHECK_SAMPLES", "RATE_PROBE_BLOCKS",
           "RATE_PROBE_SPAN_S", "RATE_CHANGE_BLOCKS", "RATE_CHANGE_SPAN_S",
           "RATE_STAMP_TOLERANCE", "RateInference", "rate_from_times", "rates_of_runs"]

#: Common data-acquisition rates, Hz; an inferred rate within 2 % of one is snapped to it.
STANDARD_RATES_HZ = (10.0, 20.0, 25.0, 40.0, 50.0, 64.0, 100.0, 125.0, 128.0, 200.0, 250.0,
                     256.0, 400.0, 500.0, 512.0, 1000.0, 2000.0)
_STANDARD_RATES = np.array(STANDARD_RATES_HZ)
_SNAP_WITHIN = 0.02 * _STANDARD_RATES  # (0.02 * std, each as rate_from_times computes it)
#: Stamps collected before inferring an unconfigured sensor's rate from its timestamps.
RATE_PROBE_SAMPLES = 64
#: After that, the rate is checked on every run of this many stamps.
RATE_CHECK_SAMPLES = 64
#: Blocks whose declared rates decide an unconfigured sensor's first rate (majority by
#: duration) ...
RATE_PROBE_BLOCKS = 5
#: ... or fewer blocks once they hold this much data, s.
RATE_PROBE_SPAN_S = 5.0
#: Consecutive blocks (or stamp checks) that must agree on another rate before it is adopted ...
RATE_CHANGE_BLOCKS = 5
#: ... or fewer blocks once they hold this much data, s.
RATE_CHANGE_SPAN_S = 10.0
#: Relative difference between stamp-derived rates that counts as another rate.
RATE_STAMP_TOLERANCE = 0.02


def rate_from_times(t: np.ndarray) -> float | None:
    """Sampling rate from timestamps: span / (count - 1) of the sorted finite, distinct stamps,
    snapped to a standard rate within 2 % (None if fewer than 2 distinct stamps)."""
    t = np.unique(t[np.isfinite(t)])
    if len(t) < 2 or not t[-1] > t[0]:
        return None
    d = np.diff(t)
    step = float(np.partition(d, len(d) // 2)[len(d) // 2])  # a median, at a fraction of the cost
    # count the samples the span holds at the median step (tolerates a few lost samples)
    n_steps = max(1, int(round((t[-1] - t[0]) / step)))
    rate = n_steps / float(t[-1] - t[0])
    for std in STANDARD_RATES_HZ:
        if abs(rate - std) <= 0.02 * std:
            return std
    return rate


def rates_of_runs(runs: np.ndarray) -> list[float | None]:
    """:func:`rate_from_times` of every row of ``runs`` (k runs of stamps), vectorised for
    rows of strictly increasing finite stamps (the same arithmetic, so the same results); other
    rows go through :func:`rate_from_times` itself."""
    out: list[float | None] = [None] * len(runs)
    d = runs[:, 1:] - runs[:, :-1]  # (np.diff's values)
    # strictly increasing between finite ends: every stamp finite
    clean = (d > 0).all(axis=1) & np.isfinite(runs[:, 0]) & np.isfinite(runs[:, -1])
    every = bool(clean.all())  # the usual case: no row to pick out
    for i in [] if every else np.flatnonzero(~clean).tolist():
        out[i] = rate_from_times(runs[i])
    if len(runs) and (every or clean.any()):
        dc, rc = (d, runs) if every else (d[clean], runs[clean])
        mid = dc.shape[1] // 2
        step = np.partition(dc, mid, axis=1)[:, mid]
        span = rc[:, -1] - rc[:, 0]
        rate = np.maximum(1.0, np.rint(span / step)) / span
        # the snap to the first standard rate within 2 %, all rows at once (the same IEEE
        # arithmetic as rate_from_times' loop, element by element)
        hit = np.abs(rate[:, None] - _STANDARD_RATES) <= _SNAP_WITHIN
        snapped = np.where(hit.any(axis=1), _STANDARD_RATES[hit.argmax(axis=1)], rate).tolist()
        if every:
            return snapped
        for i, r in zip(np.flatnonzero(clean).tolist(), snapped):
            out[i] = r
    return out


def _same_rate(a: float, b: float) -> bool:
    return abs(a - b) <= RATE_TOLERANCE * max(a, b)


def _usable_rate(fs: float | None) -> bool:
    return fs is not None and math.isfinite(fs) and 0 < fs <= MAX_SAMPLE_RATE_HZ


class RateInference:
    """The sampling rate of a sensor whose configuration does not give ``fs_hz``.

    A running estimate, never a first impression:

    * blocks: the first rate is the majority (by duration) of the declared rates of the first
      :data:`RATE_PROBE_BLOCKS` blocks or :data:`RATE_PROBE_SPAN_S` of data (held meanwhile, then
      added; the minority is counted as a rate mismatch). Later, :data:`RATE_CHANGE_BLOCKS`
      consecutive blocks (or :data:`RATE_CHANGE_SPAN_S` of data) agreeing on another rate make
      it the sensor's rate: the change is reported, the window restarts, and those blocks are
      added.
    * timestamped samples: the first rate comes from :data:`RATE_PROBE_SAMPLES` stamps; then
      every run of :data:`RATE_CHECK_SAMPLES` stamps is checked, and :data:`RATE_CHANGE_BLOCKS`
      consecutive runs at another rate (beyond :data:`RATE_STAMP_TOLERANCE`) make it the rate.
      Runs are counted in sample order, so how samples are batched (live per step, offline per
      read) does not change the outcome.

    Memory is bounded: at most :data:`RATE_CHANGE_BLOCKS` blocks or runs are held.
    """

    def __init__(self, sensor_id: str) -> None:
        self.sensor_id = sensor_id
        self.probe: list[tuple[float, float, np.ndarray]] = []
        self.candidate: float | None = None
        self.held: list[tuple[float, float, np.ndarray]] = []
        self.run_t: list[np.ndarray] = []
        self.run_v: list[np.ndarray] = []
        self.run_n = 0
        self.runs: list[tuple[np.ndarray, np.ndarray]] = []
        #: what decided the rate ("blocks": declared rates; "stamps": timestamps): only the same
        #: kind of input may change it (Imu stamps never override a block sensor's rate)
        self.source = ""

    def settle(self, buf: SensorBuffer) -> None:
        """Decide the first rate from what the probe holds now (called at every update, so no
        data waits for more blocks across an update)."""
        if buf.fs_hz is not None:
            return
        if self.probe:
            buf.set_rate(_majority([(b[1], _duration(b)) for b in self.probe]))
            self.source = "blocks"
            probe, self.probe = self.probe, []
            for b in probe:
                buf.add(*b)
        if self.run_n >= 2:
            rt, rv = np.concatenate(self.run_t), np.concatenate(self.run_v)
            rate = rate_from_times(rt)
            if rate is not None and _usable_rate(rate):
                self.run_t, self.run_v, self.run_n = [], [], 0
                buf.set_rate(rate)
                self.source = "stamps"
                _add_stamped(buf, rt, rv)

    # -- blocks ---------------------------------------------------------------------------------
    def block(self, buf: SensorBuffer, t0: float, fs: float, x: np.ndarray) -> None:
        """Add one block to ``buf``, deciding the sensor's rate on the way."""
        if not _usable_rate(fs):
            buf.add(t0, fs, x)  # the buffer counts and reports it
            return
        if buf.fs_hz is None:
            self.probe.append((t0, fs, x))
            if (len(self.probe) < RATE_PROBE_BLOCKS
                    and sum(_duration(b) for b in self.probe) < RATE_PROBE_SPAN_S):
                return
            buf.set_rate(_majority([(b[1], _duration(b)) for b in self.probe]))
            self.source = "blocks"
            probe, self.probe = self.probe, []
            for b in probe:
                buf.add(*b)
            return
        if _same_rate(fs, buf.fs_hz) or self.source != "blocks":
            self.candidate, self.held = None, []
            buf.add(t0, fs, x)
            return
        if self.candidate is None or not _same_rate(fs, self.candidate):
            self.candidate, self.held = fs, []
        self.held.append((t0, fs, x))
        if (len(self.held) < RATE_CHANGE_BLOCKS
                and sum(_duration(b) for b in self.held) < RATE_CHANGE_SPAN_S):
            buf.add(t0, fs, x)  # counted as a mismatch by the buffer; kept in case
            return
        old, new = buf.fs_hz, self.candidate
        _adopt(buf, new, f"sampling rate changed from {old:g} to {new:g} Hz "
                         f"({len(self.held)} consecutive blocks); window restarted", t0)
        held, self.held, self.candidate = self.held, [], None
        for b in held:
            buf.add(*b)

    # -- timestamped samples ----------------------------------------------------------------------
    def samples(self, buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> None:
        """Add timestamped samples to ``buf``, deciding (and checking) the rate on the way.

        Only samples with finite stamps and values count towards the rate (the others are
        dropped and counted by the buffer); a rate decided from blocks is kept."""
        good = np.isfinite(t) & np.isfinite(v)
        if not good.all():
            if buf.fs_hz is not None:
                _add_stamped(buf, t[~good], v[~good])  # counted there
            else:
                buf.counters.nan_dropped += int((~good).sum())
            t, v = t[good], v[good]
        if self.source == "blocks":
            _add_stamped(buf, t, v)
            return
        pos, n = 0, len(t)
        while pos < n:
            if buf.fs_hz is None:  # probing: hold the first stamps until the rate is known
                need = RATE_PROBE_SAMPLES - self.run_n
                self._run_add(t[pos: pos + need], v[pos: pos + need])
                pos = min(n, pos + need)
                if self.run_n < RATE_PROBE_SAMPLES:
                    return
                rt, rv = self._run_take()
                rate = rate_from_times(rt)
                if rate is None or not _usable_rate(rate):
                    buf.counters.rate_mismatch += 1
                    buf._error("sampling rate unknown (timestamps do not advance, or imply a "
                               f"rate above {MAX_SAMPLE_RATE_HZ:g} Hz): configure fs_hz for "
                               "this sensor", _first(rt))
                    continue
                buf.set_rate(rate)
                self.source = "stamps"
                _add_stamped(buf, rt, rv)
                continue
            # settled: the rest goes in at once at the current rate, then its runs are checked
            _add_stamped(buf, t[pos:], v[pos:])
            adopted = self._check_runs(buf, t[pos:], v[pos:])
            if adopted is None:
                return
            pos += adopted  # what followed the change went in at the old rate: again, at the new

    def _run_add(self, t: np.ndarray, v: np.ndarray) -> None:
        self.run_t.append(t)
        self.run_v.append(v)
        self.run_n += len(t)

    def _run_take(self) -> tuple[np.ndarray, np.ndarray]:
        rt, rv = np.concatenate(self.run_t), np.concatenate(self.run_v)
        self.run_t, self.run_v, self.run_n = [], [], 0
        return rt, rv

    def _check_runs(self, buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> int | None:
        """Check the rate on every complete run of :data:`RATE_CHECK_SAMPLES` stamps in ``t``
        (the first continues the run in progress). When a change is adopted, the ring restarts
        at the new rate with the runs that showed it; returns the index in ``t`` after them
        (None: no change)."""
        m, n = RATE_CHECK_SAMPLES, len(t)
        held = self.run_n  # the run in progress: its rest of ``t`` completes it
        first = m - held if held else 0
        if held and first > n:  # the run in progress is still not complete
            self._run_add(t, v)
            return None
        k = max(0, (n - first) // m)
        tail = first + k * m
        if held:
            self._run_add(t[:first], v[:first])
            rt0, rv0 = self._run_take()
            # the completed run (m stamps) as the first row beside the complete runs of t
            rates = rates_of_runs(np.concatenate([rt0, t[first:tail]]).reshape(k + 1, m))
        else:
            rates = rates_of_runs(t[:tail].reshape(k, m)) if k else []
        fs = buf.fs_hz
        assert fs is not None
        for j, rate in enumerate(rates):
            if rate is None or not _usable_rate(rate) or (
                    abs(rate - fs) <= RATE_STAMP_TOLERANCE * fs):
                self.candidate, self.runs = None, []
                continue
            b = first + j * m if held else (j + 1) * m  # run j ends at t[b] (0: the one held)
            rt, rv = (rt0, rv0) if held and not j else (t[b - m:b], v[b - m:b])
            if self.candidate is None or (
                    abs(rate - self.candidate) > RATE_STAMP_TOLERANCE * self.candidate):
                self.candidate, self.runs = rate, []
            self.runs.append((np.array(rt), np.array(rv)))
            if len(self.runs) < RATE_CHANGE_BLOCKS:
                continue
            old, new = fs, self.candidate
            _adopt(buf, new, f"sampling rate changed from {old:g} to {new:g} Hz (timestamps of "
                             f"{RATE_CHANGE_BLOCKS * RATE_CHECK_SAMPLES} samples); window "
                             "restarted", _first(rt))
            held_runs, self.runs, self.candidate = self.runs, [], None
            for r_t, r_v in held_runs:
                _add_stamped(buf, r_t, r_v)
            return b
        if tail < n:
            self._run_add(t[tail:], v[tail:])
        return None


def _first(t: np.ndarray) -> float:
    """The earliest stamp of ``t`` ignoring NaN, s (NaN when no stamp is finite)."""
    if len(t):
        m = float(t.min())  # (a finite min: no NaN in t, so it is np.nanmin's value)
        if math.isfinite(m):
            return m
    return float(np.nanmin(t)) if np.isfinite(t).any() else math.nan


def _add_stamped(buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> None:
    assert buf.fs_hz is not None
    if len(t):
        buf.add(_first(t), float(buf.fs_hz), v, t_s=t)


def _adopt(buf: SensorBuffer, rate: float, message: str, t_s: float) -> None:
    buf.set_rate(rate)
    buf.counters.rate_changes += 1
    buf._error(message, t_s)


def _duration(block: tuple[float, float, np.ndarray]) -> float:
    return len(block[2]) / block[1]


def _majority(votes: list[tuple[float, float]]) -> float:
    """The rate most of the data agrees on: ``votes`` are (rate, weight) pairs, rates within
    RATE_TOLERANCE are one; ties go to the latest vote's rate."""
    best, best_w = votes[-1][0], -1.0
    for r, _ in reversed(votes):
        w = sum(q_w for q, q_w in votes if _same_rate(q, r))
        if w > best_w:
            best, best_w = r, w
    return best


#: the names these had in tracker.py (still importable from there)
_RateInference = RateInference
_rate_from_times = rate_from_times
_rates_of_runs = rates_of_runs
