"""Issue 24, the tracker's update: each rewritten function against a copy of the old one kept
here as the oracle (main's code at 58fa036, verbatim but for names), on random inputs
(Hypothesis): every array bit for bit, every number and flag equal; the batched deflection
shapes (estimation/shapes.py) within the coarse x fine kernels' rounding (~1e-12 relative), their
reference phase exactly 0. The whole update's outputs are compared by ``bench/bench_worker.py --reference 58fa036``."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.estimation.buffer import SensorBuffer
from vivride_ros.estimation.spectrum import block_mean_gain

FEW = settings(max_examples=40, deadline=None)


# -- the old code (58fa036) ----------------------------------------------------------------
def old_read(self: SensorBuffer, n_slots: int, trim: bool = False):  # noqa: ANN201
    if self.empty:
        return np.zeros(0), math.nan, 0.0, np.zeros(0, dtype=bool)
    m = self.factor
    end = (self.newest_raw + 1) // m - 1
    first = end - n_slots + 1
    if 0 < n_slots <= self.cap and first >= max(self.first_raw // m, 0):
        p0 = first % self.cap
        if p0 + n_slots <= self.cap:
            cnt, sums = self.counts[p0:p0 + n_slots], self.sums[p0:p0 + n_slots]
        else:
            rest = p0 + n_slots - self.cap
            cnt = np.concatenate((self.counts[p0:], self.counts[:rest]))
            sums = np.concatenate((self.sums[p0:], self.sums[:rest]))
        if (cnt > 0).all():
            t_first = self.origin_s + (first * m + 0.5 * (m - 1)) / self.fs_hz
            return sums / cnt, t_first, 1.0, np.ones(n_slots, dtype=bool)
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
    t_first = self.origin_s + (first * m + 0.5 * (m - 1)) / self.fs_hz
    if not ok.any():
        return np.zeros(0), t_first, 0.0, np.zeros(0, dtype=bool)
    x = np.zeros(len(j))
    x[ok] = self.sums[pos[ok]] / cnt[ok]
    if not ok.all():
        k = np.arange(len(j))
        x[~ok] = np.interp(k[~ok], k[ok], x[ok])
    return x, t_first, fill, ok


def _same(a: tuple, b: tuple) -> bool:
    (xa, ta, fa, oa), (xb, tb, fb, ob) = a, b
    return (xa.dtype == xb.dtype and xa.tobytes() == xb.tobytes() and oa.tobytes() == ob.tobytes()
            and len(oa) == len(ob) and (ta == tb or (ta != ta and tb != tb)) and fa == fb
            and type(fa) is type(fb))


# a feed: blocks (start offset in samples from the last end, length, a NaN or not); negative
# offsets overlap, large ones make holes and gaps, very large ones jump past the ring (restart)
_feed = st.lists(st.tuples(st.sampled_from([0, 0, 0, 0, -7, 3, 40, 260, 900, 5000]),
                           st.integers(1, 400), st.booleans()), min_size=1, max_size=30)


@FEW
@given(feed=_feed, fs=st.sampled_from([10.0, 20.0, 100.0]), t0=st.floats(0.0, 1e9),
       reads=st.lists(st.integers(1, 400), min_size=1, max_size=4), seed=st.integers(0, 99))
def test_window_and_recent_reads_are_the_old_ones(feed, fs, t0, reads, seed) -> None:
    """The buffer's reads (``window_with_mask`` and ``recent``, filling, full, wrapped round the
    ring, after holes, gaps and restarts) are the old general read's, bit for bit, after every
    block of a random feed."""
    rng = np.random.default_rng(seed)
    buf = SensorBuffer("s", fs, 8.0, 2.0, 1.0, 0.002)  # (a short ring: reads wrap often)
    k = 0
    for off, n, nan in feed:
        start = max(k + off, 0)
        v = rng.standard_normal(n)
        if nan:
            v[int(rng.integers(n))] = np.nan
        buf.add(t0 + start / fs, fs, v)
        k = max(k, start + n)
        assert _same(buf.window_with_mask(), old_read(buf, buf.n_window))
        for r in reads:
            assert _same(buf._read(min(r, buf.n_window), trim=True),
                         old_read(buf, min(r, buf.n_window), trim=True))


def old_shape_at(self, f: float) -> np.ndarray:  # noqa: ANN001
    """VivTracker._shape_at of 58fa036 (without the clipped sensors' refit: none here): one
    windowed DTFT per group of windows with the kernel ``np.exp`` of every sample time, the
    block-mean gain per window's rate."""
    sp = self._spectra
    c = np.empty(len(sp.windows), dtype=complex)
    for key in sp.keys:
        times = np.arange(key[0]) / key[1]
        c[sp.groups[key]] = (sp.rows[key] @ np.exp(-2j * np.pi * f * times)) * sp.scales[key]
    gains = np.array([float(block_mean_gain(f, w.fs, w.factor)) for w in sp.windows])
    return c * np.exp(-2j * np.pi * f * sp.t_first) / gains / (2.0 * np.pi * f) ** 2


#: the batched shapes against the old form (issue 24: within 1e-9 relative of the old code, a
#: phase within 1e-10 rad absolute): one matrix product for the update's frequencies, so the
#: sums' order differs: within this much of the sum of the terms' moduli (a quiet frequency's
#: DTFT is a sum that cancels: relative to itself it moves by up to ~1e-13 there) ...
SHAPE_REL = 1e-14
#: ... plus the coarse x fine kernels' rounding (shapes.dtft_kernels): each kernel value within
#: EPS * (3 |theta| + 8) of ``np.exp(-i theta)``, ``theta = 2 pi f t`` (the old and the new
#: arguments each round by ~EPS |theta|, each of the three exponentials and the product by ~EPS)
EPS = 2.0 ** -52


def kernel_tol(theta: np.ndarray) -> np.ndarray:
    """The coarse x fine kernels' largest distance from the old ``np.exp`` (module comment)."""
    return EPS * (3.0 * np.abs(theta) + 8.0)


def sum_of_terms(self, f: float) -> np.ndarray:  # noqa: ANN001
    """Each window's sum of the moduli of its DTFT's terms at ``f``, as a displacement (the
    scale of a sum's rounding)."""
    sp = self._spectra
    out = np.empty(len(sp.windows))
    for key in sp.keys:
        out[sp.groups[key]] = np.abs(sp.rows[key]).sum(axis=1) * sp.scales[key]
    gains = np.array([float(block_mean_gain(f, w.fs, w.factor)) for w in sp.windows])
    return out / gains / (2.0 * np.pi * f) ** 2

# a sensor: raw rate, Hz (decimated to 20 Hz: factors 1, 5, 10), window length in slots
_sensor = st.tuples(st.sampled_from([20.0, 100.0, 200.0]), st.sampled_from([600, 600, 640]))


@FEW
@given(sensors=st.lists(_sensor, min_size=2, max_size=6), seed=st.integers(0, 99),
       freqs=st.lists(st.floats(0.05, 2.0), min_size=1, max_size=4))
def test_deflection_shapes_are_the_old_ones(sensors, seed, freqs) -> None:
    """Every sensor's complex amplitude at a frequency (``_shape_at``: the windowed DTFTs of the
    update's frequencies in one matrix product per group of windows, the block-mean gains per
    distinct rate) is the old one's within SHAPE_REL of its terms' moduli, with one group of
    windows or several, one rate or several, the frequencies asked for together or one by
    one."""
    from vivride_ros.estimation.sensors import SensorConfig
    from vivride_ros.estimation.tracker import RecentWindow, VivTracker

    rng = np.random.default_rng(seed)
    cfg = [SensorConfig(f"s{i}", 100.0 * i, ("z",), fs) for i, (fs, _) in enumerate(sensors)]
    tr = VivTracker(cfg)
    windows = []
    for c, (fs, n) in zip(cfg, sensors):
        factor = int(round(fs / 20.0))
        t = np.arange(n) / 20.0
        x = 0.01 * np.sin(2 * np.pi * 0.4 * t + rng.uniform(0, 6)) + 1e-3 * rng.standard_normal(n)
        windows.append(RecentWindow(c.id, x, fs / factor, fs, factor, 1000.0 + rng.uniform(0, 1),
                                    None, c.x_m, None))
    tr._peaks(windows)
    if tr._spectra is None:
        return
    for together in (True, False):
        tr._spectra.known.clear()
        if together:
            tr._measure_shapes(freqs)
        for f in freqs:
            new, old = tr._shape_at(f), old_shape_at(tr, f)
            theta = 2.0 * np.pi * f * max(key[0] / key[1] for key in tr._spectra.keys)
            tol = (SHAPE_REL + float(kernel_tol(theta))) * sum_of_terms(tr, f)
            assert np.all(np.abs(new - old) <= tol), (f, new, old)


@FEW
@given(freqs=st.lists(st.floats(0.0, 10.0), min_size=1, max_size=6),
       n=st.integers(1, 3000), fs=st.sampled_from([1.0, 20.0, 100.0]))
def test_dtft_kernels_are_the_old_exponentials_and_kept(freqs, n, fs) -> None:
    """Each row of the batched kernels (coarse x fine factors) is the old per-frequency kernel
    (``np.exp(-2j * np.pi * f * times)``, 58fa036's ``_kernel``) within the arguments' rounding
    (:func:`kernel_tol`), with no more than ``n`` columns; the kept or computed rows are
    :func:`dtft_kernels`' bit for bit; an update's kernels are kept for the next update only."""
    from vivride_ros.estimation.shapes import DtftKernels, dtft_kernels

    times = np.arange(n) / fs
    theta = 2.0 * np.pi * np.array(freqs)[:, None] * times[None, :]
    old = np.array([np.exp(-2j * np.pi * f * times) for f in freqs])
    new = dtft_kernels(np.array(freqs), n, fs)
    assert new.shape == old.shape
    assert np.all(np.abs(new - old) <= kernel_tol(theta))
    old = new
    cache = DtftKernels()
    assert cache.matrix(freqs[:1], n, fs).tobytes() == old[:1].tobytes()
    first = cache._now[(freqs[0], n, fs)]
    cache.roll()
    assert cache.matrix(freqs, n, fs).tobytes() == old.tobytes()  # (one kept, the rest new)
    assert cache._now[(freqs[0], n, fs)] is first  # (kept, not computed again)
    cache.roll()
    cache.roll()
    assert not cache._last and not cache._now  # (bounded: nothing asked for, nothing kept)


@FEW
@given(re=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=12), seed=st.integers(0, 99),
       nan_at=st.integers(-1, 11))
