"""Single-window VIV estimate of one accelerometer: ``estimate_viv(accel, fs_hz)``.

Pipeline (one array, vertical acceleration, m/s^2):
1. NaN/inf samples replaced by linear interpolation (refused above ``max_bad_fraction``).
2. Block-mean decimation to >= 20 Hz (gain corrected exactly, see
   :func:`~vivride_ros.estimation.spectrum.block_mean_gain`).
3. Linear detrend (offset, drift), robust spike clipping, Hann spectrum.
4. Strongest peak in the analysis band; Hann 3-point interpolation (Grandke 1983), then
   nonlinear least-squares refinement (maximum likelihood; reaches the Cramer-Rao bound).
5. Displacement amplitude ``a / (2 pi f)^2``; spectral dominance; envelope steadiness.
6. Decision: amplitude gate (a harmonic RMS acceleration of ``accel_rms_threshold_ms2`` or a
   displacement of ``amplitude_threshold_m``, whichever is smaller in displacement at the peak
   frequency) AND dominance AND steady envelope AND peak SNR. This is a one-window decision, a
   candidate test: over one window lightly damped buffeting can pass it. The streaming
   :class:`~vivride_ros.estimation.tracker.VivTracker` adds persistence traded against amplitude,
   the evidence over that persistence and hysteresis on top of the same features.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np

from vivride_ros.estimation.evidence import amplitude_gate_m
from vivride_ros.estimation.peaks import peak_exclusions, pick_peaks, spectral_peaks
from vivride_ros.estimation.spectrum import (
    FloatArray,
    Spectrum,
    accel_to_displacement_m,
    block_mean,
    block_mean_gain,
    decimation_factor,
    envelope_cv,
    fit_tone_nls,
    hann_spectrum,
    MAD_NORMAL_SCALE,
    median,
    median_rows,
    noise_floor_power,
)

_T = TypeVar("_T")

#: Default analysis band, Hz: covers the vertical VIV modes of long-span bridges (0.08-0.6 Hz)
#: and stays below traffic-induced vibration (1-5 Hz).
DEFAULT_BAND_HZ = (0.06, 1.0)
#: Default displacement gate, m. VIV of a few millimetres is physically real but irrelevant to
#: traffic; ride-comfort limits start near 0.05-0.1 m at 0.3-0.5 Hz, and the design-code limit
#: h = 0.04/f is 0.08-0.5 m. 0.03 m flags VIV well before it matters for comfort while staying a
#: factor ~20 above the ambient response of the real Bergsoysund record (about 1 mm).
DEFAULT_AMPLITUDE_THRESHOLD_M = 0.03
#: Default acceleration gate, m/s^2: the RMS of the VIV harmonic at the antinode (amplitude /
#: sqrt 2). Published practice counts a 10-minute window as VIV from a vertical acceleration RMS
#: of 3 cm/s^2 (:mod:`~vivride_ros.estimation.baseline`); 2 cm/s^2 declares a lock-in at that
#: level with margin (0.66 cm at 0.33 Hz, 0.26 cm at 0.52 Hz) and is still ~5x the whole
#: 0.06-1 Hz RMS of the real Bergsoysund ambient (<= 0.0042 m/s^2). A candidate is VIV-sized when either gate is reached
#: (:func:`~vivride_ros.estimation.evidence.amplitude_gate_m`); below 0.155 Hz the displacement
#: gate governs.
DEFAULT_ACCEL_RMS_THRESHOLD_MS2 = 0.02
#: Default minimum spectral dominance (narrow-band energy / band energy).
DEFAULT_DOMINANCE_MIN = 0.3
#: Default maximum envelope coefficient of variation (Rayleigh envelope: 0.523).
DEFAULT_ENVELOPE_CV_MAX = 0.3
#: Default minimum peak-to-noise-floor ratio, dB.
DEFAULT_MIN_SNR_DB = 10.0
#: Half-width of the "narrow band" around a peak used for dominance, in bins of a Hann spectrum
#: (the Hann main lobe spans +-2 bins).
DOMINANCE_HALF_BINS = 3
#: Minimum number of cycles of the lowest band frequency the window must hold.
MIN_CYCLES = 4.0
#: Measured std of Hann 3-point interpolation over the Cramer-Rao bound (bench/bench_estimation.py:
#: 2.0-2.6 over SNR 0-40 dB at 0.1 and 0.33 Hz, 120 s windows); scales its reported std.
HANN3_EFFICIENCY = 2.2


@dataclass(frozen=True)
class VivEstimate:
    """Result of :func:`estimate_viv`.

    Attributes:
        frequency_hz / frequency_std_hz: dominant peak frequency and its 1-sigma uncertainty
            (Cramer-Rao form with the measured SNR), Hz.
        amplitude_m / amplitude_std_m: displacement amplitude (zero to peak) and 1-sigma, m.
        accel_amplitude_ms2: acceleration amplitude of the harmonic, m/s^2.
        accel_rms_ms2: rms acceleration in the analysis band, m/s^2.
        dominance: energy within +-3 bins of the peak / energy in the band (0..1).
        envelope_cv: detrended envelope coefficient of variation (small for a steady VIV).
        snr_db: peak power over the noise floor per bin, dB.
        is_viv: all criteria met; ``reason`` says which failed (empty when is_viv).
        window_s / fs_hz: analysed duration, s, and the rate it was analysed at, Hz.
    """

    frequency_hz: float
    frequency_std_hz: float
    amplitude_m: float
    amplitude_std_m: float
    accel_amplitude_ms2: float
    accel_rms_ms2: float
    dominance: float
    envelope_cv: float
    snr_db: float
    is_viv: bool
    reason: str
    window_s: float
    fs_hz: float


def clean_samples(x: FloatArray, max_bad_fraction: float = 0.1) -> tuple[FloatArray, int]:
    """Replace non-finite samples by linear interpolation; return ``(clean, n_bad)``.

    Raises ValueError when more than ``max_bad_fraction`` of the samples are non-finite.
    """
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x)
    nb = int(bad.sum())
    if nb == 0:
        return x, 0
    if nb > max_bad_fraction * len(x):
        raise ValueError(
            f"accel: {nb} of {len(x)} samples are NaN/inf, more than max_bad_fraction="
            f"{max_bad_fraction:g} allows"
        )
    idx = np.arange(len(x))
    out = x.copy()
    out[bad] = np.interp(idx[bad], idx[~bad], x[~bad])
    return out, nb


def clip_spikes(x: FloatArray, k: float = 10.0) -> tuple[FloatArray, int]:
    """Clip samples further than ``k`` robust sigmas (``MAD_NORMAL_SCALE`` x MAD) from the median.

    A sinusoid of amplitude A has MAD = A/sqrt(2), so ``k = 10`` never touches a VIV signal;
    isolated sensor spikes are limited to ``k`` sigma. Returns ``(clipped, n_clipped)``.
    """
    med = median(x)
    return _clip_about(x, med, median(np.abs(x - med)) * MAD_NORMAL_SCALE, k)


def _clip_about(x: FloatArray, med: float, sigma: float, k: float) -> tuple[FloatArray, int]:
    """``x`` clipped to ``med +- k sigma`` and the number clipped (none when ``sigma`` is 0)."""
    if not sigma > 0:
        return x, 0
    lo, hi = med - k * sigma, med + k * sigma
    n = int(np.count_nonzero((x < lo) | (x > hi)))
    return (np.clip(x, lo, hi) if n else x), n


def per_length(xs: Sequence[FloatArray], one: Callable[[FloatArray], _T],
               many: Callable[[FloatArray, list[FloatArray]], list[_T]]) -> list[_T]:
    """``one(x)`` of each array of ``xs`` that is empty or alone of its length, and for the
    arrays of each other length ``many(rows, arrays)`` (stacked as rows, and as given): one
    value per array, in the order of ``xs``."""
    out: list[Any] = [None] * len(xs)
    by_len: dict[int, list[int]] = {}
    for i, x in enumerate(xs):
        by_len.setdefault(len(x), []).append(i)
    for n, idx in by_len.items():
        if n == 0 or len(idx) == 1:
            for i in idx:
                out[i] = one(xs[i])
            continue
        group = [xs[i] for i in idx]
        for i, v in zip(idx, many(np.stack(group), group)):
            out[i] = v
    return out


def clip_spikes_many(xs: Sequence[FloatArray], k: float = 10.0) -> list[tuple[FloatArray, int]]:
    """:func:`clip_spikes` of each array of ``xs``: arrays of one length are stacked and their
    medians taken per row in one call (the same partition and arithmetic: the same results)."""

    def many(rows: FloatArray, group: list[FloatArray]) -> list[tuple[FloatArray, int]]:
        med = median_rows(rows)
        mad = median_rows(np.abs(rows - med[:, None])) * MAD_NORMAL_SCALE
        # _clip_about of every row: the bounds and counts at once (the same bounds, exact counts)
        lo, hi = med - k * mad, med + k * mad
        counts = np.count_nonzero((rows < lo[:, None]) | (rows > hi[:, None]), axis=1).tolist()
        out = []
        for r, x in enumerate(group):
            n_r = counts[r] if mad[r] > 0 else 0
            out.append(((np.clip(x, lo[r], hi[r]) if n_r else x), n_r))
        return out

    return per_length(xs, lambda x: clip_spikes(x, k), many)


def band_bins_n(df_hz: float, n_bins: int, band_hz: tuple[float, float]) -> tuple[int, int]:
    """Bin range ``[lo, hi)`` of ``band_hz`` for bin spacing ``df_hz`` and ``n_bins`` bins,
    leaving 2 bins at each end for interpolation."""
    lo = max(2, int(math.ceil(band_hz[0] / df_hz)))
    hi = min(n_bins - 2, int(math.floor(band_hz[1] / df_hz)) + 1)
    return lo, hi


def band_bins(spec: Spectrum, band_hz: tuple[float, float]) -> tuple[int, int]:
    """Bin range ``[lo, hi)`` of ``band_hz`` in ``spec`` (see :func:`band_bins_n`)."""
    return band_bins_n(spec.df_hz, len(spec.value), band_hz)


def find_peaks(power: FloatArray, lo: int, hi: int, max_peaks: int, min_ratio: float) -> list[int]:
    """:func:`~vivride_ros.estimation.peaks.pick_peaks` as a list of bins (local maxima of
    ``power`` in ``[lo, hi)``, strongest first, above ``min_ratio`` x floor, none within 2 bins
    of a stronger one)."""
    return pick_peaks(power, lo, hi, max_peaks, min_ratio).tolist()


def frequency_std_hz(snr_power: float, window_s: float, efficiency: float = 1.0) -> float:
    """1-sigma frequency uncertainty from the peak-to-floor power ratio of a Hann spectrum, Hz.

    For the amplitude-scaled Hann spectrum the noise power per bin is ``6 sigma^2 / N``, so
    ``rho N = 3 A^2 / floor = 3 snr_power`` and the Cramer-Rao form gives
    ``std f = (sqrt(3)/pi) / (T sqrt(3 snr_power))``, times ``efficiency`` (>= 1) for the estimator.
    """
    if not snr_power > 0:
        return float("inf")
    return efficiency * (math.sqrt(3.0) / math.pi) / (window_s * math.sqrt(3.0 * snr_power))


def estimate_viv(
    accel: FloatArray,
    fs_hz: float,
    *,
    window_s: float | None = None,
    band_hz: tuple[float, float] = DEFAULT_BAND_HZ,
    amplitude_threshold_m: float = DEFAULT_AMPLITUDE_THRESHOLD_M,
    accel_rms_threshold_ms2: float = DEFAULT_ACCEL_RMS_THRESHOLD_MS2,
    dominance_min: float = DEFAULT_DOMINANCE_MIN,
    envelope_cv_max: float = DEFAULT_ENVELOPE_CV_MAX,
    min_snr_db: float = DEFAULT_MIN_SNR_DB,
    method: str = "nls",
    max_bad_fraction: float = 0.1,
) -> VivEstimate:
    """Estimate the dominant vertical vibration of one accelerometer and decide VIV.

    Args:
        accel: vertical acceleration, m/s^2 (1-D; a constant offset such as gravity is allowed).
        fs_hz: sampling rate, Hz (> 0).
        window_s: analyse only the last ``window_s`` seconds (default: the whole array).
        band_hz: analysis band ``(lo, hi)``, Hz.
        amplitude_threshold_m: displacement gate, m.
        accel_rms_threshold_ms2: acceleration gate, m/s^2 (RMS of the harmonic, amplitude /
            sqrt 2); the peak is VIV-sized when it reaches either gate (pass ``math.inf`` for the
            displacement gate alone).
        dominance_min / envelope_cv_max / min_snr_db: the other VIV criteria.
        method: ``"nls"`` (Hann interpolation refined by nonlinear least squares, default) or
            ``"hann3"`` (Hann 3-point interpolation only, cheaper).
        max_bad_fraction: largest tolerated fraction of NaN/inf samples (interpolated over).

    Raises:
        ValueError: wrong rank, non-positive rate, too short an array, bad band or method.
    """
    x = np.asarray(accel, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"accel must be 1-D, got shape {x.shape}")
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be finite and > 0, got {fs_hz!r}")
    lo_hz, hi_hz = float(band_hz[0]), float(band_hz[1])
    if not (0 < lo_hz < hi_hz):
        raise ValueError(f"band_hz must satisfy 0 < lo < hi, got {band_hz!r}")
    if method not in ("nls", "hann3"):
        raise ValueError(f"method must be 'nls' or 'hann3', got {method!r}")
    if window_s is not None:
        if not window_s > 0:
            raise ValueError(f"window_s must be > 0, got {window_s!r}")
        x = x[-int(round(window_s * fs_hz)) :]
    duration_s = len(x) / fs_hz
    if duration_s * lo_hz < MIN_CYCLES:
        raise ValueError(
            f"accel: {duration_s:g} s holds fewer than {MIN_CYCLES:g} cycles of band_hz[0]="
            f"{lo_hz:g} Hz; need >= {MIN_CYCLES / lo_hz:g} s"
        )
    x, _ = clean_samples(x, max_bad_fraction)
    m = decimation_factor(fs_hz)
    xd = block_mean(x, m)
    fsd = fs_hz / m
    if hi_hz >= 0.5 * fsd:
        raise ValueError(f"band_hz[1]={hi_hz:g} Hz must be below the Nyquist rate {0.5 * fsd:g} Hz")
    xd, _ = clip_spikes(xd)
    return _estimate_from_window(
        xd, fsd, fs_hz, m, (lo_hz, hi_hz), amplitude_threshold_m, accel_rms_threshold_ms2,
        dominance_min, envelope_cv_max, min_snr_db, method,
    )


def _estimate_from_window(
    xd: FloatArray,
    fsd: float,
    fs_hz: float,
    m: int,
    band_hz: tuple[float, float],
    amplitude_threshold_m: float,
    accel_rms_threshold_ms2: float,
    dominance_min: float,
    envelope_cv_max: float,
    min_snr_db: float,
    method: str,
) -> VivEstimate:
    n = len(xd)
    window_s = n / fsd
    spec = hann_spectrum(xd, fsd)
    power = spec.power
    lo, hi = band_bins(spec, band_hz)
    band_power = float(power[lo:hi].sum())
    # Hann: sum of |S_k|^2 over bins = (3/2) * mean-square of the (detrended) signal * 2 ...
    # amplitude-scaled: a tone of amplitude A gives sum |S|^2 = 1.5 A^2 (over its lobe), while
    # its mean square is A^2 / 2; hence rms = sqrt(sum / 3).
    accel_rms = math.sqrt(band_power / 3.0)
    peaks = spectral_peaks(power, spec.df_hz, lo, hi, 1, 1.0)
    nan = float("nan")
    if not peaks.bins.size:
        return VivEstimate(nan, nan, 0.0, nan, 0.0, accel_rms, 0.0, nan, -math.inf, False,
                           "no spectral peak in band", window_s, fsd)
    k = int(peaks.bins[0])
    f_hat, amp = float(peaks.frequency_hz[0]), float(peaks.amplitude[0])
    if method == "nls":
        fit = fit_tone_nls(xd, fsd, f_hat)
        if fit.converged and abs(fit.frequency_hz - f_hat) < spec.df_hz:
            f_hat, amp = float(fit.frequency_hz), fit.amplitude
    efficiency = 1.0 if method == "nls" else HANN3_EFFICIENCY
    amp /= float(block_mean_gain(f_hat, fs_hz, m))
    floor = noise_floor_power(power, lo, hi, peak_exclusions([k]))
    snr = float(power[k]) / floor if floor > 0 else math.inf
    snr_db = 10.0 * math.log10(snr) if snr > 0 else -math.inf
    f_std = frequency_std_hz(snr, window_s, efficiency)
    a_m = accel_to_displacement_m(amp, f_hat)
    # amplitude std: noise in one bin has E|S|^2 = floor; its in-phase part has variance floor/2
    a_std_m = accel_to_displacement_m(math.sqrt(floor / 2.0), f_hat)
    dom = float(power[max(k - DOMINANCE_HALF_BINS, 0) : k + DOMINANCE_HALF_BINS + 1].sum())
    dominance = dom / band_power if band_power > 0 else 0.0
    cv = envelope_cv(xd, fsd, f_hat, max(2.5 * spec.df_hz, 0.01))
    reasons = []
    gate_m = amplitude_gate_m(f_hat, accel_rms_threshold_ms2, amplitude_threshold_m)
    if a_m < gate_m:
        reasons.append(f"amplitude {a_m:.4g} m < gate {gate_m:.4g} m (harmonic RMS "
                       f"{amp / math.sqrt(2.0):.4g} m/s^2 < {accel_rms_threshold_ms2:g} m/s^2 and "
                       f"< {amplitude_threshold_m:g} m)")
    if dominance < dominance_min:
        reasons.append(f"dominance {dominance:.3g} < {dominance_min:g}")
    if not cv <= envelope_cv_max:
        reasons.append(f"envelope CV {cv:.3g} > {envelope_cv_max:g}")
    if snr_db < min_snr_db:
        reasons.append(f"SNR {snr_db:.3g} dB < {min_snr_db:g} dB")
    return VivEstimate(
        frequency_hz=float(f_hat),
        frequency_std_hz=float(f_std),
        amplitude_m=float(a_m),
        amplitude_std_m=float(a_std_m),
        accel_amplitude_ms2=float(amp),
        accel_rms_ms2=accel_rms,
        dominance=float(dominance),
        envelope_cv=float(cv),
        snr_db=float(snr_db),
        is_viv=not reasons,
        reason="; ".join(reasons),
        window_s=window_s,
        fs_hz=fsd,
    )
