"""Close modes: two bridge modes inside one spectral peak of a short window.

The safety path's search for components the tracker does not follow yet
(:func:`~vivride_ros.estimation.nowcast.recent_peaks`) picks peaks of a Hann spectrum of the
recent window (15-90 s). Its main lobe is +-2 bins (``2 / T``) wide, so two modes 0.053 Hz apart
(V8 0.328 Hz and V9 0.381 Hz of the default bridge) show as one peak in between until ~3 bins
apart, i.e. for the first ~55 s after a start and in every 30 s search window. One component fitted
there absorbs both: a beat, estimated at a frequency that is not there and up to the sum of the
two amplitudes.

:func:`split_peak` tests, for a peak whose main lobe (``SPLIT_REACH_BINS / T``) holds two
adjacent bridge modes, whether two tones (one in each mode's match window, each with a linear
amplitude trend, frequencies shared by all sensors) explain the window better than one tone with
a trend anywhere around the peak (the null: one growing tone; a fast-growing tone's long-window
side peaks are that, and the trend explains them). A split needs the pair's residual to be at
most ``1 / SPLIT_RSS_RATIO`` of the single tone's, both frequencies inside their windows (not on
the edge: an optimum there is a tone outside the mode's window) and the weaker tone at least
``SPLIT_MIN_SHARE`` of the stronger. The frequencies are the grid minimum of the residual
(variable projection: the amplitudes are linear, solved for every pair of the grid at once),
refined by a parabola; their 1-sigma is from the residual's curvature (Gauss-Newton: ``var(f) =
2 s^2 [H^-1]``, ``s^2`` the residual variance per sample), never below
``SPLIT_FREQ_FLOOR_CYCLES / T``. The frequencies come from constant amplitudes where the trends
explain little (``STEADY_ENERGY_FRACTION``, ``STEADY_RSS_RATIO``): a trend absorbs a common
frequency error of the pair, so the trend model's minimum is flat along it. The windows are
block-mean decimated first (``SPLIT_RATE_FACTOR``): the cost is linear in their length; and
where the single tone leaves almost nothing in the band (``SPLIT_QUICK_FRACTION``: a lone
lock-in) no pair is fitted at all.

This is the model of :mod:`~vivride_ros.estimation.nowcast` (tones with linear amplitude trends
plus an offset and a drift), fitted for its frequencies. References: Golub, G. H., Pereyra, V.
(1973), The differentiation of pseudo-inverses and nonlinear least squares problems whose
variables separate, SIAM J. Numer. Anal. 10; Stoica, P., Moses, R. (2005), Spectral Analysis of
Signals, ch. 4 (nonlinear least squares for sinusoids, resolution beyond the periodogram's).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vivride_ros.estimation.spectrum import block_mean_gain
from vivride_ros.estimation.tracker import RecentWindow

#: A peak's partner modes are searched within this many bins (``1 / T``) of it: the Hann
#: spectrum separates two tones into two peaks only beyond about 3 bins.
SPLIT_REACH_BINS = 3.0
#: The two tones must leave at most this fraction ... of the single tone's residual (a single
#: growing tone with a bent envelope, its residual halved by a spurious partner, is no split).
SPLIT_RSS_RATIO = 3.0
#: The weaker tone must hold at least this fraction of the stronger's amplitude (rms over the
#: sensors).
SPLIT_MIN_SHARE = 0.2
#: Two tones closer than this many cycles over a window are not told apart, nor fitted jointly
#: by the amplitude of now where one of them has a constant amplitude (at 0.8 cycles the
#: joint fit's 1-sigma is then ~1.4 times a lone tone's) ...
JOINT_MIN_CYCLES = 0.5
#: The frequencies come from constant amplitudes when the amplitude trends explain at most this
#: fraction of the energy the tones explain (a change of ~15 % of the amplitude over the window:
#: ``dA^2 / (12 A^2)``) ...
STEADY_ENERGY_FRACTION = 0.002
#: ... or when constant amplitudes leave at most this many times their residual.
STEADY_RSS_RATIO = 2.0
#: The frequencies' 1-sigma is at least this many cycles over the window: the residual's
#: curvature assumes white noise, and the deck's own buffeting is not (errors of 0.02 cycles
#: seen at 16 s, about 4 of the curvature's 1-sigma).
SPLIT_FREQ_FLOOR_CYCLES = 0.02
#: ... and two tones that both have amplitude trends, closer than this (at 1 cycle the joint
#: fit's 1-sigma is ~2.4 times a lone tone's; at 0.5 cycles, ~13 times, and its amplitude
#: follows the noise).
JOINT_TREND_MIN_CYCLES = 1.0
#: The windows are block-mean decimated to at least this many samples per cycle of the highest
#: frequency searched.
SPLIT_RATE_FACTOR = 6.0
#: ... keeping at least this many samples (10 unknowns per sensor).
SPLIT_MIN_SAMPLES = 48
#: No pair is fitted where one growing tone at the peak leaves less than this fraction of its
#: energy in the band: a lone lock-in leaves ~0.01 %, the issue's pairs 17-120 % (the merged
#: peak lies between the two tones).
SPLIT_QUICK_FRACTION = 0.002
#: Frequency grid of the search, Hz.
SPLIT_GRID_HZ = 0.001


@dataclass(frozen=True)
class SplitPeak:
    """Two tones found in one peak: per tone (lower frequency first) the frequency and its
    1-sigma (Hz), the rms over the sensors of its displacement amplitude at the window's newest
    sample (m, a hint as :func:`~vivride_ros.estimation.nowcast.recent_peaks`' amplitude), and the
    bridge mode index whose match window it lies in; ``rss_ratio``: the single tone's residual
    over the pair's (>= ``SPLIT_RSS_RATIO``)."""

    frequency_hz: tuple[float, float]
    frequency_std_hz: tuple[float, float]
    amplitude_m: tuple[float, float]
    mode_index: tuple[int, int]
    rss_ratio: float
    steady: bool = True  # the amplitudes were fitted constant (else with linear trends)
    #: per tone a bound of the rate of change of its amplitude where ``steady`` (from the
    #: energy the amplitude trends explain beyond constant amplitudes), m/s (rms over the
    #: sensors); NaN when not steady
    rate_m_s: tuple[float, float] = (math.nan, math.nan)


def common_rows(windows: Sequence[RecentWindow]) -> tuple[np.ndarray, float]:
    """The windows of the most common rate (the higher on a tie), cut to the newest samples of
    the shortest of them and stacked: rows (sensors, samples) of acceleration, m/s^2, and the
    rate, Hz. ``windows`` not empty. (While warming up the sensors' windows differ by a sample
    or two: every sensor is used, not only those of one length.)"""
    groups: dict[float, list[RecentWindow]] = {}
    for w in windows:
        groups.setdefault(w.fsd, []).append(w)
    fsd, ws = max(groups.items(), key=lambda kv: (len(kv[1]), kv[0]))
    n = min(len(w.x) for w in ws)
    return np.stack([w.x[len(w.x) - n:] for w in ws]), fsd


def _bases(tau: np.ndarray, freqs_hz: np.ndarray, support_s: float) -> np.ndarray:
    """Regressors ``cos, sin, u cos, u sin`` (``u = tau / T``) per frequency: (F, 4, n)."""
    ph = 2 * np.pi * freqs_hz[:, None] * tau[None, :]
    c, s = np.cos(ph), np.sin(ph)
    u = tau / support_s
    return np.stack([c, s, u * c, u * s], axis=1)


def _pair_rss(x: np.ndarray, b1: np.ndarray, b2: np.ndarray, common: np.ndarray,
              usable: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Residual sum of squares over all rows of ``x`` (S, n) of every pair (tone with trend from
    ``b1`` (F1, 4, n), one from ``b2`` (F2, 4, n), plus ``common`` (2, n)) where ``usable``
    (F1, F2), inf elsewhere; the solutions (F1, F2, 10, S) and the normal equations (``g``
    (F1, F2, 10, 10), ``r`` (F1, F2, 10, S))."""
    f1, f2 = len(b1), len(b2)
    g11 = np.einsum("aik,ajk->aij", b1, b1)
    g22 = np.einsum("aik,ajk->aij", b2, b2)
    g12 = np.einsum("aik,bjk->abij", b1, b2)
    g1c = np.einsum("aik,jk->aij", b1, common)
    g2c = np.einsum("aik,jk->aij", b2, common)
    gcc = common @ common.T
    g = np.zeros((f1, f2, 10, 10))
    g[:, :, :4, :4] = g11[:, None]
    g[:, :, 4:8, 4:8] = g22[None, :]
    g[:, :, :4, 4:8] = g12
    g[:, :, 4:8, :4] = np.swapaxes(g12, -1, -2)
    g[:, :, :4, 8:] = g1c[:, None]
    g[:, :, 8:, :4] = np.swapaxes(g1c, -1, -2)[:, None]
    g[:, :, 4:8, 8:] = g2c[None, :]
    g[:, :, 8:, 4:8] = np.swapaxes(g2c, -1, -2)[None, :]
    g[:, :, 8:, 8:] = gcc
    r = np.zeros((f1, f2, 10, x.shape[0]))
    r[:, :, :4] = (b1 @ x.T)[:, None]
    r[:, :, 4:8] = (b2 @ x.T)[None, :]
    r[:, :, 8:] = common @ x.T
    g[~usable] = np.eye(10)  # (collinear pairs: not solved, their residual set to inf)
    try:
        sol = np.linalg.solve(g, r)
    except np.linalg.LinAlgError:
        sol = np.stack([[np.linalg.lstsq(g[a, b], r[a, b], rcond=None)[0] for b in range(f2)]
                        for a in range(f1)])
    rss = float(np.sum(x * x)) - np.einsum("abij,abij->ab", r, sol)
    return np.where(usable, rss, np.inf), sol, g, r


def _steady_rss(x: np.ndarray, g: np.ndarray, r: np.ndarray, usable: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The residuals and solutions (F1, F2, 6, S: cos, sin of each tone, ``common``) of
    :func:`_pair_rss`'s pairs without the amplitude trends (constant amplitudes), from its
    normal equations."""
    idx = np.array([0, 1, 4, 5, 8, 9])
    g0 = g[:, :, idx][:, :, :, idx]
    r0 = r[:, :, idx]
    try:
        sol = np.linalg.solve(g0, r0)
    except np.linalg.LinAlgError:
        sol = np.stack([[np.linalg.lstsq(g0[a, b], r0[a, b], rcond=None)[0]
                         for b in range(g0.shape[1])] for a in range(g0.shape[0])])
    rss = float(np.sum(x * x)) - np.einsum("abij,abij->ab", r0, sol)
    return np.where(usable, rss, np.inf), sol


def _pair_surfaces(x: np.ndarray, tau: np.ndarray, t_s: float, common: np.ndarray,
                   ga: np.ndarray, gb: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Residuals and solutions of every pair of ``ga`` x ``gb`` (Hz) with amplitude trends and
    with constant amplitudes: ``(rss1, sol1, rss0, sol0)`` (see :func:`_pair_rss`)."""
    usable = (gb[None, :] - ga[:, None]) * t_s >= JOINT_MIN_CYCLES
    rss1, sol1, g, r = _pair_rss(x, _bases(tau, ga, t_s), _bases(tau, gb, t_s), common, usable)
    rss0, sol0 = _steady_rss(x, g, r, usable)
    return rss1, sol1, rss0, sol0


def _single_rss(x: np.ndarray, b: np.ndarray, common: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Residual sum of squares of one tone with trend (each of ``b`` (F, 4, n)) plus
    ``common``: (F,), and the solutions (F, 6, S)."""
    d = np.concatenate([b, np.broadcast_to(common, (len(b), *common.shape))], axis=1)
    g = np.einsum("aik,ajk->aij", d, d)
    r = d @ x.T
    try:
        sol = np.linalg.solve(g, r)
    except np.linalg.LinAlgError:
        sol = np.stack([np.linalg.lstsq(ga, ra, rcond=None)[0] for ga, ra in zip(g, r)])
    return float(np.sum(x * x)) - np.einsum("aij,aij->a", r, sol), sol


def _one_tone(x: np.ndarray, tau: np.ndarray, t_s: float, common: np.ndarray, lo_hz: float,
              hi_hz: float, step: int) -> float:
    """The null: the residual of one tone with a trend anywhere in ``[lo_hz, hi_hz]`` (coarse
    grid of ``step`` grid steps, then every grid frequency within a step of its minimum)."""
    grid = np.arange(math.floor(lo_hz / SPLIT_GRID_HZ), math.ceil(hi_hz / SPLIT_GRID_HZ) + 1)
    rss, _ = _single_rss(x, _bases(tau, grid[::step] * SPLIT_GRID_HZ, t_s), common)
    c0 = int(np.argmin(rss)) * step
    fine = grid[max(c0 - step, 0):c0 + step + 1] * SPLIT_GRID_HZ
    rss, _ = _single_rss(x, _bases(tau, fine, t_s), common)
    return float(np.min(rss))


def _left_in_band(x: np.ndarray, tau: np.ndarray, t_s: float, common: np.ndarray,
                  peak_hz: float, lo_hz: float, hi_hz: float) -> float:
    """The fraction of a tone's energy that one tone with a trend at ``peak_hz`` leaves in the
    band ``[lo_hz, hi_hz]`` (plus 1/T either side; the residual's periodogram): a lone lock-in
    at its Hann peak leaves the noise (~0.01 %), a close pair its second tone."""
    b = _bases(tau, np.array([peak_hz]), t_s)
    _, sol = _single_rss(x, b, common)
    tone = sol[0, :4].T @ b[0]  # (S, n): the fitted tone with its trend
    resid = x - tone - sol[0, 4:].T @ common
    n = x.shape[1]
    f = np.fft.rfftfreq(n, tau[1] - tau[0])
    band = (f >= lo_hz - 1.0 / t_s) & (f <= hi_hz + 1.0 / t_s)
    spec = np.fft.rfft(resid, axis=1)[:, band]
    left = 2.0 * float(np.sum(spec.real**2 + spec.imag**2)) / n  # (Parseval, one-sided)
    return left / max(float(np.sum(tone * tone)), 1e-300)


def _steady(rss_steady: float, rss_trend: float, energy: float) -> bool:
    """Do constant amplitudes explain the window (residual ``rss_steady``) about as well as
    amplitude trends (``rss_trend``; ``energy``: the data's)? The trends may explain at most
    ``STEADY_ENERGY_FRACTION`` of the energy the tones explain (a change of about 15 % of the
    amplitude over the window), or the residual may at most double (the rest of the deck's
    motion dominates it)."""
    extra = rss_steady - rss_trend
    return (extra <= STEADY_ENERGY_FRACTION * max(energy - rss_trend, 0.0)
            or rss_steady <= STEADY_RSS_RATIO * rss_trend)


def _parabola(ym: float, y0: float, yp: float) -> float:
    """Offset (in grid steps, within +-0.5) of the minimum of the parabola through three
    points."""
    den = ym - 2 * y0 + yp
    return float(np.clip(0.5 * (ym - yp) / den, -0.5, 0.5)) if den > 0 else 0.0


def split_peak(x: np.ndarray, fsd_hz: float, peak_hz: float, modes_hz: Sequence[float],
               rel_tol: float) -> SplitPeak | None:
    """Two bridge modes inside the peak at ``peak_hz`` of the windows ``x`` (S sensors x n
    samples of vertical acceleration, m/s^2, at ``fsd_hz``, newest sample last), or None.

    ``modes_hz``: the bridge modes' frequencies (Hz); ``rel_tol``: their match tolerance
    (relative, as :func:`~vivride_ros.estimation.modeshape.match_mode`). Candidates: adjacent
    modes both within ``SPLIT_REACH_BINS / T`` of the peak, ``JOINT_MIN_CYCLES`` apart over the
    window, the peak between them (within a bin). The best pair of the candidates that passes
    the tests of the module docstring is returned.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] < 16 or not (fsd_hz > 0 and math.isfinite(peak_hz)):
        return None
    n = x.shape[1]
    t_s = n / fsd_hz
    reach = SPLIT_REACH_BINS / t_s
    order = sorted(range(len(modes_hz)), key=lambda i: modes_hz[i])
    pairs = [(a, b) for a, b in zip(order, order[1:])
             if abs(modes_hz[a] - peak_hz) <= reach and abs(modes_hz[b] - peak_hz) <= reach
             and (modes_hz[b] - modes_hz[a]) * t_s >= JOINT_MIN_CYCLES
             and modes_hz[a] - 1.0 / t_s <= peak_hz <= modes_hz[b] + 1.0 / t_s]
    if not pairs or not np.all(np.isfinite(x)):
        return None
    # block means down to SPLIT_RATE_FACTOR samples per cycle of the highest frequency searched
    # (the estimator's 20-25 Hz oversample the modes 40-fold: the fit's cost is linear in n)
    f_top = max(modes_hz[b] for _, b in pairs) * (1 + rel_tol)
    factor = max(1, min(int(fsd_hz / (SPLIT_RATE_FACTOR * f_top)), n // SPLIT_MIN_SAMPLES))
    if factor > 1:
        m = (n // factor) * factor
        x = x[:, n - m:].reshape(x.shape[0], m // factor, factor).mean(axis=2)
        n = m // factor
    fs = fsd_hz / factor
    tau = (np.arange(n) - (n - 1)) / fs
    common = np.stack([np.ones(n), tau / t_s])
    # coarse grids first (the residual's basin is ~0.1 / T wide at least)
    step = int(min(max(round(0.1 / (t_s * SPLIT_GRID_HZ)), 1), 8))
    # where one growing tone at the peak leaves too little in the band for a second tone, no
    # pair is fitted (a lone lock-in costs only this); else the null, one growing tone
    # anywhere the pairs could be
    lo = min(min(modes_hz[a] * (1 - rel_tol) for a, _ in pairs), peak_hz - reach)
    hi = max(max(modes_hz[b] * (1 + rel_tol) for _, b in pairs), peak_hz + reach)
    if _left_in_band(x, tau, t_s, common, peak_hz, lo, hi) < SPLIT_QUICK_FRACTION:
        return None
    single = _one_tone(x, tau, t_s, common, lo, hi, step)
    best: SplitPeak | None = None
    for a, b in pairs:
        fa, fb = modes_hz[a], modes_hz[b]
        ga = np.arange(math.ceil(fa * (1 - rel_tol) / SPLIT_GRID_HZ),
                       math.floor(fa * (1 + rel_tol) / SPLIT_GRID_HZ) + 1) * SPLIT_GRID_HZ
        gb = np.arange(math.ceil(fb * (1 - rel_tol) / SPLIT_GRID_HZ),
                       math.floor(fb * (1 + rel_tol) / SPLIT_GRID_HZ) + 1) * SPLIT_GRID_HZ
        if len(ga) < 3 or len(gb) < 3:
            continue
        # then every grid frequency within a coarse step of its minimum
        ia, ib = np.arange(0, len(ga), step), np.arange(0, len(gb), step)
        rss1, _, rss0, _ = _pair_surfaces(x, tau, t_s, common, ga[ia], gb[ib])
        energy = float(np.sum(x * x))

        def refined(coarse: np.ndarray) -> tuple[int, int, tuple[np.ndarray, ...]]:
            """The surfaces over the grid frequencies within a coarse step of ``coarse``'s
            minimum: (first index into ga, into gb, (rss1, sol1, rss0, sol0))."""
            ci, cj = np.unravel_index(int(np.argmin(coarse)), coarse.shape)
            lo_a, lo_b = max(int(ia[ci]) - step, 0), max(int(ib[cj]) - step, 0)
            return lo_a, lo_b, _pair_surfaces(x, tau, t_s, common,
                                              ga[lo_a:int(ia[ci]) + step + 1],
                                              gb[lo_b:int(ib[cj]) + step + 1])

        # each model refined around its own coarse minimum (at a high SNR the constant
        # amplitudes' basin is steep: a coarse step off costs it more than the trends' does)
        trend_fit = refined(rss1)
        steady_fit = refined(rss0) if np.argmin(rss0) != np.argmin(rss1) else trend_fit
        best1 = float(np.min(trend_fit[2][0]))
        # constant amplitudes where the trends explain little (fewer parameters: sharper
        # frequencies; a trend absorbs a frequency error), else growing or decaying ones
        steady = _steady(float(np.min(steady_fit[2][2])), best1, energy)
        fa_lo, fb_lo, (rss1, sol1, rss0, sol0) = steady_fit if steady else trend_fit
        rss, sol, k = (rss0, sol0, 2) if steady else (rss1, sol1, 4)
        ga_f, gb_f = ga[fa_lo:fa_lo + rss.shape[0]], gb[fb_lo:fb_lo + rss.shape[1]]
        i, j = np.unravel_index(int(np.argmin(rss)), rss.shape)
        gi, gj = fa_lo + int(i), fb_lo + int(j)  # on the whole grids
        if not (0 < gi < len(ga) - 1 and 0 < gj < len(gb) - 1):
            continue  # on a window's edge: a tone outside that mode's window
        if not (0 < i < len(ga_f) - 1 and 0 < j < len(gb_f) - 1) or not np.all(
                np.isfinite(rss[i - 1:i + 2, j - 1:j + 2])):
            continue  # (no basin within a coarse step: no clear minimum)
        ga, gb = ga_f, gb_f
        ratio = single / max(best1, 1e-300)
        if not ratio >= SPLIT_RSS_RATIO:
            continue
        # amplitudes at the newest sample (u = 0): the constant terms of each tone
        acc = [math.sqrt(float(np.mean(sol[i, j, 0] ** 2 + sol[i, j, 1] ** 2))),
               math.sqrt(float(np.mean(sol[i, j, k] ** 2 + sol[i, j, k + 1] ** 2)))]
        if min(acc) < SPLIT_MIN_SHARE * max(acc):
            continue
        # sub-grid refinement and the curvature of the residual (per Hz^2)
        h = SPLIT_GRID_HZ
        r2 = max(float(rss[i, j]), 1e-300)
        di = _parabola(float(rss[i - 1, j]), r2, float(rss[i + 1, j]))
        dj = _parabola(float(rss[i, j - 1]), r2, float(rss[i, j + 1]))
        f1, f2 = float(ga[i] + di * h), float(gb[j] + dj * h)
        h11 = (rss[i - 1, j] - 2 * rss[i, j] + rss[i + 1, j]) / h**2
        h22 = (rss[i, j - 1] - 2 * rss[i, j] + rss[i, j + 1]) / h**2
        h12 = (rss[i + 1, j + 1] - rss[i + 1, j - 1] - rss[i - 1, j + 1] + rss[i - 1, j - 1]) / (
            4 * h**2)
        s2 = r2 / max(x.size - (2 * k + 2) * x.shape[0], 1)
        det = h11 * h22 - h12 * h12
        floor = max(h / math.sqrt(12.0), SPLIT_FREQ_FLOOR_CYCLES / t_s)
        if h11 > 0 and h22 > 0 and det > 0:
            sd1 = math.sqrt(max(2 * s2 * h22 / det, 0.0))
            sd2 = math.sqrt(max(2 * s2 * h11 / det, 0.0))
        else:
            sd1 = sd2 = math.inf
        w1, w2 = (2 * math.pi * f1) ** 2, (2 * math.pi * f2) ** 2
        k1, k2 = (float(block_mean_gain(f, fsd_hz, factor)) for f in (f1, f2))
        amp = (acc[0] / w1 / k1, acc[1] / w2 / k2)
        # A bound of either tone's change over the window from the energy the trends explain
        # beyond constant amplitudes: a change dA (u from -1 to 0) of a tone, less its mean
        # (in the constant amplitude), is dA (u + 1/2) cos(w tau + phi), of energy n dA^2 / 24
        # per sensor. (The trend coefficients themselves are ill-determined this close: they
        # absorb a common frequency error.)
        extra = max(float(rss0[i, j] - rss1[i, j]), 0.0) if steady else math.nan
        change = math.sqrt(24.0 * extra / x.size)  # rms over the sensors, m/s^2
        rate = (change / w1 / k1 / t_s, change / w2 / k2 / t_s)
        cand = SplitPeak((f1, f2), (max(sd1, floor), max(sd2, floor)), amp, (a, b), ratio,
                         steady, rate)
        if best is None or cand.rss_ratio > best.rss_ratio:
            best = cand
    return best
