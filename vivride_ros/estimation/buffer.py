"""Per-sensor ingest buffer: timestamps to a sample grid, reordering, gaps, decimation.

Samples are placed on the sensor's nominal sample grid ``index = round((t - origin) fs)``
and accumulated into block-mean slots of ``M`` raw samples (the decimation of
:func:`~vivride_ros.estimation.spectrum.block_mean`), held in fixed-size rings: memory does not
grow with the stream length. Because a slot is a sum and a count, blocks can arrive in any order
within the ring's span and give the same window; a raw-sample coverage ring identifies duplicates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vivride_ros.estimation.spectrum import DECIMATED_RATE_HZ, FloatArray, decimation_factor

#: Relative sampling-rate difference accepted as "the same rate" (timestamp-derived rates jitter).
RATE_TOLERANCE = 1e-3
#: Highest sampling rate accepted, Hz (structural accelerometers: 10-1000 Hz). A sensor's ring
#: holds (window_s + reorder_s) * rate raw samples, so this bounds its memory.
MAX_SAMPLE_RATE_HZ = 2000.0
#: Most samples (values, all axes) in one block or one call; larger blocks are refused.
MAX_BLOCK_SAMPLES = 1 << 20
#: Largest plausible acceleration, m/s^2 (~100 g; deck accelerometers span +-2..16 g). Larger
#: values are dropped and counted with NaN/inf: in a spectrum they would overflow to inf.
MAX_ABS_ACCEL_MS2 = 1000.0


def _fill_ring(ring: np.ndarray, start: int, stop: int, value: float | bool) -> None:
    """``ring[i % len(ring)] = value`` for ``start <= i < stop`` (fewer than ``len(ring)``
    indices, ``start >= 0``), as one or two slices."""
    n, a = len(ring), start % len(ring)
    b = a + (stop - start)
    if b <= n:
        ring[a:b] = value
    else:
        ring[a:] = value
        ring[:b - n] = value


def ring_bytes(fs_hz: float, window_s: float, reorder_s: float) -> int:
    """Memory of one :class:`SensorBuffer` at ``fs_hz``, bytes (sums, counts, coverage)."""
    factor = decimation_factor(fs_hz, DECIMATED_RATE_HZ)
    fsd = fs_hz / factor
    cap = int(round(window_s * fsd)) + int(math.ceil(reorder_s * fsd)) + 2
    return cap * 16 + cap * factor


@dataclass
class SensorCounters:
    """Cumulative ingest counters of one sensor (reported in /diagnostics)."""

    samples: int = 0
    nan_dropped: int = 0  # NaN, inf or beyond MAX_ABS_ACCEL_MS2
    out_of_order: int = 0
    duplicates: int = 0
    gaps: int = 0
    rate_mismatch: int = 0
    late_dropped: int = 0
    blocks: int = 0
    rate_changes: int = 0


class SensorBuffer:
    """Ring buffer of block-mean slots for one sensor's vertical acceleration (m/s^2)."""

    def __init__(
        self,
        sensor_id: str,
        fs_hz: float | None,
        window_s: float,
        reorder_s: float,
        gap_limit_s: float,
        jitter_tolerance_s: float,
    ) -> None:
        self.sensor_id = sensor_id
        self.nominal_fs_hz = fs_hz
        self.window_s = window_s
        self.reorder_s = reorder_s
        self.gap_limit_s = gap_limit_s
        self.jitter_tolerance_s = jitter_tolerance_s
        self.counters = SensorCounters()
        self.fs_hz: float | None = None
        self.last_error = ""
        self.last_error_time_s = -math.inf
        self.error_serial = 0
        self.resets = 0
        self.pending_gaps = []
        if fs_hz is not None:
            self._configure(fs_hz)

    # -- set-up -------------------------------------------------------------------------------
    def _configure(self, fs_hz: float) -> None:
        self.fs_hz = float(fs_hz)
        self.factor = decimation_factor(fs_hz, DECIMATED_RATE_HZ)
        self.fsd_hz = self.fs_hz / self.factor
        self.n_window = int(round(self.window_s * self.fsd_hz))
        self.cap = self.n_window + int(math.ceil(self.reorder_s * self.fsd_hz)) + 2
        self.raw_cap = self.cap * self.factor
        self.sums = np.zeros(self.cap)
        self.counts = np.zeros(self.cap, dtype=np.int64)
        self.covered = np.zeros(self.raw_cap, dtype=bool)
        self._clear_state()

    def _clear_state(self) -> None:
        self.origin_s = 0.0
        self.newest_raw = -1  # -1: empty
        self.sums[:] = 0.0
        self.counts[:] = 0
        self.covered[:] = False
        self.first_raw = 0  # first raw index since the last reset
        self.pending_gaps: list[tuple[int, int]] = []

    def set_rate(self, fs_hz: float) -> None:
        """Take ``fs_hz`` as the sensor's rate from now on (a new ring: the window restarts)."""
        if not (math.isfinite(fs_hz) and 0 < fs_hz <= MAX_SAMPLE_RATE_HZ):
            raise ValueError(f"fs_hz: must be in (0, {MAX_SAMPLE_RATE_HZ:g}], got {fs_hz!r}")
        if self.fs_hz is not None:
            self.resets += 1
        self._configure(fs_hz)

    def reset(self) -> None:
        """Forget all buffered samples (after a gap); counters are kept."""
        if self.fs_hz is not None:
            self._clear_state()
        self.resets += 1

    # -- properties -----------------------------------------------------------------------------
    @property
    def empty(self) -> bool:
        return self.fs_hz is None or self.newest_raw < 0

    @property
    def last_sample_time_s(self) -> float | None:
        if self.empty:
            return None
        assert self.fs_hz is not None
        return self.origin_s + self.newest_raw / self.fs_hz

    def _error(self, message: str, now_s: float) -> None:
        self.error_serial += 1
        self.last_error = message
        self.last_error_time_s = now_s

    # -- ingest -------------------------------------------------------------------------------
    def add(
        self, t0_s: float, fs_hz: float, values: FloatArray, t_s: FloatArray | None = None
    ) -> None:
        """Add samples: a block starting at ``t0_s`` at ``fs_hz``, or explicit times ``t_s``.

        Never raises for bad data; everything unusual is counted (see :class:`SensorCounters`).
        """
        c = self.counters
        c.blocks += 1
        n_in = len(values)
        if not (math.isfinite(fs_hz) and fs_hz > 0):
            c.rate_mismatch += 1
            self._error(f"sampling rate {fs_hz!r} Hz is not a positive number; block dropped", t0_s)
            return
        if fs_hz > MAX_SAMPLE_RATE_HZ:
            c.rate_mismatch += 1
            self._error(f"sampling rate {fs_hz:.6g} Hz is above the {MAX_SAMPLE_RATE_HZ:g} Hz "
                        "limit; block dropped", t0_s)
            return
        if n_in > MAX_BLOCK_SAMPLES:
            c.rate_mismatch += 1
            self._error(f"block of {n_in} samples is above the {MAX_BLOCK_SAMPLES} limit; "
                        "block dropped", t0_s)
            return
        if self.fs_hz is None:
            self._configure(fs_hz)
        assert self.fs_hz is not None
        if abs(fs_hz - self.fs_hz) > RATE_TOLERANCE * self.fs_hz:
            c.rate_mismatch += 1
            self._error(
                f"sampling rate mismatch: block at {fs_hz:g} Hz, sensor configured for "
                f"{self.fs_hz:g} Hz; block dropped",
                t0_s,
            )
            return
        if not math.isfinite(t0_s):
            c.nan_dropped += n_in
            self._error("non-finite timestamp; block dropped", t0_s)
            return
        fs = self.fs_hz
        values = np.asarray(values, dtype=float)
        if t_s is None:
            rel = np.arange(n_in, dtype=np.int64)
        else:
            ts = np.asarray(t_s, dtype=float)
            good_t = np.isfinite(ts)
            if not good_t.all():
                c.nan_dropped += int((~good_t).sum())
                values, ts = values[good_t], ts[good_t]
                n_in = len(values)
                if n_in == 0:
                    return
            t0_s = float(ts.min())  # stamps may arrive unsorted: index from the earliest
            rel = np.rint((ts - t0_s) * fs).astype(np.int64)
        finite = np.abs(values) <= MAX_ABS_ACCEL_MS2  # False for NaN too
        if not finite.all():
            c.nan_dropped += int((~finite).sum())
            values, rel = values[finite], rel[finite]
        if len(values) == 0:
            return
        if self.newest_raw < 0:
            self.origin_s = t0_s
            start = 0
        else:
            pos = (t0_s - self.origin_s) * fs
            expected = self.newest_raw + 1
            if abs(pos - expected) <= self.jitter_tolerance_s * fs:
                start = expected  # contiguous block with a jittered stamp
            else:
                start = int(math.floor(pos + 0.5))
            gap = start + int(rel[0]) - self.newest_raw
            if gap - 1 > self.gap_limit_s * fs:
                # A hole: it may still be filled by late blocks, so nothing is reset here;
                # window() ignores data before a hole longer than the gap limit, and
                # confirm_gaps() counts the holes still open at the next update.
                if len(self.pending_gaps) < 16:
                    self.pending_gaps.append((self.newest_raw, start + int(rel[0])))
            elif start + int(rel[-1]) < self.newest_raw - 2 * self.raw_cap:
                # time jumped back by more than two ring spans (clock reset, bag restarted)
                c.gaps += 1
                self._error("timestamp jumped backwards; window reset", t0_s)
                self._clear_state()
                self.resets += 1
                self.origin_s = t0_s
                start = 0
        idx = start + rel
        self._insert(idx, values, increasing=t_s is None)

    def _insert(self, idx: np.ndarray, values: FloatArray, increasing: bool = False) -> None:
        """Accumulate ``values`` at raw indices ``idx``; ``increasing``: ``idx`` is strictly
        increasing (a block), so it holds no repeated index."""
        newest = self.newest_raw
        lo, hi = int(idx[0]), int(idx[-1])
        if (newest < lo and hi - lo < self.raw_cap
                and (increasing or len(idx) == 1 or bool((idx[1:] > idx[:-1]).all()))):
            # the usual case: strictly increasing, all after the newest, within one ring span;
            # _insert_any would find nothing too old, late, old or repeated in it
            self._place(idx, values, newest, hi, increasing=True)
            return
        self._insert_any(idx, values, increasing)

    def _insert_any(self, idx: np.ndarray, values: FloatArray, increasing: bool = False) -> None:
        """:meth:`_insert` of any indices: what is too old, late, already covered or repeated is
        counted and dropped (each step keeps the order of the rest)."""
        c = self.counters
        if len(idx) and int(idx.max()) - int(idx.min()) >= self.raw_cap:
            # One call spanning more than the ring (e.g. a long Imu batch): only the newest
            # raw_cap samples can be held; older ones would alias onto the same slots.
            keep = idx > int(idx.max()) - self.raw_cap
            c.samples += int((~keep).sum())  # valid samples, only older than the window
            idx, values = idx[keep], values[keep]
        newest = self.newest_raw
        oldest_allowed = newest - self.raw_cap + 1 if newest >= 0 else -(1 << 62)
        late = idx < max(oldest_allowed, 0) if newest >= 0 else np.zeros(len(idx), dtype=bool)
        if late.any():
            c.late_dropped += int(late.sum())
            c.out_of_order += 1
            idx, values = idx[~late], values[~late]
            if len(idx) == 0:
                return
        old = idx <= newest
        if old.any():
            ring = idx[old] % self.raw_cap
            dup = self.covered[ring]
            if dup.any():
                c.duplicates += int(dup.sum())
            if not dup.all():
                c.out_of_order += 1
            keep = np.ones(len(idx), dtype=bool)
            keep[np.flatnonzero(old)[dup]] = False
            idx, values = idx[keep], values[keep]
            if len(idx) == 0:
                return
        # within one call, repeated indices (jittered per-sample stamps) are duplicates too
        if len(idx) > 1 and not increasing and not (idx[1:] > idx[:-1]).all():
            # (strictly increasing stamps, the usual case, hold none: np.unique would keep them
            # as they are, in the same order)
            uniq, first = np.unique(idx, return_index=True)
            if len(uniq) != len(idx):
                c.duplicates += len(idx) - len(uniq)
                idx, values = uniq, values[first]
        self._place(idx, values, newest, int(idx.max()))

    def _place(self, idx: np.ndarray, values: FloatArray, newest: int, top: int,
               increasing: bool = False) -> None:
        """Accumulate samples that are all to be kept at raw indices ``idx`` (their largest:
        ``top``; ``newest``: the newest index before them; ``increasing``: ``idx`` is strictly
        increasing)."""
        c = self.counters
        if top > newest:
            self._advance(newest, top)
        if increasing and top - int(idx[0]) == len(idx) - 1:
            _fill_ring(self.covered, int(idx[0]), top + 1, True)  # (contiguous indices)
        else:
            self.covered[idx % self.raw_cap] = True
        slots = (idx // self.factor) % self.cap
        if len(idx) == 1:
            self.sums[slots[0]] += values[0]
            self.counts[slots[0]] += 1
        else:
            np.add.at(self.sums, slots, values)
            np.add.at(self.counts, slots, 1)
        c.samples += len(idx)

    def _advance(self, old_newest: int, new_newest: int) -> None:
        """Clear ring positions that the newest index moves over."""
        lo = old_newest + 1
        if new_newest - lo + 1 >= self.raw_cap:
            self.covered[:] = False
        else:
            _fill_ring(self.covered, lo, new_newest + 1, False)
        old_slot = old_newest // self.factor if old_newest >= 0 else -1
        new_slot = new_newest // self.factor
        if new_slot > old_slot:
            if new_slot - old_slot >= self.cap:
                self.sums[:] = 0.0
                self.counts[:] = 0
            else:
                _fill_ring(self.sums, old_slot + 1, new_slot + 1, 0.0)
                _fill_ring(self.counts, old_slot + 1, new_slot + 1, 0)
        if old_newest < 0:
            self.first_raw = 0
        self.newest_raw = new_newest

    def gap_slots(self) -> int:
        """Number of missing slots that makes a hole a gap (``gap_limit_s``)."""
        return int(math.floor(self.gap_limit_s * self.fsd_hz))

    def _last_long_hole(self, ok: np.ndarray) -> int:
        """Index just after the latest run of missing slots longer than the gap limit (0: none)."""
        idx = np.flatnonzero(ok)
        if idx.size < 2:
            return 0
        d = np.diff(idx)
        long = np.flatnonzero(d - 1 > self.gap_slots())
        return int(idx[long[-1] + 1]) if long.size else 0

    def confirm_gaps(self, now_s: float) -> None:
        """Count holes longer than the gap limit that late blocks have not filled.

        Called once per update; holes filled by late blocks meanwhile are not gaps.
        """
        if not self.pending_gaps or self.fs_hz is None:
            return
        m = self.factor
        oldest_slot = (self.newest_raw // m) - self.cap + 1
        for a_raw, b_raw in self.pending_gaps:
            lo, hi = a_raw // m + 1, b_raw // m  # slots strictly inside the hole
            if lo < oldest_slot:
                open_hole = True  # part of the hole has left the ring: cannot be filled any more
            else:
                j = np.arange(lo, hi)
                ok = self.counts[j % self.cap] > 0
                ok = np.concatenate(([True], ok, [True]))
                open_hole = self._last_long_hole(ok) > 0
            if open_hole:
                self.counters.gaps += 1
                self._error(f"gap of {(b_raw - a_raw - 1) / self.fs_hz:.3g} s > gap_limit_s "
                            f"{self.gap_limit_s:g} s; window restarted", now_s)
        self.pending_gaps = []

    # -- read-out -----------------------------------------------------------------------------
    def window(self) -> tuple[FloatArray, float, float]:
        """The latest analysis window of complete slots.

        Returns ``(x, t_first_s, fill)``: block-mean samples at ``fsd_hz`` (missing slots
        linearly interpolated), the time of the first slot's centre, s, and the fraction of slots
        in the window that hold data (< 1 while filling after a start or a reset).
        """
        return self._read(self.n_window)[:3]

    def window_with_mask(self) -> tuple[FloatArray, float, float, np.ndarray]:
        """:meth:`window` and the mask of the slots that hold data."""
        return self._read(self.n_window)

    def recent(self, n_slots: int) -> tuple[FloatArray, float, np.ndarray]:
        """The newest ``n_slots`` complete slots, trimmed to data after the last start or gap.

        Returns ``(x, t_first_s, ok)`` like :meth:`window`, over at most ``n_slots`` slots (the
        short support of the safety path) beginning at the first slot that holds data; ``ok``
        marks the slots that hold data (the others are interpolated).
        """
        x, t_first, _, ok = self._read(min(int(n_slots), self.n_window), trim=True)
        return x, t_first, ok

    def _means(self, first: int, n: int) -> FloatArray | None:
        """The block means ``sums / counts`` of the ``n`` (<= ``cap``) slots from slot ``first``
        (>= 0), as one or two slices of the ring divided into one new array (no concatenation);
        None when one of those slots holds no sample."""
        p0 = first % self.cap
        if p0 + n <= self.cap:  # one slice
            cnt = self.counts[p0:p0 + n]
            return self.sums[p0:p0 + n] / cnt if cnt.all() else None  # (counts are >= 0)
        k = self.cap - p0
        cnt_a, cnt_b = self.counts[p0:], self.counts[:n - k]
        if not (cnt_a.all() and cnt_b.all()):
            return None
        x = np.empty(n)
        np.divide(self.sums[p0:], cnt_a, out=x[:k])
        np.divide(self.sums[:n - k], cnt_b, out=x[k:])
        return x

    def _slot_time(self, slot: int) -> float:
        """The time of slot ``slot``'s block mean, s (the middle of its ``factor`` raw samples)."""
        m = self.factor
        assert self.fs_hz is not None
        return self.origin_s + (slot * m + 0.5 * (m - 1)) / self.fs_hz

    def _read(self, n_slots: int, trim: bool = False):  # noqa: ANN202
        if self.empty:
            return np.zeros(0), math.nan, 0.0, np.zeros(0, dtype=bool)
        m = self.factor
        # last complete slot (the newest may still be filling)
        end = (self.newest_raw + 1) // m - 1
        first = end - n_slots + 1
        start = max(self.first_raw // m, 0)  # the first slot since the last start
        if 0 < n_slots <= self.cap and first >= start:
            # the usual case, every slot of the range written: contiguous slices of the ring,
            # and the general path below would mask, cut and interpolate nothing
            x = self._means(first, n_slots)
            if x is not None:
                t_first = self._slot_time(first)
                return x, t_first, 1.0, np.ones(n_slots, dtype=bool)
        elif 0 < n_slots <= self.cap and first < start <= end:
            # filling after a start: every slot since the start written (the usual case while
            # filling). The general path's values: the slots before the start masked out and
            # interpolated, i.e. the first mean repeated (np.interp's left value); no hole to
            # cut; trimmed (``recent``), just the slots since the start
            x = self._means(start, end - start + 1)
            if x is not None:
                lead = start - first
                if trim:
                    t_first = self._slot_time(start)
                    return x, t_first, 1.0, np.ones(len(x), dtype=bool)
                out = np.empty(n_slots)
                out[lead:] = x
                out[:lead] = x[0]
                ok = np.zeros(n_slots, dtype=bool)
                ok[lead:] = True
                t_first = self._slot_time(first)
                return out, t_first, len(x) / n_slots, ok
        j = np.arange(first, end + 1)
        pos = j % self.cap
        cnt = self.counts[pos].copy()
        cnt[j < self.first_raw // m] = 0
        cnt[j < 0] = 0
        ok = cnt > 0
        cut = self._last_long_hole(ok)
        if cut > 0:
            ok[:cut] = False
        if trim and len(ok):
            lead = int(np.argmax(ok)) if ok.any() else len(ok)
            if lead:
                j, pos, cnt, ok = j[lead:], pos[lead:], cnt[lead:], ok[lead:]
                first += lead
        fill = float(ok.mean()) if len(ok) else 0.0
        t_first = self._slot_time(first)
        if not ok.any():
            return np.zeros(0), t_first, 0.0, np.zeros(0, dtype=bool)
        x = np.zeros(len(j))
        x[ok] = self.sums[pos[ok]] / cnt[ok]
        if not ok.all():
            k = np.arange(len(j))
            x[~ok] = np.interp(k[~ok], k[ok], x[ok])
        return x, t_first, fill, ok
