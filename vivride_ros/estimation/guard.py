"""Motion the model does not cover: narrow-band deck motion beyond the estimator band, or far
from every configured mode.

The estimator tracks peaks in ``band_lo_hz .. band_hi_hz`` and reads each one through the
configured mode near it. A lock-in of a mode the bridge file does not list is still deck motion
that vehicles feel and the closure rule judges (0.04/f at *its* frequency): beyond the band it
used to be invisible (the spectrum was searched in the band only, and the band's edge held only
its leakage), and inside the band far from every mode its antinode amplitude rests on no shape.

* :func:`guard_peaks` — the guard band: the same summed Hann spectrum as the band's, searched
  from two bins below ``band_hi_hz`` (a tone on the band's edge) up to ``guard_hi_hz`` (at most
  :data:`GUARD_NYQUIST_FRACTION` of the decimated Nyquist frequency, where the block-mean gain is
  still known), with the band's peak rule at a higher ratio (a local maximum
  :data:`GUARD_PEAK_RATIO` above the guard band's own median floor: traffic's broadband 1-5 Hz
  is that floor, not a peak) and a steady envelope (not a heavy vehicle's burst).
* :class:`Unmodelled` — one such motion: frequency, the largest sensor amplitude (a floor: no
  shape says what the antinode does), the conservative 1-sigma of a floor without a shape
  (:func:`~vivride_ros.estimation.modeshape.unshaped_sigma_m`), and the sentence /diagnostics
  names it with ("1.200 Hz, 0.052 m: no configured mode near it").
* :func:`guard_key` — a component key for the safety path, a function of the frequency only (so
  a replay started later gives the same keys).
* :func:`coverage_warnings` — the startup check: a configured mode outside the band, modes that
  leave part of the band (or of the plausible VIV range) without a shape, a guard band that is
  off or narrower than the plausible VIV range.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from vivride_ros.estimation.detector import band_bins_n
from vivride_ros.estimation.modeshape import far_from_modes
from vivride_ros.estimation.peaks import PEAK_MIN_SEPARATION_BINS, pick_peaks
from vivride_ros.estimation.spectrum import envelope_cv

#: The guard band ends at most at this fraction of the decimated Nyquist frequency.
GUARD_NYQUIST_FRACTION = 0.9
#: Default top of the guard band, Hz (node parameter ``estimator.guard_hi_hz``; 0: off).
DEFAULT_GUARD_HI_HZ = 8.0
#: A guard-band peak is at least this many times the guard band's median floor (20 dB; the
#: band's peaks need 10x). Beyond the band the comfort limits are millimetres (comfort/beyond.py)
#: and traffic's broadband noise lives there: a single sensor's periodogram exceeds 10x its
#: median in 1e-3 of its bins, 100x never (e^-69); a lock-in that matters is 40 dB and more
#: above it (1.3x the closure amplitude at 1.2 Hz: 60 dB).
GUARD_PEAK_RATIO = 100.0
#: Most guard-band peaks per update (the strongest).
MAX_GUARD_PEAKS = 3
#: Frequency grid of the guard components' keys, Hz (peaks are >= 2 bins, 0.022 Hz, apart).
GUARD_KEY_HZ = 0.01
#: Keys of guard components are ``-(GUARD_KEY_BASE + round(f / GUARD_KEY_HZ))``.
GUARD_KEY_BASE = 1000
#: A guard-band peak counts only when the envelope of the sensor that shows it best is this
#: steady (:func:`~vivride_ros.estimation.spectrum.envelope_cv`, linear trend removed, band-pass
#: of +-GUARD_STEADY_HALF_BAND_HZ, which resolves a few seconds): a lock-in's is near 0 (0.02
#: steady, 0.05 growing from zero), a random narrow-band response's about 0.5 (Rayleigh), a heavy
#: vehicle's burst (the scenarios': peak 0.8 s after it passes, 3 Hz) 1.7 in 30 s and 3.0 in
#: 90 s.
GUARD_ENVELOPE_CV_MAX = 1.0
#: The band-pass half width of that envelope, Hz (a 0.3 Hz band follows an envelope over ~3 s).
GUARD_STEADY_HALF_BAND_HZ = 0.3
#: Vertical VIV of bridge decks is plausible up to this frequency, Hz (Strouhal 0.1-0.2, decks
#: 3-10 m deep, winds of 5-25 m/s: 0.05-1.7 Hz; a margin above). The startup check warns when
#: the band and the guard band together do not reach it.
PLAUSIBLE_VIV_HI_HZ = 2.0


def guard_key(frequency_hz: float) -> int:
    """The safety path's component key of a guard-band motion at ``frequency_hz``."""
    return -(GUARD_KEY_BASE + int(round(frequency_hz / GUARD_KEY_HZ)))


