"""Frequency weightings of ISO 2631-1:1997 Annex A / ISO 8041, analog and sampled.

Each weighting is the product of four analog blocks (ISO 2631-1:1997 Annex A;
ISO 8041:2005, parameter table of the weightings) in the Laplace variable ``s = j 2 pi f``:

* band-limiting high-pass   ``H_h = s^2 / (s^2 + w1 s / Q1 + w1^2)``
* band-limiting low-pass    ``H_l = w2^2 / (s^2 + w2 s / Q2 + w2^2)``
* a-v transition            ``H_t = (1 + s/w3) / (1 + s/(Q4 w4) + s^2/w4^2)``
* upward step               ``H_s = (w5/w6)^2 (1 + s/(Q5 w5) + s^2/w5^2) / (1 + s/(Q6 w6) + s^2/w6^2)``

times a gain ``K`` (``w_i = 2 pi f_i``, ``Q1 = Q2 = 1/sqrt(2)``).  An infinite ``f3`` drops the
numerator of ``H_t``, an infinite ``f4`` drops ``H_t``, infinite ``f5``/``f6`` drop ``H_s``.
Wb is the railway weighting of BS 6841:1987 in the form of ISO 2631-4:2001 / ISO 8041
(``K = 1.024``, which equals BS 6841's ``K = 0.4`` times its step gain ``(f6/f5)^2``).

Time-domain filtering (``weight``) uses a causal IIR design per sampling rate:

1. every analog second-order block is mapped to a digital biquad with *matched poles and finite
   zeros* (``z = exp(s T)``), so that the low-frequency corners (0.0625 Hz ... 16 Hz) sit exactly
   where the standard puts them at every sampling rate; blocks whose poles lie far beyond what
   the sampling rate can represent (e.g. the 100 Hz band limit at ``fs = 20 Hz``) map to poles
   near ``z = 0`` and become nearly constant, which is what the analog block is in the
   representable band;
2. the remaining, smooth mismatch between the analog response and the matched cascade (the
   sampled pole responses deviate from the continuous ones as f approaches Nyquist, and the
   zeros at infinity have no image) is removed by a short causal FIR equaliser (8 taps) fitted
   by weighted least squares to the complex ratio ``H_analog / H_matched`` delayed by an integer
   number of samples (1-4; a causal filter needs it because the matched poles lead the analog
   phase), with weights that make the error *relative* over ``[f_low/2, 1.05 fs/4]``, plus
   weak points from there to Nyquist that keep the gain above fs/4 below the weighting's peak.

A plain bilinear transform of the four blocks is off by 8-60 % at fs/4 (frequency warping of
the a-v transition and band-limit slopes; prewarping fixes one frequency per block only), which
is why it is not used.

The design is verified (tests) to match ``|H|`` within 1 % from 0.1 Hz (Wf) / 0.5 Hz (others) to
``fs/4`` for every weighting at ``fs`` = 20, 33.3, 50, 100, 200, 512 and 1000 Hz (achieved:
< 0.1 %); the error of each design is recorded in :attr:`DigitalWeighting.max_rel_error`.  ``causal=False`` instead
applies the exact analog response in the frequency domain (FFT, zero padded), which is exact in
magnitude and phase up to Nyquist but needs the whole record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sp_fft
from scipy import signal as sps

__all__ = [
    "WEIGHTINGS",
    "WEIGHTING_PARAMETERS",
    "WeightingParameters",
    "DigitalWeighting",
    "MIN_FS_HZ",
    "weighting_response",
    "weighting_gain",
    "design_weighting",
    "weight",
    "weight_block",
    "weighted_rms",
]

_INF = math.inf
_Q_BUTTER = 1.0 / math.sqrt(2.0)

#: Lowest sampling rate (Hz) accepted by :func:`weight`; the 1 % accuracy is verified from 20 Hz.
MIN_FS_HZ = 20.0


@dataclass(frozen=True)
class WeightingParameters:
    """Analog parameters of one weighting (ISO 8041:2005; ISO 2631-1:1997 Annex A).

    Frequencies in Hz (``math.inf`` = block absent), quality factors dimensionless, ``k`` the
    overall gain.  ``band_low_hz`` is the lowest frequency at which the sampled filter is
    specified to match the analog response (0.1 Hz for Wf, 0.5 Hz otherwise).
    """

    f1: float
    f2: float
    f3: float
    f4: float
    q4: float
    f5: float
    q5: float
    f6: float
    q6: float
    k: float = 1.0
    q1: float = _Q_BUTTER
    q2: float = _Q_BUTTER
    band_low_hz: float = 0.5


#: The parameters of every weighting, exactly as in the ISO 8041:2005 parameter table (which
#: repeats ISO 2631-1:1997 Annex A and ISO 2631-4:2001 Table A.1, with Q1 = Q2 = 1/sqrt(2) exact).
WEIGHTING_PARAMETERS: dict[str, WeightingParameters] = {
    "Wb": WeightingParameters(0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.90, 4.0, 0.95, k=1.024),
    "Wc": WeightingParameters(0.4, 100.0, 8.0, 8.0, 0.63, _INF, 1.0, _INF, 1.0),
    "Wd": WeightingParameters(0.4, 100.0, 2.0, 2.0, 0.63, _INF, 1.0, _INF, 1.0),
    "We": WeightingParameters(0.4, 100.0, 1.0, 1.0, 0.63, _INF, 1.0, _INF, 1.0),
    "Wf": WeightingParameters(
        0.08, 0.63, _INF, 0.25, 0.86, 0.0625, 0.80, 0.10, 0.80, band_low_hz=0.1
    ),
    "Wj": WeightingParameters(0.4, 100.0, _INF, _INF, 1.0, 3.75, 0.91, 5.32, 0.91),
    "Wk": WeightingParameters(0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
}

#: Names of the available weightings.
WEIGHTINGS: tuple[str, ...] = ("Wb", "Wc", "Wd", "We", "Wf", "Wj", "Wk")


def _params(name: str) -> WeightingParameters:
    if not isinstance(name, str) or name not in WEIGHTING_PARAMETERS:
        raise ValueError(f"unknown weighting {name!r}; allowed: {', '.join(WEIGHTINGS)}")
    return WEIGHTING_PARAMETERS[name]


def _analog_sections(name: str) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The analog blocks of ``name`` as (numerator, denominator) polynomials in s, descending.

    ISO 2631-1:1997 Annex A: high-pass, low-pass, a-v transition, upward step (in that order).
    The gain ``K`` is not included.
    """
    p = _params(name)
    two_pi = 2.0 * math.pi
    w1, w2 = two_pi * p.f1, two_pi * p.f2
    secs = [
        (np.array([1.0, 0.0, 0.0]), np.array([1.0, w1 / p.q1, w1 * w1])),
        (np.array([w2 * w2]), np.array([1.0, w2 / p.q2, w2 * w2])),
    ]
    if math.isfinite(p.f4):
        w4 = two_pi * p.f4
        if math.isfinite(p.f3):
            w3 = two_pi * p.f3
            num = np.array([w4 * w4 / w3, w4 * w4])
        else:
            num = np.array([w4 * w4])
        secs.append((num, np.array([1.0, w4 / p.q4, w4 * w4])))
    if math.isfinite(p.f5) and math.isfinite(p.f6):
        w5, w6 = two_pi * p.f5, two_pi * p.f6
        secs.append(
            (np.array([1.0, w5 / p.q5, w5 * w5]), np.array([1.0, w6 / p.q6, w6 * w6]))
        )
    return secs


