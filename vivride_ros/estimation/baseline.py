"""The published 10-minute rule as a named baseline VIV detector (pure numerics, arrays in/out).

A published 12-year catalogue of the VIV of a 1650 m suspension bridge (601 events, 2010-2022)
counts a 10-minute window of a vertical deck accelerometer as VIV when

1. the RMS of the vertical acceleration is at least 3 cm/s^2, and
2. the largest peak of its power spectral density (PSD) is at least 10x the second largest.

The rule's text leaves the spectral method open; this module fixes it as follows (every choice a
keyword argument of :func:`ten_minute_rule`):

* **PSD**: Welch's method (:func:`scipy.signal.welch`) of the window, Hann segments of
  ``segment_s`` = 120 s (0.0083 Hz resolution: it separates modes 0.02 Hz apart), 50 % overlap
  (9 segments per 10 minutes), linear detrend per segment, one-sided density, (m/s^2)^2/Hz.
* **RMS**: of the acceleration in ``band_hz`` (default 0.06-1 Hz, the vertical VIV band; the
  rule is a VIV rule, and traffic vibration at 1-5 Hz would otherwise pass criterion 1 on a busy
  deck), as the square root of the PSD integrated over the band (Parseval). ``band_hz=None``
  takes the whole detrended signal (the variance of the window).
* **Peak**: a local maximum of the PSD inside ``band_hz``: a bin strictly greater than both of
  its neighbours. The peak ratio is the largest local maximum over the second largest (inf with
  one, NaN with none). A tone's Hann main lobe holds one local maximum; its side lobes are 31 dB
  down.
* **Windows**: consecutive and non-overlapping (``step_s = window_s``) from the first sample; a
  trailing partial window is dropped. Non-finite samples are interpolated over when they are at
  most ``max_bad_fraction`` of a window, otherwise that sensor's window is not evaluated
  (``valid`` false).
* **Several sensors**: the rule is applied to each; a window is VIV when any valid sensor meets
  both criteria (the catalogue counts a window from one accelerometer; any of several is at
  least as sensitive).

A harmonic of RMS ``a_rms`` and frequency ``f`` is a displacement amplitude
``sqrt(2) a_rms / (2 pi f)^2``: 3 cm/s^2 is 10.7 cm at 0.10 Hz, 2.8 cm at 0.197 Hz, 0.99 cm at
0.33 Hz and 0.40 cm at 0.52 Hz. The streaming tracker's gate is compared with this rule in
``bench/bench_detection.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import FloatArray

#: The detector's name in reports and catalogues.
BASELINE_NAME = "10-minute rule"
#: The published thresholds and our spectral choices (see the module docstring).
DEFAULT_WINDOW_S = 600.0
DEFAULT_RMS_MIN_MS2 = 0.03
DEFAULT_PEAK_RATIO_MIN = 10.0
DEFAULT_BAND_HZ: tuple[float, float] | None = (0.06, 1.0)
DEFAULT_SEGMENT_S = 120.0

BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class TenMinuteWindows:
    """Result of :func:`ten_minute_rule`: one row per window, one column per sensor.

    Attributes:
        start_s: (w,) window start times, s (``t0_s`` + offset of the window's first sample).
        window_s: window length, s.
        rms_ms2: (w, m) acceleration RMS in the band, m/s^2 (NaN when not valid).
        peak_hz: (w, m) frequency of the largest PSD peak, Hz (NaN when none).
        peak_ratio: (w, m) largest over second-largest PSD peak (inf with one peak).
        valid: (w, m) the sensor's window was evaluated.
        sensor_viv: (w, m) both criteria met at that sensor.
        is_viv: (w,) VIV by the rule (any sensor).
    """

    start_s: FloatArray
    window_s: float
    rms_ms2: FloatArray
    peak_hz: FloatArray
    peak_ratio: FloatArray
    valid: BoolArray
    sensor_viv: BoolArray
    is_viv: BoolArray


def psd_peaks(freq_hz: FloatArray, psd: FloatArray,
              band_hz: tuple[float, float] | None) -> tuple[float, float, float]:
    """``(f_peak_hz, largest, second)`` of the local maxima of ``psd`` inside ``band_hz``
    (a bin strictly greater than both neighbours; NaN/0 when there are none/one)."""
    p = np.asarray(psd, dtype=float)
    f = np.asarray(freq_hz, dtype=float)
    inner = np.arange(1, len(p) - 1)
    if band_hz is not None:
        inner = inner[(f[inner] >= band_hz[0]) & (f[inner] <= band_hz[1])]
    if inner.size == 0:
        return math.nan, math.nan, math.nan
    is_max = (p[inner] > p[inner - 1]) & (p[inner] > p[inner + 1])
    peaks = inner[is_max]
    if peaks.size == 0:
        return math.nan, math.nan, math.nan
    order = peaks[np.argsort(-p[peaks], kind="stable")]
    second = float(p[order[1]]) if order.size > 1 else 0.0
    return float(f[order[0]]), float(p[order[0]]), second


def _interpolate_bad(x: FloatArray, max_bad_fraction: float) -> FloatArray | None:
    bad = ~np.isfinite(x)
    nb = int(bad.sum())
    if nb == 0:
        return x
    if nb > max_bad_fraction * len(x) or nb == len(x):
        return None
    idx = np.arange(len(x))
    out = x.copy()
    out[bad] = np.interp(idx[bad], idx[~bad], x[~bad])
    return out


def ten_minute_rule(
    accel_ms2: FloatArray,
    fs_hz: float,
    *,
    t0_s: float = 0.0,
    window_s: float = DEFAULT_WINDOW_S,
    step_s: float | None = None,
    rms_min_ms2: float = DEFAULT_RMS_MIN_MS2,
    peak_ratio_min: float = DEFAULT_PEAK_RATIO_MIN,
    band_hz: tuple[float, float] | None = DEFAULT_BAND_HZ,
    segment_s: float = DEFAULT_SEGMENT_S,
    max_bad_fraction: float = 0.1,
) -> TenMinuteWindows:
    """Apply the published 10-minute rule to vertical deck accelerations.

    Args:
        accel_ms2: vertical acceleration, m/s^2: shape (n,) for one sensor or (n, m) for m
            sensors sampled together (a constant offset such as gravity is allowed).
        fs_hz: sampling rate, Hz.
        t0_s: time of the first sample, s (window starts are reported from it).
        window_s: window length, s (600: the published 10 minutes).
        step_s: window step, s (default ``window_s``: consecutive windows).
        rms_min_ms2: criterion 1, RMS acceleration, m/s^2 (0.03 = 3 cm/s^2).
        peak_ratio_min: criterion 2, largest over second-largest PSD peak.
        band_hz: band of the RMS and of the peak search, Hz (None: everything up to Nyquist).
        segment_s: Welch segment length, s.
        max_bad_fraction: largest fraction of non-finite samples interpolated in a window.

    Returns a :class:`TenMinuteWindows`. Raises ValueError for a bad shape or parameter.
    """
    # imported here: scipy.signal costs ~1 s to import, and the node never runs this rule
    from scipy.signal import welch

    x = np.asarray(accel_ms2, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ValueError(f"accel_ms2 must be (n,) or (n, m), got shape {np.shape(accel_ms2)}")
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise ValueError(f"fs_hz must be finite and > 0, got {fs_hz!r}")
    step_s = window_s if step_s is None else step_s
    for name, v in (("window_s", window_s), ("step_s", step_s), ("segment_s", segment_s)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if segment_s > window_s:
        raise ValueError(f"segment_s must be <= window_s={window_s:g}, got {segment_s:g}")
    if band_hz is not None and not (0 <= band_hz[0] < band_hz[1] <= 0.5 * fs_hz):
        raise ValueError(f"band_hz must satisfy 0 <= lo < hi <= fs_hz / 2, got {band_hz!r}")
    nw = int(round(window_s * fs_hz))
    nstep = int(round(step_s * fs_hz))
    nseg = int(round(segment_s * fs_hz))
    if nseg < 8:
        raise ValueError(f"segment_s holds fewer than 8 samples at {fs_hz:g} Hz")
    n, m = x.shape
    starts = np.arange(0, n - nw + 1, nstep) if n >= nw else np.zeros(0, dtype=int)
    w = len(starts)
    rms = np.full((w, m), np.nan)
    f_pk = np.full((w, m), np.nan)
    ratio = np.full((w, m), np.nan)
    valid = np.zeros((w, m), dtype=bool)
    for i, a in enumerate(starts):
        for j in range(m):
            seg = _interpolate_bad(x[a:a + nw, j], max_bad_fraction)
            if seg is None:
                continue
            f, p = welch(seg, fs=fs_hz, window="hann", nperseg=nseg, noverlap=nseg // 2,
                         detrend="linear", scaling="density")
            df = f[1] - f[0]
            sel = slice(None) if band_hz is None else (f >= band_hz[0]) & (f <= band_hz[1])
            rms[i, j] = math.sqrt(float(np.sum(p[sel])) * df)
            f_pk[i, j], largest, second = psd_peaks(f, p, band_hz)
            ratio[i, j] = (largest / second if second > 0 else
                           (math.inf if largest > 0 else math.nan))
            valid[i, j] = True
    with np.errstate(invalid="ignore"):
        sensor_viv = valid & (rms >= rms_min_ms2) & (ratio >= peak_ratio_min)
    return TenMinuteWindows(
        start_s=t0_s + starts / fs_hz, window_s=float(nw / fs_hz), rms_ms2=rms, peak_hz=f_pk,
        peak_ratio=ratio, valid=valid, sensor_viv=sensor_viv, is_viv=sensor_viv.any(axis=1))


def viv_events(result: TenMinuteWindows) -> list[tuple[float, float]]:
    """Consecutive VIV windows merged into events: ``[(start_s, end_s), ...]``.

    A VIV window joins the previous event when it starts before (or where) that event ends;
    a window that is not VIV ends it."""
    events: list[tuple[float, float]] = []
    joined = False
    tol = 1e-6 * max(result.window_s, 1.0)
    for start, viv in zip(result.start_s, result.is_viv):
        if not viv:
            joined = False
            continue
        end = float(start) + result.window_s
        if joined and float(start) <= events[-1][1] + tol:
            events[-1] = (events[-1][0], end)
        else:
            events.append((float(start), end))
        joined = True
    return events