def is_guard_key(key: int) -> bool:
    """Whether ``key`` is a guard component's (:func:`guard_key`)."""
    return key <= -GUARD_KEY_BASE


def guard_top_hz(guard_hi_hz: float, fsd_hz: float) -> float:
    """Where the guard band ends for a decimated rate ``fsd_hz``: ``guard_hi_hz``, at most
    :data:`GUARD_NYQUIST_FRACTION` of its Nyquist frequency."""
    return min(guard_hi_hz, GUARD_NYQUIST_FRACTION * 0.5 * fsd_hz)


def steady_envelope(xs: Sequence[np.ndarray], fsd_hz: float, frequency_hz: float) -> bool:
    """Whether any of the windows ``xs`` (one sensor each, at ``fsd_hz``) shows a steady
    envelope at ``frequency_hz`` (CV at most :data:`GUARD_ENVELOPE_CV_MAX` over a band-pass of
    +-:data:`GUARD_STEADY_HALF_BAND_HZ`, at least 2.5 bins): a tone or a narrow-band response,
    not a heavy vehicle's burst."""
    for x in xs:
        if len(x) < 16:
            continue
        half = max(2.5 * fsd_hz / len(x), GUARD_STEADY_HALF_BAND_HZ)
        if envelope_cv(x, fsd_hz, frequency_hz, half) <= GUARD_ENVELOPE_CV_MAX:
            return True
    return False


def guard_peaks(total: np.ndarray, df_hz: float, band_hi_hz: float, guard_hi_hz: float,
                fsd_hz: float, band_peaks: Sequence[int], min_ratio: float = GUARD_PEAK_RATIO,
                max_peaks: int = MAX_GUARD_PEAKS) -> list[int]:
    """Bins of the narrow-band peaks of the summed power ``total`` (rfft grid of spacing
    ``df_hz``) beyond the estimator band: from two bins below ``band_hi_hz`` to
    :func:`guard_top_hz`, a local maximum above ``min_ratio`` x the guard band's median floor
    (:func:`~vivride_ros.estimation.peaks.pick_peaks`), strongest first, none within two
    bins of a peak of the band (``band_peaks``: the same motion, already tracked). Empty when
    the guard band is off (``guard_hi_hz <= band_hi_hz``)."""
    top = guard_top_hz(guard_hi_hz, fsd_hz)
    if not top > band_hi_hz:
        return []
    _, edge = band_bins_n(df_hz, len(total), (0.0, band_hi_hz))
    _, hi = band_bins_n(df_hz, len(total), (0.0, top))
    lo = max(edge - 3, 2)
    if hi - lo < 3:
        return []
    # pick_peaks' own floor is the median of [lo, hi) over ln 2: with no bin above the ratio
    # times the lower middle value (<= the median) it finds nothing, the usual case, at a
    # fraction of its cost
    seg = total[lo:hi]
    mid = (len(seg) - 1) // 2
    if not float(seg.max()) > min_ratio * float(np.partition(seg, mid)[mid]) / math.log(2.0):
        return []
    ks = pick_peaks(total, lo, hi, max_peaks + len(band_peaks), min_ratio).tolist()
    out = [k for k in ks if k * df_hz > band_hi_hz - 2.0 * df_hz
           and all(abs(k - b) > PEAK_MIN_SEPARATION_BINS for b in band_peaks)]
    return out[:max_peaks]


@dataclass(frozen=True)
class Unmodelled:
    """Narrow-band deck motion the configured model does not cover: beyond the estimator band
    (the guard band, ``in_band`` False), or a track inside it far from every configured mode.

    ``amplitude_m``: antinode displacement amplitude, m (without a configured mode near it, the
    largest sensor amplitude: a floor, whose ``amplitude_std_m`` is the conservative 1-sigma of
    a floor without a shape); ``mode_index``: a configured mode matched beyond the band (its
    shape carried the amplitude; -1: none); ``key``: the safety path's component key (a guard
    component's, :func:`guard_key`, or the track id)."""

    key: int
    frequency_hz: float
    frequency_std_hz: float
    amplitude_m: float
    amplitude_std_m: float
    sensor_ids: tuple[str, ...]
    sensor_amplitude_m: tuple[float, ...]
    in_band: bool
    mode_index: int = -1
    mode_name: str = ""

    def describe(self, band_hz: tuple[float, float]) -> str:
        """E.g. ``1.200 Hz, 0.052 m: no configured mode near it (beyond the estimator band
        0.06-1 Hz; the largest sensor amplitude, a floor)``."""
        where = ("" if self.in_band
                 else f"beyond the estimator band {band_hz[0]:g}-{band_hz[1]:g} Hz; ")
        head = f"{self.frequency_hz:.3f} Hz, {self.amplitude_m:.3f} m"
        if self.mode_index >= 0:
            return (f"{head}: {where}judged as deck motion with the shape of "
                    f"{self.mode_name or f'mode {self.mode_index}'}, not tracked as VIV")
        return f"{head}: no configured mode near it ({where}the largest sensor amplitude, a floor)"