def test_reference_phases_are_the_old_ones_with_the_reference_at_zero(re, seed, nan_at) -> None:
    """The sensors' phases against the largest amplitude (the old ``np.angle(c conj(c_ref))``,
    the first NaN-free maximum) with the reference sensor's own exactly 0 (the phase
    convention: the old form left a rounding residue there), all 0 for a zero reference."""
    from vivride_ros.estimation.shapes import reference_phases

    rng = np.random.default_rng(seed)
    c = np.array(re) + 1j * rng.uniform(-1, 1, len(re))
    if 0 <= nan_at < len(c):
        c[nan_at] = complex(math.nan, math.nan)
    amp = np.abs(c)
    ref = int(np.argmax(np.where(np.isnan(amp), -np.inf, amp)))
    old = (np.angle(c * np.conj(c[ref])) if abs(c[ref]) > 0 else np.zeros(len(c)))
    i, phase = reference_phases(c)
    assert i == ref and phase[ref] == 0.0
    others = np.arange(len(c)) != ref
    assert np.array_equal(phase[others], old[others], equal_nan=True)
    i, phase = reference_phases(np.zeros(len(c), dtype=complex))
    assert not phase.any()


# a window: a tone clipped at a fraction of its amplitude (1: not clipped), offset, length,
# constant or not, and a NaN or not
_window = st.tuples(st.floats(0.05, 1.0), st.floats(-5.0, 5.0), st.sampled_from([50, 300, 301]),
                    st.booleans(), st.booleans())