def _freq_array(freq_hz: ArrayLike) -> NDArray[np.float64]:
    try:
        f = np.asarray(freq_hz, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"freq_hz must be real numbers, got {freq_hz!r}") from None
    if not np.all(np.isfinite(f)):
        raise ValueError("freq_hz must be finite; got NaN or inf")
    return f


def weighting_response(name: str, freq_hz: ArrayLike) -> NDArray[np.complex128]:
    """Complex analog frequency response ``H(j 2 pi f)`` of weighting ``name``.

    Exact evaluation of the ISO 2631-1:1997 Annex A transfer functions (including the phase), times ``K``.
    ``freq_hz`` (Hz) may be any real array (negative frequencies give the complex conjugate);
    the result has the same shape.  Dimensionless (Wb...Wk) -- for We it maps rad/s^2 to
    weighted rad/s^2.
    """
    p = _params(name)
    f = _freq_array(freq_hz)
    s = 2j * math.pi * f
    h = np.full(f.shape, p.k, dtype=complex)
    for num, den in _analog_sections(name):
        h *= np.polyval(num, s) / np.polyval(den, s)
    return h


def weighting_gain(name: str, freq_hz: ArrayLike) -> NDArray[np.float64]:
    """Magnitude ``|H(j 2 pi f)|`` of weighting ``name`` at ``freq_hz`` (Hz), array in/out.

    These are the weighting factors tabulated in ISO 2631-1:1997 Tables 3 and 4 (divided by 1000).
    """
    return np.abs(weighting_response(name, freq_hz))