def unmodelled_note(frequency_hz: float, mode_index: int, modes: Sequence, band_hz: tuple[
        float, float]) -> str:
    """What the advisory's reason says of a component the configured model does not cover: that
    it lies beyond the estimator band, and that no configured mode is near it
    (:func:`~vivride_ros.estimation.modeshape.far_from_modes`). Empty for a component of the
    band near a configured mode."""
    beyond = not band_hz[0] <= frequency_hz <= band_hz[1]
    far = mode_index < 0 and far_from_modes(frequency_hz, modes)
    if not (beyond or far):
        return ""
    parts = ([f"no configured mode near {frequency_hz:.3f} Hz"] if far else []) + (
        [f"beyond the estimator band {band_hz[0]:g}-{band_hz[1]:g} Hz"] if beyond else [])
    return "unmodelled: " + ", ".join(parts)


def coverage_warnings(band_hz: tuple[float, float], guard_hi_hz: float,
                      mode_frequencies_hz: Sequence[float], near_rel_tol: float,
                      sensor_rates_hz: Sequence[float | None] = (),
                      plausible_hi_hz: float = PLAUSIBLE_VIV_HI_HZ) -> list[tuple[str, str]]:
    """The startup check of what the configuration leaves uncovered: ``(level, sentence)``
    pairs naming the keys, ``"WARN"`` for motion that would not be seen (a configured mode below
    the band, a guard band that is off or ends below the plausible VIV range ``plausible_hi_hz``,
    sensors whose Nyquist frequency ends it sooner) or not tracked as VIV (a configured mode
    above the band), ``"INFO"`` for the frequencies that no configured mode covers (within
    ``near_rel_tol`` of its frequency: :data:`~vivride_ros.estimation.modeshape.
    UNMODELLED_REL_TOL`), where motion is judged without a mode shape (conservatively)."""
    lo, hi = band_hz
    out: list[tuple[str, str]] = []
    freqs = sorted(float(f) for f in mode_frequencies_hz)
    below = [f for f in freqs if f < lo]
    above = [f for f in freqs if f > hi]
    if below:
        out.append(("WARN", f"bridge_file: mode(s) at {', '.join(f'{f:g}' for f in below)} Hz "
                    f"lie below estimator.band_lo_hz {lo:g} Hz: their VIV is not seen (a lower "
                    "band needs a longer estimator.window_s, >= 4 cycles)"))
    if above:
        out.append(("WARN", f"bridge_file: mode(s) at {', '.join(f'{f:g}' for f in above)} Hz "
                    f"lie above estimator.band_hi_hz {hi:g} Hz: their motion is judged by the "
                    "guard band as deck motion, never tracked or classified as VIV"))
    guard = max(guard_hi_hz, hi)
    reach = max(hi, min(guard, plausible_hi_hz))
    rates = sorted({float(r) for r in sensor_rates_hz if r is not None
                    and GUARD_NYQUIST_FRACTION * 0.5 * r < reach})
    if guard_hi_hz <= hi and hi < plausible_hi_hz:
        out.append(("WARN", f"estimator.guard_hi_hz: the guard band is off and "
                    f"estimator.band_hi_hz {hi:g} Hz is below {plausible_hi_hz:g} Hz: deck "
                    "motion between them is not seen"))
    elif guard_hi_hz < plausible_hi_hz:
        out.append(("WARN", f"estimator.guard_hi_hz: {guard_hi_hz:g} Hz is below "
                    f"{plausible_hi_hz:g} Hz: deck motion between them is not seen"))
    if rates:
        out.append(("WARN", f"sensors_file: at fs_hz {', '.join(f'{r:g}' for r in rates)} Hz "
                    f"the guard band ends below {reach:g} Hz (Nyquist): deck motion above is "
                    "not seen"))
    gaps, x = [], lo
    for a, b in ((f * (1 - near_rel_tol), f * (1 + near_rel_tol)) for f in freqs):
        if a > x and x < reach:
            gaps.append((x, min(a, reach)))
        x = max(x, b)
    if x < reach:
        gaps.append((x, reach))
    gaps = [(a, b) for a, b in gaps if b - a > 1e-9]
    if gaps:
        out.append(("INFO", f"bridge_file: no configured mode within {100 * near_rel_tol:g} % of "
                    f"{', '.join(f'{a:.3g}-{b:.3g}' for a, b in gaps)} Hz: "
                    "motion there is judged without a mode shape (the largest sensor amplitude "
                    "as a floor, with a conservative 1-sigma) and named unmodelled"))
    return out
