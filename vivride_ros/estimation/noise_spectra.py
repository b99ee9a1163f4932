"""The safety path's noise spectra and the variance of its estimators in them, batched.

Each sensor's noise spectrum is its long window's amplitude-scaled Hann periodogram (clipped at
10 robust sigmas), two-sided PSD on the window's rfft grid, with the bins within
``DOMINANCE_HALF_BINS`` of every component interpolated from the bins just outside (their
excess kept apart: it is noise for the fits that do not hold that component). The variance of a
linear estimator ``row @ x`` is ``int S(f) |H(f)|^2 df`` (:func:`estimator_variance`).

The sensors that share a window length and rate (all of them on a uniform layout) share every
step but the data: one stacked rfft (:func:`noise_rows`), one exclusion plan
(:func:`exclude_rows`: the masks and interpolation weights depend on the grid alone), one matrix
product per design (:func:`estimator_variance_rows`). Each function keeps the per-sensor
formula's operations (``np.interp``'s slope form, the periodogram's ``|.|^2``), so the results
equal the per-sensor ones to rounding (tests/estimation/test_nowcast_batched.py holds the
per-sensor formulas as oracles).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from vivride_ros.estimation.detector import DOMINANCE_HALF_BINS
from vivride_ros.estimation.spectrum import MAD_NORMAL_SCALE, hann_periodic, median_rows

#: Robust sigmas (MAD) beyond the median at which a window is clipped before its periodogram.
CLIP_SIGMAS = 10.0
#: The Hann periodogram of white noise of variance ``s^2`` reads ``6 s^2 / n`` per bin
#: (amplitude-scaled: ``(2 / sum w)^2 sum w^2 s^2 = 4 (3n/8) / (n/2)^2 s^2``).
HANN_WHITE_BIN = 6.0


def peak_masks(n_bins: int, df_hz: float, peaks_hz: Mapping[int, float]
               ) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """The bins of each peak (component key -> frequency, Hz) within ``DOMINANCE_HALF_BINS`` on
    a grid of ``n_bins`` bins ``df_hz`` apart, and their union."""
    k = np.arange(n_bins)
    sel = {key: np.abs(k - f / df_hz) <= DOMINANCE_HALF_BINS for key, f in peaks_hz.items()}
    bad = np.zeros(n_bins, dtype=bool)
    for m in sel.values():
        bad |= m
    return sel, bad


def interp_rows(raw: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """``np.interp(k[bad], k[~bad], row[~bad])`` of every row of ``raw`` (S, K), k the bin
    index: the same slope form ``(y1 - y0) / (x1 - x0) (x - x0) + y0``, the ends held, so equal
    bit for bit where the rows are finite (a row with a non-finite bin takes ``np.interp``)."""
    k = np.arange(raw.shape[1])
    xp, xb = k[~bad], k[bad]
    j = np.clip(np.searchsorted(xp, xb) - 1, 0, max(len(xp) - 2, 0))
    x0, x1 = xp[j].astype(float), xp[np.minimum(j + 1, len(xp) - 1)].astype(float)
    y0, y1 = raw[:, xp[j]], raw[:, xp[np.minimum(j + 1, len(xp) - 1)]]
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (y1 - y0) / (x1 - x0) * (xb - x0) + y0
    out = np.where(xb < xp[0], raw[:, [xp[0]]], out)
    out = np.where(xb > xp[-1], raw[:, [xp[-1]]], out)
    bad_rows = ~np.isfinite(raw).all(axis=1)
    for r in np.flatnonzero(bad_rows):
        out[r] = np.interp(xb, xp, raw[r, ~bad])
    return out


def exclude_rows(raw: np.ndarray, n: int, fsd: float, peaks_hz: Mapping[int, float]
                 ) -> tuple[np.ndarray, dict[int, tuple[np.ndarray, np.ndarray]]]:
    """The rows of ``raw`` (S, K: spectra of ``n``-sample windows at ``fsd``) with the peaks at
    ``peaks_hz`` (component key -> Hz) interpolated from the bins just outside, all at once
    (where peaks overlap each holds the same excess), and per key ``(bins, excess (S, bins))``,
    the excess ``max(raw - psd, 0)`` (keys with no bin on the grid left out)."""
    sel, bad = peak_masks(raw.shape[1], fsd / n, peaks_hz)
    psd = raw.copy()
    if not bad.any() or bad.all():
        return psd, {}
    psd[:, bad] = interp_rows(raw, bad)
    peaks = {}
    for key, m in sel.items():
        idx = np.flatnonzero(m)
        if idx.size:
            peaks[key] = (idx, np.maximum(raw[:, idx] - psd[:, idx], 0.0))
    return psd, peaks


@dataclass
class SensorNoise:
    """One sensor's noise spectrum from the long window (refreshed every ``NOISE_EVERY`` updates).

    ``psd``: two-sided PSD on the window's rfft grid with every component's peak bins replaced
    by the level around them; ``peaks``: per component key, (bins, excess PSD) of its peak, which
    counts as noise for the fits that do not hold that component.
    """

    psd: np.ndarray
    n: int
    fsd: float
    clip: tuple[float, float]
    peaks: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    raw: np.ndarray = field(default_factory=lambda: np.zeros(0))  # psd before any exclusion

    def exclude(self, peaks_hz: Mapping[int, float]) -> None:
        """Take out of ``psd`` the peaks at ``peaks_hz`` (component key -> frequency, Hz: every
        peak to be out, those excluded before included), interpolated from the bins just
        outside, keeping each one's excess in ``peaks``. ``psd`` is rebuilt from ``raw`` over
        all of them at once, so where peaks overlap each holds the same excess (an incremental
        exclusion put a moved peak back into bins another one had re-interpolated since, leaving
        a VIV peak in the noise: a 1-sigma 8x too large)."""
        psd, peaks = exclude_rows(self.raw[None, :], self.n, self.fsd, peaks_hz)
        self.psd = psd[0]
        self.peaks = {key: (idx, ex[0]) for key, (idx, ex) in peaks.items()}


@dataclass
class NoiseGroup:
    """The noise spectra of the sensors whose windows share ``n`` samples at ``fsd``: ``raw``
    (S, K) stacked in ``sids`` order, and each peak's ``(bins, excess (S, bins))``."""

    n: int
    fsd: float
    sids: tuple[str, ...]
    raw: np.ndarray
    peaks: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    def sensors(self, clips: Sequence[tuple[float, float]], psd: np.ndarray
                ) -> dict[str, SensorNoise]:
        """The group's rows as per-sensor :class:`SensorNoise` (views of the stacked arrays)."""
        return {sid: SensorNoise(psd[r], self.n, self.fsd, clips[r],
                                 {key: (idx, ex[r]) for key, (idx, ex) in self.peaks.items()},
                                 raw=self.raw[r])
                for r, sid in enumerate(self.sids)}