# --------------------------------------------------------------------------------------------
# Digital design
# --------------------------------------------------------------------------------------------

#: Taps of the FIR equaliser: < 0.1 % magnitude error from f_low to fs/4 for 20 Hz <= fs <= 1 kHz.
_EQ_TAPS = 8


@dataclass(frozen=True)
class DigitalWeighting:
    """A causal digital realisation of one weighting at one sampling rate.

    ``sos`` (scipy second-order sections) contains the matched biquads followed by the FIR
    equaliser; filtering is ``scipy.signal.sosfilt(sos, x)``.  ``delay_samples`` is the integer
    delay the equaliser targets (the output approximates the analog response delayed by that
    many samples); ``max_rel_error`` is the largest relative magnitude error found on a dense
    check grid over ``[band_low_hz, fs/4]``.
    """

    name: str
    fs_hz: float
    sos: NDArray[np.float64]
    delay_samples: int
    max_rel_error: float

    def frequency_response(self, freq_hz: ArrayLike) -> NDArray[np.complex128]:
        """Complex response of the digital filter at ``freq_hz`` (Hz)."""
        f = _freq_array(freq_hz)
        _, h = sps.sosfreqz(self.sos, worN=f.ravel(), fs=self.fs_hz)
        return np.asarray(h).reshape(f.shape)


def _matched_section(
    num: NDArray[np.float64], den: NDArray[np.float64], fs_hz: float
) -> NDArray[np.float64]:
    """Map one analog block to a biquad [b0 b1 b2 1 a1 a2] with matched poles and zeros.

    Poles and finite zeros map through ``z = exp(s / fs)``; zeros at infinity are omitted (the
    FIR equaliser accounts for them).  The gain matches the analog block at DC when that is
    non-zero, else at Nyquist.
    """
    t = 1.0 / fs_hz
    zp = np.exp(np.roots(den) * t)
    zz = np.exp(np.roots(num) * t) if len(num) > 1 else np.array([])
    a = np.real(np.poly(zp))
    b = np.real(np.poly(zz)) if len(zz) else np.array([1.0])
    b = np.concatenate([b, np.zeros(3 - len(b))])
    if abs(num[-1]) > 0.0:
        z_ref, s_ref = 1.0, 0.0
    else:
        z_ref, s_ref = -1.0, 1j * math.pi * fs_hz
    h_a = np.polyval(num, s_ref) / np.polyval(den, s_ref)
    h_d = np.polyval(b[::-1], 1.0 / z_ref) / np.polyval(a[::-1], 1.0 / z_ref)
    b = b * abs(h_a) / abs(h_d)
    return np.concatenate([b, a])