@FEW
@given(windows=st.lists(_window, min_size=1, max_size=8), seed=st.integers(0, 99))
def test_filling_windows_clippings_are_find_clippings_own(windows, seed) -> None:
    """A filling window's clipping (``_collect``, ``_clippings_many``: ``find_clipping`` asked
    only of the windows the batched flat/saturated test finds saturated and not flat) is the
    old code's ``find_clipping`` of every window: the same levels, tolerance and usable samples,
    or None alike."""
    from vivride_ros.estimation.saturation import find_clipping
    from vivride_ros.estimation.tracker import _clippings_many

    rng = np.random.default_rng(seed)
    xs = []
    for clip, offset, n, flat, nan in windows:
        x = offset + (np.zeros(n) if flat else np.clip(
            np.sin(0.3 * np.arange(n)) + 1e-3 * rng.standard_normal(n), -clip, clip))
        if nan:
            x[int(rng.integers(n))] = np.nan
        xs.append(x)
    factors = [int(m) for m in rng.choice([1, 5], len(xs))]
    for x, m, new in zip(xs, factors, _clippings_many(xs, factors)):
        old = find_clipping(x, m)
        assert (old is None) == (new is None)
        if old is not None:
            assert (old.high_ms2, old.low_ms2, old.tolerance_ms2, old.dilate) == (
                new.high_ms2, new.low_ms2, new.tolerance_ms2, new.dilate)
            assert old.usable.tobytes() == new.usable.tobytes()


def test_a_filling_windows_clipping_is_found_and_reported() -> None:
    """While windows fill, a saturated sensor's clipping is found (``VivTracker.clipping``: what
    ``find_clipping`` finds in its samples with data) and named in its health; an unclipped
    sensor beside it has none."""
    from vivride_ros.estimation.saturation import find_clipping
    from vivride_ros.estimation.sensors import SensorConfig
    from vivride_ros.estimation.tracker import VivTracker

    fs = 20.0
    tr = VivTracker([SensorConfig("a", 100.0, ("z",), fs), SensorConfig("b", 300.0, ("z",), fs)])
    t = np.arange(int(30 * fs)) / fs  # 30 s of a 90 s window: filling
    tone = 0.5 * np.sin(2 * np.pi * 0.33 * t) + 1e-3 * np.random.default_rng(1).standard_normal(len(t))
    tr.add_block("a", 1000.0, fs, np.clip(tone, -0.3, 0.3))
    tr.add_block("b", 1000.0, fs, tone)
    health = {h.sensor_id: h for h in tr.update(1000.0 + 30.0).sensor_health}
    x, _, fill, ok = tr._buffers["a"].window_with_mask()
    want = find_clipping(x[ok], tr._buffers["a"].factor)
    assert fill < tr.params.min_fill and want is not None and "b" not in tr.clipping
    got = tr.clipping["a"]
    assert (got.high_ms2, got.low_ms2) == (want.high_ms2, want.low_ms2)
    assert got.usable.tobytes() == want.usable.tobytes()
    assert "clip" in health["a"].message and "clip" not in health["b"].message
