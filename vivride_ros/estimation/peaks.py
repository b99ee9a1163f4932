"""Spectral peak picking: one array-in/array-out picker for the one-window detector
(:mod:`~vivride_ros.estimation.detector`), the tracker (:mod:`~vivride_ros.estimation.tracker`)
and the guard band (:mod:`~vivride_ros.estimation.guard`), and the constants every peak-related
measure shares.

A peak is a local maximum of a (summed) amplitude-scaled Hann power spectrum above a multiple of
the band's median noise floor (:func:`pick_peaks`), located between bins by the Hann 3-point
interpolation (Grandke 1983, :func:`interpolate_peaks`, every peak at once); the noise floor
around the peaks leaves out :data:`PEAK_EXCLUDE_BINS` bins either side of each
(:func:`peak_exclusions`, :func:`exclusion_mask`).

``scipy.signal.find_peaks`` finds the local maxima but not this rule (a flat top counts at its
first bin, peaks within :data:`PEAK_MIN_SEPARATION_BINS` of a stronger one dropped, strongest
first): the picker keeps its own few numpy lines, the values as before.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from vivride_ros.estimation.spectrum import noise_floor_power

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Bins either side of a peak's bin ``k`` left out of the noise floor: ``[k - 4, k + 5)``. The
#: Hann window's main lobe is +-2 bins wide (Harris 1978, Proc. IEEE 66(1), Table I), its first
#: sidelobes (-31.5 dB) lie at +-2.5 bins and the second (-41 dB) at +-3.5: with a tone up to
#: half a bin off ``k``, +-4 bins hold its lobe and first sidelobes.
PEAK_EXCLUDE_BINS = 4
#: Peaks closer than this many bins to a stronger one are dropped (the same Hann main lobe).
PEAK_MIN_SEPARATION_BINS = 2


class Peaks(NamedTuple):
    """Peaks of a power spectrum, strongest first (:func:`spectral_peaks`).

    ``bins`` the integer bins of the local maxima; ``delta`` the Hann 3-point offset of each
    tone from its bin, bins (``|delta| <= 0.5`` for a true peak); ``frequency_hz`` ``(bins +
    delta) * df_hz``; ``amplitude`` ``sqrt(power[k]) / hann_kernel(delta)``, the tone's amplitude
    in the spectrum's units (per sensor when the power is one sensor's)."""

    bins: IntArray
    delta: FloatArray
    frequency_hz: FloatArray
    amplitude: FloatArray


def pick_peaks(power: FloatArray, lo: int, hi: int, max_peaks: int,
               min_ratio: float) -> IntArray:
    """Bins of the local maxima of ``power`` in ``[lo, hi)``, strongest first, above
    ``min_ratio`` x the band's noise floor (:func:`~vivride_ros.estimation.spectrum.
    noise_floor_power` without exclusions); at most ``max_peaks``, none within
    :data:`PEAK_MIN_SEPARATION_BINS` of a stronger one.

    A local maximum is ``power[k-1] <= power[k] > power[k+1]`` (a flat top at its first bin).
    Equal powers keep their order of frequency (a stable sort)."""
    if hi - lo < 3:
        return np.zeros(0, dtype=np.intp)
    seg = power[lo:hi]
    inner = np.flatnonzero((seg[1:-1] >= seg[:-2]) & (seg[1:-1] > seg[2:])) + 1 + lo
    if inner.size == 0:
        return inner
    floor = noise_floor_power(power, lo, hi, [])
    inner = inner[power[inner] > min_ratio * floor]
    order = inner[np.argsort(-power[inner], kind="stable")]
    chosen: list[int] = []
    # (greedy over the strongest: a short loop, at most max_peaks kept, on a handful of maxima)
    for k in order.tolist():
        if all(abs(k - c) > PEAK_MIN_SEPARATION_BINS for c in chosen):
            chosen.append(k)
            if len(chosen) >= max_peaks:
                break
    return np.array(chosen, dtype=np.intp)


def interpolate_peaks(power: FloatArray, bins: IntArray, df_hz: float
                      ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Hann 3-point interpolation (Grandke 1983) of every peak ``bins`` of ``power`` at once:
    ``(frequency_hz, delta, amplitude)``, the values of
    :func:`~vivride_ros.estimation.spectrum.hann_interpolate` on ``sqrt(power)`` at ``k - 1, k,
    k + 1`` for each ``k`` (``delta = 2 (m_+ - m_-) / (m_- + 2 m_0 + m_+)`` clipped to
    ``[-1, 1]``, ``amplitude = m_0 / hann_kernel(delta)``; 0 and 0 where the denominator is not
    positive). Every ``k`` must have both neighbours in ``power``."""
    k = np.asarray(bins, dtype=np.intp)
    if k.size == 0:
        z = np.zeros(0)
        return z, z, z
    mag = np.sqrt(power[np.stack([k - 1, k, k + 1])])
    m1, m0, p1 = mag
    den = m1 + 2.0 * m0 + p1
    good = den > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        delta = np.where(good, 2.0 * (p1 - m1) / np.where(good, den, 1.0), 0.0)
    delta = np.minimum(np.maximum(delta, -1.0), 1.0)
    x = np.pi * delta
    y = np.where(x == 0, np.finfo(float).eps, x)
    with np.errstate(invalid="ignore", divide="ignore"):
        kern = np.sin(y) / y / (1.0 - delta * delta)
    kern = np.where(np.abs(np.abs(delta) - 1.0) < 1e-9, 0.5, kern)
    amplitude = np.where(good, m0 / kern, 0.0)
    return (k + delta) * df_hz, delta, amplitude


def spectral_peaks(power: FloatArray, df_hz: float, lo: int, hi: int, max_peaks: int,
                   min_ratio: float) -> Peaks:
    """The peaks of ``power`` (bin spacing ``df_hz``) in ``[lo, hi)``: :func:`pick_peaks` then
    :func:`interpolate_peaks`, strongest first."""
    bins = pick_peaks(power, lo, hi, max_peaks, min_ratio)
    f, delta, amp = interpolate_peaks(power, bins, df_hz)
    return Peaks(bins, delta, f, amp)


def peak_exclusions(bins: IntArray | list[int]) -> list[tuple[int, int]]:
    """The bin ranges ``[k - PEAK_EXCLUDE_BINS, k + PEAK_EXCLUDE_BINS + 1)`` around each peak,
    left out of a noise floor (:func:`~vivride_ros.estimation.spectrum.noise_floor_power`)."""
    return [(k - PEAK_EXCLUDE_BINS, k + PEAK_EXCLUDE_BINS + 1) for k in np.asarray(
        bins, dtype=np.intp).tolist()]


def exclusion_mask(n_bins: int, lo: int, hi: int, bins: IntArray | list[int],
                   df_bins_hz: float | None = None, df_hz: float | None = None,
                   fallback: bool = True) -> np.ndarray:
    """Boolean mask of ``[lo, hi)`` of an ``n_bins`` spectrum (bin spacing ``df_hz``) without
    the :func:`peak_exclusions` of the peaks ``bins`` of a spectrum of spacing ``df_bins_hz``
    (each peak at ``round(k * df_bins_hz / df_hz)`` here; None: the same spectrum). With
    ``fallback``, all of ``[lo, hi)`` when nothing would be left."""
    mask = np.zeros(n_bins, dtype=bool)
    mask[lo:hi] = True
    for k in np.asarray(bins, dtype=np.intp).tolist():
        kk = k if df_bins_hz is None else int(round(k * df_bins_hz / df_hz))
        mask[max(kk - PEAK_EXCLUDE_BINS, 0): kk + PEAK_EXCLUDE_BINS + 1] = False
    if fallback and not mask.any():
        mask[lo:hi] = True
    return mask