def _design_grid(band_low_hz: float, fs_hz: float) -> NDArray[np.float64]:
    f_hi = 0.25 * fs_hz * 1.05
    f_lo = 0.5 * band_low_hz
    return np.unique(
        np.concatenate([np.geomspace(f_lo, f_hi, 400), np.linspace(f_lo, f_hi, 400)])
    )


def _check_grid(band_low_hz: float, fs_hz: float) -> NDArray[np.float64]:
    f_hi = 0.25 * fs_hz
    return np.unique(
        np.concatenate(
            [np.geomspace(band_low_hz, f_hi, 1500), np.linspace(band_low_hz, f_hi, 1500)]
        )
    )


@lru_cache(maxsize=128)
def _design_cached(name: str, fs_hz: float) -> DigitalWeighting:
    p = _params(name)
    sections = [_matched_section(n, d, fs_hz) for n, d in _analog_sections(name)]
    sos_m = np.array(sections)
    sos_m[0, :3] *= p.k

    f_fit = _design_grid(p.band_low_hz, fs_hz)
    # weak points above the fitted band keep the equaliser bounded up to Nyquist
    f_out = np.linspace(0.25 * fs_hz * 1.05, 0.5 * fs_hz * 0.999, 100)
    f_all = np.concatenate([f_fit, f_out])
    w_all = np.concatenate([np.ones_like(f_fit), np.full_like(f_out, 0.02)])
    h_a = weighting_response(name, f_all)
    _, h_m = sps.sosfreqz(sos_m, worN=f_all, fs=fs_hz)
    ratio = h_a / h_m
    theta = 2.0 * math.pi * f_all / fs_hz
    e = np.exp(-1j * np.outer(theta, np.arange(_EQ_TAPS)))
    f_chk = _check_grid(p.band_low_hz, fs_hz)
    g_chk = weighting_gain(name, f_chk)

    best: tuple[float, int, NDArray[np.float64]] | None = None
    for delay in range(_EQ_TAPS):
        target = ratio * np.exp(-1j * delay * theta)
        wt = w_all / np.abs(ratio)
        a_mat = e * wt[:, None]
        rhs = target * wt
        a_ri = np.vstack([a_mat.real, a_mat.imag])
        r_ri = np.concatenate([rhs.real, rhs.imag])
        c, *_ = np.linalg.lstsq(a_ri, r_ri, rcond=None)
        sos_eq = _fir_to_sos(c)
        sos = np.vstack([sos_m, sos_eq])
        _, h_d = sps.sosfreqz(sos, worN=f_chk, fs=fs_hz)
        err = float(np.max(np.abs(np.abs(h_d) - g_chk) / g_chk))
        if best is None or err < best[0]:
            best = (err, delay, sos)
    assert best is not None
    err, delay, sos = best
    sos.setflags(write=False)
    return DigitalWeighting(name, float(fs_hz), sos, delay, err)


def _fir_to_sos(c: NDArray[np.float64]) -> NDArray[np.float64]:
    """FIR taps -> second-order sections (numerator-only biquads)."""
    taps = np.concatenate([c, np.zeros(len(c) % 2)])
    zeros = np.roots(taps) if np.any(taps[1:]) else np.array([])
    sos = sps.zpk2sos(zeros, np.zeros(len(zeros)), taps[0])
    return np.asarray(sos, dtype=float)


def _check_fs(fs_hz: float) -> float:
    if isinstance(fs_hz, bool) or not isinstance(fs_hz, (int, float, np.integer, np.floating)):
        raise ValueError(f"fs_hz must be a number, got {fs_hz!r}")
    fs = float(fs_hz)
    if not math.isfinite(fs) or fs <= 0.0:
        raise ValueError(f"fs_hz must be a finite sampling rate > 0 Hz, got {fs_hz!r}")
    if fs < MIN_FS_HZ:
        raise ValueError(
            f"fs_hz = {fs:g} Hz is too low: weightings are specified for fs >= {MIN_FS_HZ:g} Hz"
        )
    return fs