def clip_levels_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``x`` (S, n) the clip levels ``median -+ CLIP_SIGMAS MAD``-sigma (MAD scaled
    to a normal's sigma); unbounded where the MAD is 0 (or NaN)."""
    med = median_rows(x)
    mad = median_rows(np.abs(x - med[:, None])) * MAD_NORMAL_SCALE
    ok = mad > 0
    lo = np.where(ok, med - CLIP_SIGMAS * mad, -math.inf)
    hi = np.where(ok, med + CLIP_SIGMAS * mad, math.inf)
    return lo, hi


def noise_rows(x: np.ndarray, fsd: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Two-sided PSD of each row of ``x`` (S, n) at ``fsd``, clipped to ``[lo, hi]`` per row:
    the amplitude-scaled Hann periodogram times ``n / (6 fsd)`` (``HANN_WHITE_BIN``)."""
    n = x.shape[1]
    x = np.clip(x, lo[:, None], hi[:, None])
    # detrended and windowed as :func:`~vivride_ros.estimation.spectrum.windowed_rows` does one
    # row: the slopes as one dot product per row (a matrix product sums in another order)
    t = np.arange(n, dtype=float) - 0.5 * (n - 1)
    slope = np.array([np.dot(r, t) for r in x]) / float(np.dot(t, t))
    w = hann_periodic(n)
    rows = (x - x.mean(axis=1, keepdims=True) - slope[:, None] * t) * w
    return np.abs(np.fft.rfft(rows, axis=1) * (2.0 / float(w.sum()))) ** 2 * (
        n / (HANN_WHITE_BIN * fsd))


def sensors_noise(windows: Sequence[tuple[str, np.ndarray, float]],
                  peaks_hz: Mapping[int, float]) -> tuple[dict[str, SensorNoise], list[NoiseGroup]]:
    """Noise spectra of the windows ``(sensor id, samples, rate)``, with the peaks at
    ``peaks_hz`` (component key -> Hz) taken out: per sensor (in ``windows``' order) and per
    group of one window length and rate (:class:`NoiseGroup`)."""
    by_shape: dict[tuple[int, float], list[int]] = {}
    for r, (_, x, fsd) in enumerate(windows):
        by_shape.setdefault((len(x), fsd), []).append(r)
    per: dict[int, SensorNoise] = {}
    groups = []
    for (n, fsd), rs in by_shape.items():
        x = np.stack([windows[r][1] for r in rs])
        lo, hi = clip_levels_rows(x)
        raw = noise_rows(x, fsd, lo, hi)
        psd, peaks = exclude_rows(raw, n, fsd, peaks_hz)
        g = NoiseGroup(n, fsd, tuple(windows[r][0] for r in rs), raw, peaks)
        groups.append(g)
        for r, sn in zip(rs, g.sensors(list(zip(lo.tolist(), hi.tolist())), psd).values()):
            per[r] = sn
    return {windows[r][0]: per[r] for r in range(len(windows))}, groups


def reexclude(groups: Sequence[NoiseGroup], noise: Mapping[str, SensorNoise],
              peaks_hz: Mapping[int, float]) -> None:
    """Take the peaks at ``peaks_hz`` out of every group's spectra afresh (the raw spectra
    unchanged), updating the groups and their sensors' :class:`SensorNoise` in place."""
    for g in groups:
        psd, g.peaks = exclude_rows(g.raw, g.n, g.fsd, peaks_hz)
        for r, sid in enumerate(g.sids):
            sn = noise[sid]
            sn.psd = psd[r]
            sn.peaks = {key: (idx, ex[r]) for key, (idx, ex) in g.peaks.items()}


def estimator_variance(h2: np.ndarray, noise: SensorNoise, handled: Collection[int],
                       total: np.ndarray | None = None) -> np.ndarray:
    """Variance of each estimator with response power ``h2`` for a sensor's noise.

    ``var = int S(f) |H(f)|^2 df = 2 sum_k S(f_k) |H(f_k)|^2 df`` over the one-sided grid (real
    rows), ``S`` the sensor's whole spectrum with the peak bins of the components in
    ``handled`` (fitted by this estimator, or the same motion) at the background level around
    them (each bin once, where peaks overlap): leakage through the estimator's sidelobes
    (its newest end is abrupt) is included, and so are the other components' peaks.
    ``total``: ``h2 @ noise.raw``, if already known.
    """
    df = noise.fsd / noise.n
    var = (h2 @ noise.raw) if total is None else total  # (not changed in place)
    # the handled peaks' bins, each once: neighbouring components' peaks overlap (the same
    # motion seen by a tracked mode and a short-window peak), and subtracting a shared bin's
    # excess twice drove the variance to zero, i.e. an infinite weight for that sensor
    # (per bin the largest excess any of them holds: all the same where they overlap)
    peaks = [noise.peaks[key] for key in handled if key in noise.peaks]
    if len(peaks) == 1:  # one peak: its bins are distinct and ascending, its excess >= 0
        idx, ex = peaks[0]
        nz = ex != 0
        var = var - h2[:, idx[nz]] @ ex[nz]
    elif peaks:
        excess = np.zeros(h2.shape[1])
        for idx, ex in peaks:
            np.maximum.at(excess, idx, ex)
        u = np.flatnonzero(excess)
        var = var - h2[:, u] @ excess[u]
    return 2.0 * np.maximum(var, 0.0) * df


def total_variance_rows(h2: np.ndarray, group: NoiseGroup) -> np.ndarray:
    """``h2 @ raw`` for every sensor of ``group``: (rows of ``h2``, S), one matrix-vector
    product per sensor (a matrix product sums in another order, and the handled peaks'
    subtraction cancels most of this sum: a difference of 2e-15 in it became 2e-9 in a growth
    rate's 1-sigma)."""
    return np.stack([h2 @ r for r in group.raw], axis=1)


def estimator_variance_rows(h2: np.ndarray, group: NoiseGroup, handled: Collection[int],
                            total: np.ndarray | None = None) -> np.ndarray:
    """:func:`estimator_variance` for every sensor of ``group`` at once: (rows of ``h2``, S).
    ``total``: :func:`total_variance_rows`, if already known. The handled peaks' excess, per
    bin the largest any of them holds (each bin once), is found for all sensors at once; each
    sensor's is subtracted over its nonzero bins in ascending order, as the per-sensor formula
    does (the same sums, bit for bit)."""
    df = group.fsd / group.n
    var = total_variance_rows(h2, group) if total is None else total
    peaks = [group.peaks[key] for key in handled if key in group.peaks]
    if peaks:
        if len(peaks) == 1:
            u, excess = peaks[0]
        else:
            u = np.unique(np.concatenate([idx for idx, _ in peaks]))
            excess = np.zeros((len(group.sids), len(u)))
            for idx, ex in peaks:
                at = np.searchsorted(u, idx)
                excess[:, at] = np.maximum(excess[:, at], ex)
        nz = excess != 0
        var = var - np.stack([h2[:, u[m]] @ e[m] for e, m in zip(excess, nz)], axis=1)
    return 2.0 * np.maximum(var, 0.0) * df
