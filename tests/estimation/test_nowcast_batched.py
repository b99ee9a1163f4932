"""The safety path's batched noise spectra and variances against the per-sensor formulas they
replaced (issue 24: the same numbers on random inputs).

Oracles: the per-sensor code of 58fa036, kept here verbatim (``_old_*``): one sensor's clip
levels by the 1-D median, its Hann periodogram, its exclusion by ``np.interp`` and the variance
with ``np.maximum.at``. The batched functions must equal them bit for bit (the handled peaks'
subtraction cancels most of the variance's sum, so a reordered sum is visible downstream).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.estimation.detector import DOMINANCE_HALF_BINS
from vivride_ros.estimation.noise_spectra import (
    NoiseGroup,
    SensorNoise,
    estimator_variance_rows,
    reexclude,
    sensors_noise,
)
from vivride_ros.estimation.spectrum import MAD_NORMAL_SCALE, median, windowed_rows

# -- the per-sensor formulas of 58fa036 (estimation/nowcast.py), the oracle -------------------


def _old_exclude(raw: np.ndarray, n: int, fsd: float, peaks_hz: dict[int, float]):  # noqa: ANN202
    df = fsd / n
    k = np.arange(len(raw))
    sel = {key: np.abs(k - f / df) <= DOMINANCE_HALF_BINS for key, f in peaks_hz.items()}
    bad = np.zeros(len(raw), dtype=bool)
    for m in sel.values():
        bad |= m
    psd = raw.copy()
    peaks = {}
    if not bad.any() or bad.all():
        return psd, peaks
    psd[bad] = np.interp(k[bad], k[~bad], raw[~bad])
    for key, m in sel.items():
        idx = np.flatnonzero(m)
        if idx.size:
            peaks[key] = (idx, np.maximum(raw[idx] - psd[idx], 0.0))
    return psd, peaks


def _old_sensor_noise(x: np.ndarray, fsd: float, peaks_hz: dict[int, float]):  # noqa: ANN202
    med = median(x)
    mad = median(np.abs(x - med)) * MAD_NORMAL_SCALE
    clip = (med - 10 * mad, med + 10 * mad) if mad > 0 else (-math.inf, math.inf)
    n = len(x)
    rows, scale = windowed_rows(np.clip(x, *clip)[None, :])
    raw = np.abs(np.fft.rfft(rows[0]) * scale) ** 2 * (n / (6.0 * fsd))
    psd, peaks = _old_exclude(raw, n, fsd, peaks_hz)
    return raw, psd, peaks, clip


def _old_variance(h2: np.ndarray, raw: np.ndarray, peaks_of: dict, n: int, fsd: float,
                  handled: list[int]) -> np.ndarray:
    df = fsd / n
    var = h2 @ raw
    peaks = [peaks_of[key] for key in handled if key in peaks_of]
    if len(peaks) == 1:
        idx, ex = peaks[0]
        nz = ex != 0
        var = var - h2[:, idx[nz]] @ ex[nz]
    elif peaks:
        excess = np.zeros(h2.shape[1])
        with np.errstate(invalid="ignore"):  # (a NaN row)
            for idx, ex in peaks:
                np.maximum.at(excess, idx, ex)
        u = np.flatnonzero(excess)
        var = var - h2[:, u] @ excess[u]
    return 2.0 * np.maximum(var, 0.0) * df


# -- random inputs --------------------------------------------------------------------------


def _windows(seed: int) -> tuple[list[tuple[str, np.ndarray, float]], dict[int, float]]:
    """Sensors' windows of one or two lengths and rates (tones, noise, spikes, a constant or a
    NaN row now and then) and 0-4 peaks, some overlapping, some off the grid."""
    rng = np.random.default_rng(seed)
    shapes = [(int(rng.integers(16, 240)), float(rng.choice([10.0, 20.0, 25.0])))
              for _ in range(int(rng.integers(1, 3)))]
    out = []
    for i in range(int(rng.integers(1, 6))):
        n, fsd = shapes[i % len(shapes)]
        t = np.arange(n) / fsd
        x = rng.normal(0, rng.uniform(1e-3, 1), n) + rng.uniform(0, 5) * np.sin(
            2 * np.pi * rng.uniform(0.05, 0.45) * fsd * t + rng.uniform(0, 6)) + rng.uniform(-2, 2)
        kind = rng.integers(0, 8)
        if kind == 0:
            x = np.full(n, rng.uniform(-1, 1))  # (MAD 0: no clip)
        elif kind == 1:
            x[rng.integers(0, n)] = np.nan
        elif kind == 2:
            x[rng.integers(0, n)] += 1e3  # a spike, clipped
        out.append((f"s{i}", x, fsd))
    fmax = max(f for _, f in shapes) / 2
    peaks = {int(k): float(rng.uniform(-0.05, 1.05) * fmax)
             for k in rng.choice([-3, -2, -1, 1, 2, 3, 7], size=int(rng.integers(0, 5)),
                                 replace=False)}
    if peaks and rng.integers(0, 2):  # two peaks a bin or two apart (overlapping exclusions)
        k0 = next(iter(peaks))
        peaks[99] = peaks[k0] + rng.uniform(0, 2) * shapes[0][1] / shapes[0][0]
    return out, peaks


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a, b, equal_nan=True)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sensors_noise_equals_the_per_sensor_spectra(seed: int) -> None:
    windows, peaks = _windows(seed)
    noise, groups = sensors_noise(windows, peaks)
    assert list(noise) == [sid for sid, _, _ in windows]
    assert sorted(s for g in groups for s in g.sids) == sorted(noise)
    for sid, x, fsd in windows:
        raw, psd, old_peaks, clip = _old_sensor_noise(x, fsd, peaks)
        sn = noise[sid]
        assert (sn.n, sn.fsd) == (len(x), fsd)
        assert _same(np.array(sn.clip), np.array(clip))
        assert _same(sn.raw, raw) and _same(sn.psd, psd)
        assert sorted(sn.peaks) == sorted(old_peaks)
        for key, (idx, ex) in old_peaks.items():
            assert _same(sn.peaks[key][0], idx) and _same(sn.peaks[key][1], ex)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_reexclusion_equals_a_fresh_per_sensor_exclusion(seed: int) -> None:
    windows, peaks = _windows(seed)
    noise, groups = sensors_noise(windows, {})
    reexclude(groups, noise, peaks)
    for sid, x, fsd in windows:
        psd, old_peaks = _old_exclude(noise[sid].raw, len(x), fsd, peaks)
        assert _same(noise[sid].psd, psd)
        assert sorted(noise[sid].peaks) == sorted(old_peaks)
        for key, (idx, ex) in old_peaks.items():
            assert _same(noise[sid].peaks[key][1], ex)
        one = SensorNoise(noise[sid].raw.copy(), len(x), fsd, (0.0, 0.0), raw=noise[sid].raw)
        one.exclude(peaks)
        assert _same(one.psd, psd)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_group_variance_equals_the_per_sensor_variance(seed: int) -> None:
    windows, peaks = _windows(seed)
    rng = np.random.default_rng(seed + 1)
    _, groups = sensors_noise(windows, peaks)
    for g in groups:
        # estimator response powers (some exactly 0) and a random subset of handled keys
        h2 = rng.exponential(1.0, (int(rng.integers(1, 7)), g.raw.shape[1]))
        h2[:, rng.random(g.raw.shape[1]) < 0.2] = 0.0
        handled = [k for k in [*peaks, 5] if rng.integers(0, 2)]
        got = estimator_variance_rows(h2, g, handled)
        assert got.shape == (h2.shape[0], len(g.sids))
        for r in range(len(g.sids)):
            of_row = {key: (idx, ex[r]) for key, (idx, ex) in g.peaks.items()}
            want = _old_variance(h2, g.raw[r], of_row, g.n, g.fsd, handled)
            assert _same(got[:, r], want)


def test_a_peak_over_the_whole_grid_or_none_leaves_the_spectrum() -> None:
    """Edge cases the random inputs rarely reach: every bin excluded (nothing to interpolate
    from: the spectrum is kept, no peak) and a peak off the grid."""
    x = np.random.default_rng(3).normal(size=(2, 16))
    windows = [("a", x[0], 10.0), ("b", x[1], 10.0)]
    for peaks in ({1: 0.0, 2: 1.5, 3: 3.1, 4: 4.6}, {1: 50.0}):
        noise, (g,) = sensors_noise(windows, peaks)
        for sid, xs, fsd in windows:
            raw, psd, old_peaks, _ = _old_sensor_noise(xs, fsd, peaks)
            assert _same(noise[sid].psd, psd) and noise[sid].peaks == old_peaks == {}
        assert isinstance(g, NoiseGroup) and g.peaks == {}
        h2 = np.ones((2, g.raw.shape[1]))
        want = np.stack([2.0 * np.maximum(h2 @ r, 0.0) * (10.0 / 16) for r in g.raw], axis=1)
        assert _same(estimator_variance_rows(h2, g, [1]), want)


def _old_recent_peaks(windows, band_hz, max_peaks, min_ratio):  # noqa: ANN001, ANN202
    """58fa036's ``nowcast.recent_peaks`` (one spectrum per call)."""
    from vivride_ros.estimation.detector import (
        HANN3_EFFICIENCY, band_bins_n, find_peaks, frequency_std_hz)
    from vivride_ros.estimation.peaks import peak_exclusions
    from vivride_ros.estimation.spectrum import hann_interpolate, noise_floor_power

    if not windows:
        return []
    groups: dict = {}
    for w in windows:
        groups.setdefault((len(w.x), w.fsd), []).append(w)
    (n, fsd), ws = max(groups.items(), key=lambda kv: (len(kv[1]), kv[0][0]))
    rows, scale = windowed_rows(np.stack([w.x for w in ws]))
    spec = np.fft.rfft(rows, axis=1) * scale
    total = (spec.real**2 + spec.imag**2).sum(axis=0)
    df = fsd / n
    lo, hi = band_bins_n(df, len(total), band_hz)
    ks = find_peaks(total, lo, hi, max_peaks, min_ratio)
    if not ks:
        return []
    floor = noise_floor_power(total, lo, hi, peak_exclusions(ks))
    mag = np.sqrt(total)
    out = []
    for k in ks:
        delta, amp = hann_interpolate(float(mag[k - 1]), float(mag[k]), float(mag[k + 1]))
        snr = float(total[k] / floor) if floor > 0 else math.inf
        f = (k + delta) * df
        amp_m = amp / math.sqrt(len(ws)) / (2 * math.pi * f) ** 2 if f > 0 else 0.0
        out.append((f, frequency_std_hz(snr, n / fsd, HANN3_EFFICIENCY), amp_m))
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_recent_peaks_from_a_shared_spectrum_equal_the_per_search_ones(seed: int) -> None:
    """One spectrum serves the band's and the guard band's searches of a refresh: each search's
    peaks equal the old per-call ones, from the windows or from the shared spectrum."""
    from vivride_ros.estimation.nowcast import recent_peaks, recent_spectrum
    from vivride_ros.estimation.tracker import RecentWindow

    windows, _ = _windows(seed)
    ws = [RecentWindow(sid, np.nan_to_num(x), fsd, fsd, 1, 0.0, None, 0.0, None)
          for sid, x, fsd in windows]
    spectrum = recent_spectrum(ws)
    for band, most, ratio in (((0.1, 1.0), 5, 10.0), ((1.0, 4.0), 3, 20.0), ((0.0, 9.0), 8, 2.0)):
        want = _old_recent_peaks(ws, band, most, ratio)
        assert recent_peaks(ws, band, most, ratio) == want
        assert recent_peaks(spectrum, band, most, ratio) == want
    assert recent_peaks([], (0.1, 1.0), 5, 10.0) == [] == recent_peaks(None, (0.1, 1.0), 5, 10.0)