def design_weighting(name: str, fs_hz: float) -> DigitalWeighting:
    """Causal digital filter for weighting ``name`` at sampling rate ``fs_hz`` (cached)."""
    _params(name)
    return _design_cached(name, _check_fs(fs_hz))


def as_signal(signal: ArrayLike, what: str = "signal") -> NDArray[np.float64]:
    """Convert ``signal`` to a float array, rejecting empty, non-real and non-finite input."""
    try:
        x = np.asarray(signal, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be an array of real numbers") from None
    if x.ndim == 0:
        raise ValueError(f"{what} must be an array of samples, got a scalar")
    if x.shape[-1] == 0:
        raise ValueError(f"{what} is empty: need at least one sample along the last axis")
    if not np.all(np.isfinite(x)):
        bad = int(np.count_nonzero(~np.isfinite(x)))
        raise ValueError(f"{what} contains {bad} NaN/inf sample(s); all samples must be finite")
    return x


def weight(
    signal: ArrayLike, fs_hz: float, name: str, *, causal: bool = True
) -> NDArray[np.float64]:
    """Frequency-weighted signal (same units and shape), filtering along the last axis.

    ``causal=True`` (live use): the cached IIR design of :func:`design_weighting`, starting from
    rest; the output is delayed by ``design_weighting(name, fs).delay_samples`` samples with
    respect to the analog response.  ``causal=False``: the exact analog response applied in the
    frequency domain (zero padded FFT, ISO 2631-1 Annex A), for offline evaluation.
    """
    _params(name)
    fs = _check_fs(fs_hz)
    x = as_signal(signal)
    if causal:
        return sps.sosfilt(np.array(design_weighting(name, fs).sos), x, axis=-1)
    n = x.shape[-1]
    # pad by the decay time of the slowest pole (~40 s for Wf) so the circular wrap is negligible
    pad = int(math.ceil((120.0 if name == "Wf" else 20.0) * fs))
    nfft = sp_fft.next_fast_len(n + pad, real=True)
    spec = np.fft.rfft(x, n=nfft, axis=-1)
    spec *= weighting_response(name, np.fft.rfftfreq(nfft, d=1.0 / fs))
    return np.fft.irfft(spec, n=nfft, axis=-1)[..., :n]


def weight_block(
    signal: ArrayLike,
    fs_hz: float,
    name: str,
    state: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Causal weighting of one block of a continuing stream (live use), along the last axis.

    Returns ``(weighted_block, state)``; pass ``state`` back with the next block.  ``state=None``
    starts from rest, so feeding a record block by block gives exactly ``weight(record, ...)``.
    The state has shape ``(n_sections, *leading_shape, 2)`` (``scipy.signal.sosfilt`` ``zi``).
    """
    _params(name)
    fs = _check_fs(fs_hz)
    x = as_signal(signal)
    sos = np.array(design_weighting(name, fs).sos)
    zi_shape = (sos.shape[0], *x.shape[:-1], 2)
    if state is None:
        zi = np.zeros(zi_shape)
    else:
        zi = np.asarray(state, dtype=float)
        if zi.shape != zi_shape:
            raise ValueError(
                f"state has shape {zi.shape}, expected {zi_shape} for {name} at {fs:g} Hz "
                "(was it produced by the same weighting, sampling rate and channel layout?)"
            )
    y, zf = sps.sosfilt(sos, x, axis=-1, zi=zi)
    return y, zf


def weighted_rms(signal: ArrayLike, fs_hz: float, name: str) -> float:
    """Weighted r.m.s. acceleration ``a_w`` (ISO 2631-1:1997 6.1), units of ``signal``.

    ``a_w = sqrt(mean(a_w(t)^2))`` over the whole (1-D) record, filtered causally.
    """
    x = as_signal(signal)
    if x.ndim != 1:
        raise ValueError(f"signal must be 1-D for weighted_rms, got shape {x.shape}")
    y = weight(x, fs_hz, name)
    return float(np.sqrt(np.mean(y * y)))
