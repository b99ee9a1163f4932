"""Windowed spectra, sub-bin sinusoid estimators and displacement from acceleration.

Conventions: a real sinusoid ``A cos(2 pi f t + phi)`` sampled at ``fs_hz`` over ``N`` samples,
window length ``T = N / fs_hz``. Spectra are *amplitude-scaled*: a tone exactly on bin ``k``
reads ``|S[k]| = A`` (coherent-gain correction ``2 / sum(w)``).

References:
    * Harris, F. J. (1978). On the use of windows for harmonic analysis with the DFT. Proc. IEEE 66.
    * Grandke, T. (1983). Interpolation algorithms for discrete Fourier transforms of weighted
      signals. IEEE Trans. Instrum. Meas. 32(2) -- Hann 3-point interpolation used here.
    * Rife, D. C., Boorstyn, R. R. (1974). Single-tone parameter estimation from discrete-time
      observations. IEEE Trans. Inf. Theory 20 -- Cramer-Rao bound.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Intermediate sampling rate the estimator decimates to (block means), Hz. VIV lives below
#: 1 Hz; 20 Hz keeps traffic vibration (1-5 Hz) below the new Nyquist frequency so it does not
#: alias into the VIV band.
DECIMATED_RATE_HZ = 20.0


def decimation_factor(fs_hz: float, target_hz: float = DECIMATED_RATE_HZ) -> int:
    """Integer block-mean decimation factor ``M >= 1`` so that ``fs_hz / M >= target_hz``."""
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be finite and > 0, got {fs_hz!r}")
    return max(1, int(math.floor(fs_hz / target_hz + 1e-9)))


#: The median absolute deviation of Gaussian noise times this is its standard deviation:
#: ``1 / Phi^-1(3/4) = 1.482602...`` (Rousseeuw & Croux 1993, J. Am. Stat. Assoc. 88, the
#: consistency constant; ``scipy.stats.median_abs_deviation(x, scale="normal")`` divides by
#: ``Phi^-1(3/4) = 0.67449``). Rounded to 1.4826 as the estimator has always used it (scipy's
#: exact constant would move every spike bound by 1.5e-6 relative).
MAD_NORMAL_SCALE = 1.4826


def median(x: FloatArray) -> float:
    """``float(np.median(x))`` of a 1-D float64 array, bit for bit, without its overhead: the
    middle values summed from 0.0 as its mean does, NaN if any is NaN.

    ``np.median`` partitions at the middle one(s) and at the last index (where a NaN sorts);
    that partition at three indices costs ~8x one at the upper middle alone on windows of
    1800 samples (numpy 2), so this partitions once at ``n // 2``: the lower middle of an even
    count is then the largest value before it (the same order statistic, the same value), and a
    NaN (it sorts last) lies at or after it. ``np.median`` also costs ~25 us on a handful of
    values, most of it outside the partition."""
    if x.ndim != 1 or x.dtype != np.float64 or x.size == 0:
        return float(np.median(x))
    n = x.size
    h = n // 2
    part = np.partition(x, h)
    upper = float(part[h:].max())
    if upper != upper:  # a NaN sorts last
        return math.nan
    if n % 2:
        return 0.0 + float(part[h])
    return (0.0 + float(part[:h].max()) + float(part[h])) / 2


def argmax_measured(x: FloatArray) -> int:
    """``np.argmax`` ignoring NaN (a sensor that measured nothing, e.g. a clipped one at a
    harmonic); 0 when every value is NaN."""
    i = int(np.argmax(x))
    if math.isnan(x[i]):  # (np.argmax stops at the first NaN)
        i = int(np.argmax(np.where(np.isnan(x), -np.inf, x)))
    return i


def median_rows(x: FloatArray) -> FloatArray:
    """``np.median(x, axis=1)`` of a 2-D float64 array, bit for bit (one partition per row at
    ``n // 2``, as :func:`median`)."""
    n = x.shape[1] if x.ndim == 2 else 0
    if x.ndim != 2 or x.dtype != np.float64 or n == 0 or x.shape[0] == 0:
        return np.median(x, axis=1)
    h = n // 2
    part = np.partition(x, h, axis=1)
    mid = part[:, h]
    out = (0.0 + part[:, :h].max(axis=1) + mid) / 2 if n % 2 == 0 else 0.0 + mid
    return np.where(np.isnan(part[:, h:].max(axis=1)), np.nan, out)


def block_mean_gain(frequency_hz: float | FloatArray, fs_hz: float, factor: int) -> FloatArray:
    """Amplitude gain of an ``M``-sample block mean at ``frequency_hz`` (boxcar / Dirichlet).

    ``|H(f)| = |sin(pi f M / fs)| / (M |sin(pi f / fs)|)``; equals 1 for ``M = 1``.
    """
    f = np.asarray(frequency_hz, dtype=float)
    if factor == 1:
        return np.ones_like(f)
    x = np.pi * f / fs_hz
    with np.errstate(invalid="ignore", divide="ignore"):
        g = np.abs(np.sin(factor * x) / (factor * np.sin(x)))
    return np.where(np.abs(x) < 1e-12, 1.0, g)


def block_mean(x: FloatArray, factor: int) -> FloatArray:
    """Decimate by non-overlapping means of ``factor`` samples (trailing partial block dropped)."""
    if factor == 1:
        return np.asarray(x, dtype=float)
    n = (len(x) // factor) * factor
    return np.asarray(x[:n], dtype=float).reshape(-1, factor).mean(axis=1)


def detrend_linear(x: FloatArray) -> FloatArray:
    """Remove the least-squares straight line (DC offset and drift) from ``x``."""
    n = len(x)
    if n < 2:
        return x - np.mean(x) if n else x
    t = np.arange(n, dtype=float) - 0.5 * (n - 1)
    slope = float(np.dot(t, x) / np.dot(t, t))
    return x - np.mean(x) - slope * t


@lru_cache(maxsize=16)
def _hann_cached(n: int) -> FloatArray:
    w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
    w.setflags(write=False)
    return w


def hann_periodic(n: int) -> FloatArray:
    """Periodic Hann window ``w_n = 0.5 - 0.5 cos(2 pi n / N)`` (DFT-even, Harris 1978).

    The returned array is cached and read-only.
    """
    return _hann_cached(int(n))


def detrend_rows(x: FloatArray) -> FloatArray:
    """:func:`detrend_linear` applied to each row of a 2-D array."""
    n = x.shape[1]
    t = np.arange(n, dtype=float) - 0.5 * (n - 1)
    slope = (x @ t) / float(np.dot(t, t))
    return x - x.mean(axis=1, keepdims=True) - slope[:, None] * t


def windowed_rows(x: FloatArray) -> tuple[FloatArray, float]:
    """Detrended, Hann-windowed rows and the amplitude scale ``2 / sum(w)``.

    ``np.fft.rfft(rows) * scale`` is the amplitude-scaled spectrum of each row (as
    :func:`hann_spectrum`); ``rows @ exp(-2 pi i f t) * scale`` is the windowed DTFT at ``f``.
    """
    w = hann_periodic(x.shape[1])
    return detrend_rows(x) * w, 2.0 / float(w.sum())


@dataclass(frozen=True)
class Spectrum:
    """Amplitude-scaled Hann spectrum of one window.

    Attributes:
        frequency_hz: bin frequencies, Hz (``k / T``).
        value: complex amplitude spectrum; a tone of amplitude ``A`` on a bin reads ``A``.
        df_hz: bin spacing ``1 / T``, Hz.
        n: samples in the window; ``fs_hz`` their rate.
    """

    frequency_hz: FloatArray
    value: NDArray[np.complex128]
    df_hz: float
    n: int
    fs_hz: float

    @property
    def power(self) -> FloatArray:
        """``|value|^2`` (amplitude^2 per bin)."""
        return self.value.real**2 + self.value.imag**2


def hann_spectrum(x: FloatArray, fs_hz: float) -> Spectrum:
    """Detrend (linear), Hann-window and FFT ``x``; amplitude-scaled by ``2 / sum(w)``."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 8:
        raise ValueError(f"window must hold at least 8 samples, got {n}")
    w = hann_periodic(n)
    value = np.fft.rfft(detrend_linear(x) * w) * (2.0 / w.sum())
    return Spectrum(np.fft.rfftfreq(n, 1.0 / fs_hz), value, fs_hz / n, n, fs_hz)


def hann_kernel(delta: float | FloatArray) -> FloatArray:
    """Normalised magnitude of the Hann window's spectrum ``|W(delta)| / W(0)`` at ``delta`` bins.

    Large-N form (Harris 1978): ``sinc(delta) / (1 - delta^2)``.
    """
    d = np.asarray(delta, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.sinc(d) / (1.0 - d * d)
    return np.where(np.abs(np.abs(d) - 1.0) < 1e-9, 0.5, out)


def hann_interpolate(mag_m1: float, mag_0: float, mag_p1: float) -> tuple[float, float]:
    """Hann 3-point interpolation (Grandke 1983) of a peak at integer bin ``k``.

    Args:
        mag_m1, mag_0, mag_p1: ``|S[k-1]|, |S[k]|, |S[k+1]|`` of an amplitude-scaled Hann spectrum.

    Returns:
        ``(delta, amplitude)``: the tone is at ``k + delta`` bins (``|delta| <= 0.5`` for a true
        peak) with amplitude ``|S[k]| / hann_kernel(delta)``. Exact for one tone in the large-N
        limit: ``|S[k+1]| / |S[k]| = (1 + delta) / (2 - delta)``.
    """
    den = mag_m1 + 2.0 * mag_0 + mag_p1
    if not den > 0:
        return 0.0, 0.0
    delta = 2.0 * (mag_p1 - mag_m1) / den
    delta = min(max(delta, -1.0), 1.0)  # np.clip's value (NaN stays NaN), without its call
    return delta, float(mag_0 / _hann_kernel_at(delta))


_EPS = float(np.finfo(float).eps)


def _hann_kernel_at(d: float) -> float:
    """:func:`hann_kernel` of one value, bit for bit (np.sinc's steps: ``x = pi d``, ``eps``
    for ``x == 0``, numpy's ``sin``), without the array calls around it."""
    if abs(abs(d) - 1.0) < 1e-9:
        return 0.5
    x = math.pi * d
    y = x if x != 0 else _EPS  # (NaN is not 0: it stays)
    return float(np.sin(y)) / y / (1.0 - d * d)


def crb_frequency_std_hz(amplitude: float, noise_std: float, n: int, fs_hz: float) -> float:
    """Cramer-Rao bound on the std of a single tone's frequency in white noise, Hz.

    Rife & Boorstyn (1974): ``var(omega) >= 12 / (rho N (N^2 - 1))`` rad^2/sample^2 with
    ``rho = A^2 / (2 sigma^2)``; hence ``std f ~= (sqrt(3)/pi) / (T sqrt(rho N))`` for large N.
    """
    rho = amplitude**2 / (2.0 * noise_std**2)
    var_w = 12.0 / (rho * n * (n * n - 1.0))
    return math.sqrt(var_w) * fs_hz / (2.0 * math.pi)


def crb_amplitude_std(noise_std: float, n: int) -> float:
    """Cramer-Rao bound on the std of a tone's amplitude in white noise: ``sigma sqrt(2/N)``."""
    return noise_std * math.sqrt(2.0 / n)


@dataclass(frozen=True)
class ToneFit:
    """A least-squares sinusoid fit: ``x(t) ~ a cos(w t) + b sin(w t) + c0 + c1 t``.

    Attributes:
        frequency_hz: fitted frequency, Hz; ``amplitude``: ``sqrt(a^2 + b^2)`` (input units);
        phase_rad: phase of the cosine at the window's first sample; ``residual_std``: rms of
        the residual; ``converged``: Gauss-Newton reached the tolerance.
    """

    frequency_hz: float
    amplitude: float
    phase_rad: float
    residual_std: float
    converged: bool


def fit_tone_nls(
    x: FloatArray, fs_hz: float, frequency_hz: float, *, max_iter: int = 8, tol_bins: float = 1e-6
) -> ToneFit:
    """Refine a tone's frequency by nonlinear least squares (Gauss-Newton on the frequency).

    The model carries an offset and a linear drift. The NLS estimator of a tone in white noise
    is the maximum-likelihood estimator and attains the Cramer-Rao bound above the SNR threshold
    (Rife & Boorstyn 1974), unlike windowed-DFT interpolators that lose to the negative-frequency
    image when the tone is a few bins from DC.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    t = (np.arange(n, dtype=float) - 0.5 * (n - 1)) / fs_hz
    w = 2.0 * np.pi * frequency_hz
    df = fs_hz / n
    converged = False
    ones = np.ones(n)
    coef = np.zeros(4)
    for _ in range(max_iter):
        c, s = np.cos(w * t), np.sin(w * t)
        base = np.column_stack((c, s, ones, t))
        coef, *_ = np.linalg.lstsq(base, x, rcond=None)
        a, b = coef[0], coef[1]
        # derivative of the model with respect to w
        dm = t * (-a * s + b * c)
        resid = x - base @ coef
        jac = np.column_stack((dm, base))
        step, *_ = np.linalg.lstsq(jac, resid, rcond=None)
        dw = float(step[0])
        # keep each step within half a bin (trust region)
        dw = float(np.clip(dw, -np.pi * df, np.pi * df))
        w += dw
        if abs(dw) / (2.0 * np.pi * df) < tol_bins:
            converged = True
            break
    c, s = np.cos(w * t), np.sin(w * t)
    base = np.column_stack((c, s, ones, t))
    coef, *_ = np.linalg.lstsq(base, x, rcond=None)
    a, b = float(coef[0]), float(coef[1])
    resid = x - base @ coef
    # phase at the first sample: a cos(w t) + b sin(w t) = A cos(w t - atan2(b, a))
    phase = -math.atan2(b, a) + w * t[0]
    return ToneFit(
        frequency_hz=w / (2.0 * np.pi),
        amplitude=math.hypot(a, b),
        phase_rad=math.atan2(math.sin(phase), math.cos(phase)),
        residual_std=float(np.sqrt(np.mean(resid**2))),
        converged=converged,
    )


def accel_to_displacement_m(
    accel_amplitude_ms2: float | FloatArray, frequency_hz: float | FloatArray
) -> float | FloatArray:
    """Displacement amplitude of a harmonic from its acceleration amplitude: ``a / (2 pi f)^2``, m."""
    f = np.asarray(frequency_hz, dtype=float)
    if np.any(~(f > 0)):
        raise ValueError(f"frequency_hz must be > 0, got {frequency_hz!r}")
    out = np.asarray(accel_amplitude_ms2, dtype=float) / (2.0 * np.pi * f) ** 2
    return float(out) if out.ndim == 0 else out


def noise_floor_power(power: FloatArray, lo: int, hi: int, exclude: list[tuple[int, int]]) -> float:
    """Mean noise power per bin in ``[lo, hi)`` from the median, excluding peak regions.

    The periodogram of Gaussian noise is exponentially distributed per bin, whose median is
    ``mean * ln 2``; the median is robust to the excluded and remaining peaks.
    """
    mask = np.zeros(len(power), dtype=bool)
    mask[lo:hi] = True
    for a, b in exclude:
        mask[max(a, 0) : max(b, 0)] = False
    sel = power[mask]
    if sel.size == 0:
        sel = power[lo:hi]
    if sel.size == 0:
        return 0.0
    return median(sel) / math.log(2.0)


def envelope_cv(x: FloatArray, fs_hz: float, frequency_hz: float, half_band_hz: float) -> float:
    """Coefficient of variation of a band-limited envelope after removing its linear trend.

    ``x`` is band-passed in the frequency domain to ``frequency_hz +- half_band_hz`` (analytic
    signal, one-sided), its envelope ``|z|`` taken over the central 80 % of the window, a straight
    line (steady growth or decay) removed, and ``std(residual) / mean(envelope)`` returned.
    A steady sinusoid in noise gives a small value; the envelope of narrow-band Gaussian noise is
    Rayleigh distributed with ``CV = sqrt(4/pi - 1) = 0.523``.
    """
    x = detrend_linear(np.asarray(x, dtype=float))
    n = len(x)
    spec = np.fft.fft(x)
    f = np.fft.fftfreq(n, 1.0 / fs_hz)
    keep = (f > 0) & (np.abs(f - frequency_hz) <= half_band_hz)
    z = np.fft.ifft(np.where(keep, spec, 0.0)) * 2.0
    env = np.abs(z)
    a, b = int(0.1 * n), int(0.9 * n)
    env = env[a:b]
    m = float(np.mean(env))
    if not m > 0:
        return float("inf")
    return float(np.std(detrend_linear(env)) / m)
