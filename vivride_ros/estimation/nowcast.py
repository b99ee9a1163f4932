"""The safety path's amplitude of now: each narrow-band component at the newest sample.

The tracker's 90 s Hann window resolves frequencies and classifies VIV, but the amplitude it
reports belongs to the window's centre, half a window (45 s) before the newest sample. The
safety path needs the amplitude *now*, so for every component (tracked mode or a peak of a short
recent window) it fits, per sensor, over a short support of ``cycles`` periods (at least
``min_support_s``, at most ``max_support_s``) the linear least-squares model

``x(tau) = sum_j [(a_j + a'_j tau) cos(w_j tau) + (b_j + b'_j tau) sin(w_j tau)] + d0 + d1 tau``

with ``tau = t - t_end`` (t_end: the newest complete sample). Besides the component itself the
fit holds its neighbours that would otherwise leak into it by more than ``LEAK_TOL_M`` (the
endpoint of such a fit has an abrupt edge, so its sidelobes fall only as ``1 / (df T)``); the
support is lengthened (up to ``max_support_s``) until those are ``RESOLVE_CYCLES`` apart, and a
neighbour still closer is the same motion at this support: it is left in (conservative). The complex
amplitude at the newest sample is ``C0 = (a - i b) e^{-i w t_end}``, its rate of change
``C1 = (a' - i b') e^{-i w t_end}``: an amplitude trend fitted jointly, so the estimate belongs
to ``tau = 0`` (no half-window lag) and is unbiased for a linearly growing envelope. The complex
trend also absorbs a small frequency error (a slow phase rotation) without biasing ``|C0|`` or
the growth rate to first order. This is complex demodulation at the tracked frequency with a
local-linear endpoint filter (Cleveland 1979, Bloomfield 2000 ch. 7), written as one LS fit.

Uncertainty: each estimator is a linear filter ``h`` of the samples, so its variance is
``int S(f) |H(f)|^2 df`` with ``S`` the noise spectrum of the sensor (the long window's Hann
periodogram with the fitted components' peaks removed): the standard deviation reflects the
short support (about ``2 sqrt(2/N_s)`` sigma per quadrature for white noise and ``N_s``
samples, against ``sqrt(2/N)`` for the long window's mean) and every leak through the
sidelobes, of untracked modes, traffic and noise alike. A frequency uncertainty adds
``2 A sigma_f / f`` (displacement = acceleration / w^2).

Per-sensor amplitudes become the antinode amplitude through the same combination as the long
window's (:meth:`~vivride_ros.estimation.tracker.VivTracker.combine_now`, i.e.
:func:`~vivride_ros.estimation.modeshape.modal_fit`: never below the largest sensor amplitude,
conservative when the measured shape contradicts the configured one). The growth rate ``dA/dt``
and its 1-sigma come from a central difference of ``|C0 +- delta C1|`` of the plain least squares
(:func:`~vivride_ros.estimation.growth.growth_terms`), scaled to that amplitude. The
complex trend also measures a frequency error (``C1 ~ i dw C0``); where that is significant, the
displacement conversion uses the refined frequency.

Close modes (:mod:`~vivride_ros.estimation.closemodes`): a peak of the recent window that holds
two adjacent bridge modes is split into them when two tones explain it better than one growing
tone, and two components of different bridge modes closer than ``RESOLVE_CYCLES`` over the
support are fitted jointly (``JOINT_TREND_MIN_CYCLES`` apart, or ``JOINT_MIN_CYCLES`` where one
is steady and fitted with a constant amplitude); closer still, the other's leak bound is in the
1-sigma and :attr:`ComponentNow.unresolved_hz` names it.

References: Cleveland, W. S. (1979), Robust locally weighted regression, JASA 74; Bloomfield, P.
(2000), Fourier Analysis of Time Series, 2nd ed., ch. 7 (complex demodulation).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from vivride_ros.estimation.closemodes import (
    JOINT_MIN_CYCLES,
    JOINT_TREND_MIN_CYCLES,
    common_rows,
    split_peak,
)
from vivride_ros.estimation.detector import (
    clip_spikes,
    HANN3_EFFICIENCY,
    band_bins_n,
    find_peaks,
    frequency_std_hz,
)
from vivride_ros.estimation.guard import (
    GUARD_PEAK_RATIO,
    MAX_GUARD_PEAKS,
    Unmodelled,
    guard_key,
    guard_top_hz,
    is_guard_key,
    steady_envelope,
)
from vivride_ros.estimation.growth import growth_terms, sensor_terms
from vivride_ros.estimation.meansquare import (
    BAND_BINS,
    band_bins,
    band_rows,
    band_squares,
    tone_mismatch_loss,
    truncation_ratio,
)
from vivride_ros.estimation.modeshape import match_mode
from vivride_ros.estimation.onset import GROWTH_SIGMA, ONSET_MAX_AGE_SUPPORTS, onset_fit
from vivride_ros.estimation.saturation import harmonic_order, masked_fit
from vivride_ros.estimation.noise_spectra import (
    NoiseGroup,
    SensorNoise as _SensorNoise,
    estimator_variance,  # noqa: F401 (re-exported: the per-sensor formula)
    estimator_variance_rows,
    reexclude,
    sensors_noise,
    total_variance_rows,
)
from vivride_ros.estimation.peaks import peak_exclusions
from vivride_ros.estimation.spectrum import (
    block_mean_gain,
    hann_interpolate,
    noise_floor_power,
    windowed_rows,
)
from vivride_ros.estimation.tracker import (
    RecentWindow,
    TrackEstimate,
    TrackState,
    VivTracker,
    sensor_shape,
)

#: Neighbours are fitted (not left to leak) when their leak could exceed this, m.
LEAK_TOL_M = 0.001
#: Two tones with amplitude trends need this many cycles between them over the support.
RESOLVE_CYCLES = 2.0
#: At most this many components the hinged fit holds besides its fit's neighbours
#: (:meth:`Nowcaster._onset_neighbours`).
MAX_ONSET_EXTRA = 2
#: The support is lengthened for a neighbour only when its leak could exceed this fraction of
#: the component's smallest limit (smaller leaks are in the 1-sigma; a longer support lags a
#: fast onset).
LENGTHEN_FRACTION = 0.1
#: At most this many neighbours per fit (the strongest leaks).
MAX_NEIGHBOURS = 4
#: A track not seen by the long window for up to this long is still followed, s.
RECENT_TRACK_S = 30.0
#: Supports are rounded up to this grid, s, so that designs are reused.
SUPPORT_GRID_S = 2.5
#: Regressor frequencies are rounded to this grid, Hz, so designs are reused between updates
#: (0.001 Hz drifts 0.06 cycles over 60 s; the complex trend absorbs it).
FREQ_GRID_HZ = 0.001


def leak_bound(cycles: float) -> float:
    """Upper bound of the endpoint trend fit's response to a tone ``cycles`` (frequency offset x
    support) away, per unit amplitude: ~1.4 within a cycle, ``1.2 / cycles`` beyond (measured
    over phases, uniform weights)."""
    return 1.4 if cycles < 1.0 else min(1.4, 1.2 / cycles)


#: A sensor's amplitude of now is carried to the newest sample of all along its fitted trend
#: when its own newest is at most this fraction of the support behind (a block or two).
ALIGN_MAX_SUPPORT = 0.25


@dataclass(frozen=True)
class NowcastParams:
    """Settings of the amplitude of now (defaults documented in the README).

    ``cycles``: support in periods of the component (6: at 0.33 Hz 18 s); ``min_support_s`` /
    ``max_support_s`` its bounds, s; ``peak_window_s``: the recent window searched for components
    the tracker does not follow yet (new, fast-growing, or any during warm-up), s;
    ``min_peak_ratio``: peak power over the median floor of that search; ``max_new``: most such
    untracked components; ``min_fill``: fraction of the support a sensor must hold; ``delta_s``:
    half-step of the central difference for the growth rate, s.
    """

    cycles: float = 6.0
    min_support_s: float = 15.0
    max_support_s: float = 60.0
    peak_window_s: float = 30.0
    min_peak_ratio: float = 10.0
    max_new: int = 3
    min_fill: float = 0.9
    delta_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("cycles", "min_support_s", "max_support_s", "peak_window_s", "min_peak_ratio",
                     "delta_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"NowcastParams.{name}: must be > 0, got {v!r}")
        if self.max_support_s < self.min_support_s:
            raise ValueError("NowcastParams.max_support_s: must be >= min_support_s")
        if not 0 <= self.min_fill <= 1:
            raise ValueError(f"NowcastParams.min_fill: must be in [0, 1], got {self.min_fill!r}")


@dataclass(frozen=True)
class Component:
    """A narrow-band component the safety path follows (set at each full update).

    ``key``: the tracker's track id (> 0), or ``-n`` for the n-th untracked peak of the recent
    window; ``amplitude_hint_m``: its last known amplitude, m (decides which neighbours a fit
    must hold).
    """

    key: int
    frequency_hz: float
    frequency_std_hz: float
    mode_index: int
    tracked: bool
    state: TrackState = TrackState.QUIET
    amplitude_hint_m: float = 0.0
    spectral_amplitude_m: float = 0.0  # the long (or recent) window's peak amplitude
    #: one of two close bridge modes split from one peak of the recent window
    #: (:func:`~vivride_ros.estimation.closemodes.split_peak`): fitted jointly with the other
    #: below RESOLVE_CYCLES
    close_pair: bool = False
    #: of a close pair found steady: a bound of the rate of change of its amplitude, m/s (NaN:
    #: not known, or not steady)
    steady_rate_m_s: float = math.nan


@dataclass(frozen=True)
class ComponentNow:
    """One component's amplitude of now (antinode displacement, zero to peak, m).

    ``time_s`` is the newest sample used; ``support_s`` the fit's support; ``growth_rate_m_s``
    the rate of change of the amplitude at ``time_s``; ``sensor_amplitude_m`` per sensor in
    ``sensor_ids`` order; ``frequency_hz`` refined by the fit where its phase trend says so.
    """

    key: int
    frequency_hz: float
    frequency_std_hz: float
    mode_index: int
    tracked: bool
    state: TrackState
    time_s: float
    amplitude_m: float
    amplitude_std_m: float
    growth_rate_m_s: float
    growth_rate_std_m_s: float
    support_s: float
    sensor_ids: tuple[str, ...] = ()
    sensor_amplitude_m: tuple[float, ...] = ()
    #: other bridge modes closer than RESOLVE_CYCLES over the support, Hz: fitted jointly with
    #: this one, or not resolved (their motion can be in this amplitude; its 1-sigma holds it)
    joint_hz: tuple[float, ...] = ()
    unresolved_hz: tuple[float, ...] = ()
    #: configured bridge modes (of the tracker's modes, Hz) other than this one's, closer than
    #: RESOLVE_CYCLES over the support, that the fit holds no regressor for (no component
    #: follows them yet: a start, after a gap): one tone fitted to them and this one reads
    #: their sum, not this mode's amplitude (:func:`unresolved_modes_hz`; comfort waits for a
    #: support that resolves them, :func:`~vivride_ros.exposure.crossing_motion`)
    unresolved_modes_hz: tuple[float, ...] = ()
    #: the amplitude the closure rule reads and its 1-sigma, m (NaN: ``amplitude_m`` and
    #: ``amplitude_std_m``), for a tracked motion of VIV size: of a young lock-in the hinged
    #: envelope's end (:mod:`~vivride_ros.estimation.onset`), else ``amplitude_m``; the young
    #: tone's frequency 1-sigma is added to it by :func:`~vivride_ros.safety.assess` (from the
    #: growth history's rate, or ``onset_age_s``). The closure takes the larger conservative
    #: amplitude of the two, comfort ``amplitude_m``'s
    amplitude_for_closure_m: float = math.nan
    amplitude_for_closure_std_m: float = math.nan
    #: the hinged envelope's onset, s before ``time_s`` (NaN: no hinge fitted)
    onset_age_s: float = math.nan
    #: sqrt of the mean of A^2 over the support (the ``support_s`` up to ``time_s``), antinode
    #: m, from the power in the component's band (:mod:`~vivride_ros.estimation.meansquare`:
    #: unbiased for a tone, not inflated by the endpoint's extrapolation under buffeting), and
    #: its 1-sigma, m (noise, frequency, mismatch, leak, and the bins' truncation of a line's
    #: tails: :func:`~vivride_ros.estimation.meansquare.truncation_ratio`); NaN where not
    #: measured (a clipped sensor's refit, a fallback, a classified track: judged on its
    #: amplitude of now, its band is not read)
    band_amplitude_m: float = math.nan
    band_amplitude_std_m: float = math.nan
    #: the span the band equivalent is the mean square over, up to ``time_s``, s (NaN:
    #: ``support_s``): while the tracker warms up (a start) or with less data than
    #: ``max_support_s`` (after a gap), all the data since then (:meth:`Nowcaster._start_band`),
    #: so the crossing average covers what there is
    band_support_s: float = math.nan


def unresolved_modes_hz(frequency_hz: float, own_mode: int, modes_hz: Sequence[float],
                        support_s: float, regressors_hz: Sequence[float]) -> tuple[float, ...]:
    """The configured bridge modes (``modes_hz``, Hz; ``own_mode`` the component's index, -1
    for none) a fit of a tone at ``frequency_hz`` over ``support_s`` (s) cannot tell from it:
    fewer than ``RESOLVE_CYCLES`` apart over the support, with no other regressor of the fit
    (``regressors_hz``: its neighbours, Hz) nearer to that mode than to the tone. A fit over a
    support ``T`` responds to a tone ``d`` Hz away by up to :func:`leak_bound` ``(d T)`` (1.4
    within a cycle), so its amplitude holds those modes' motion: at a start, a 15 s fit read
    39.0 +- 0.8 mm at 0.549 Hz where the true envelopes were 17.3 mm at 0.496 Hz and 22.8 mm
    at 0.557 Hz (bench_decision's 10 mm buffeting stream, seed 12, 22 s)."""
    out = []
    for j, fm in enumerate(modes_hz):
        d = abs(fm - frequency_hz)
        if j == own_mode or d * support_s >= RESOLVE_CYCLES:
            continue
        if any(abs(r - fm) < d for r in regressors_hz):
            continue  # (a neighbour's regressor holds that mode)
        out.append(float(fm))
    return tuple(out)


@dataclass(frozen=True)
class CloseModes:
    """The other bridge modes closer than ``RESOLVE_CYCLES`` over a fit's support (Hz): fitted
    jointly with it (``joint_hz``; those in ``steady``, their places among the design's
    regressors, with constant amplitudes), or too close for that (``unresolved_hz``). Their
    motion can be in the amplitude up to ``leak_m`` (root-sum-square, m: an unresolved one's
    leak, a steady one's possible change over the support), which the 1-sigma then holds."""

    joint_hz: tuple[float, ...] = ()
    unresolved_hz: tuple[float, ...] = ()
    leak_m: float = 0.0
    steady: frozenset[int] = frozenset()


def _close_modes(comps: Sequence[Component], i: int, support_s: float,
                 neighbours: Sequence[int], unresolved: Sequence[tuple[int, float]]) -> CloseModes:
    """The :class:`CloseModes` of component ``i``'s fit: its neighbours of another bridge mode
    closer than ``RESOLVE_CYCLES`` over ``support_s``, and the ``unresolved`` ones (index, leak
    m) of :meth:`Nowcaster._support_and_neighbours`.

    A close neighbour whose amplitude the recent window found steady
    (``Component.steady_rate_m_s`` finite) is fitted with a constant amplitude: a second
    trend is what makes two tones less than 2 cycles apart nearly collinear (at 0.8 cycles
    the joint fit's 1-sigma is ~4 times a lone tone's with it, ~1.4 times without). Its
    change over the support at that rate, through the fit's leak bound, goes into ``leak_m``.
    """
    c = comps[i]
    regs = [comps[j] for j in (i, *neighbours)]

    def close(a: Component, b: Component) -> bool:  # two bridge modes under RESOLVE_CYCLES
        return (a.mode_index >= 0 and b.mode_index >= 0 and a.mode_index != b.mode_index
                and abs(a.frequency_hz - b.frequency_hz) * support_s < RESOLVE_CYCLES)

    joint = [o.frequency_hz for o in regs[1:] if close(c, o)]
    steady, leaks2 = set(), [leak * leak for _, leak in unresolved]
    for place, o in enumerate(regs[1:], start=1):
        if math.isfinite(o.steady_rate_m_s) and any(close(o, r) for r in regs if r is not o):
            steady.add(place)
            d = abs(o.frequency_hz - c.frequency_hz)
            change = (leak_bound(d * support_s) * o.steady_rate_m_s * support_s
                      * (o.frequency_hz / c.frequency_hz) ** 2)
            leaks2.append(change * change)
    if not joint and not unresolved and not steady:
        return CloseModes()
    return CloseModes(tuple(joint), tuple(comps[j].frequency_hz for j, _ in unresolved),
                      math.sqrt(sum(leaks2)), frozenset(steady))


@dataclass
class _Fit:
    """The estimator of one component: rows a0, b0, a1, b1 over the newest ``n`` samples."""

    comp: int
    n: int
    fsd: float
    support_s: float
    rows: np.ndarray  # (4, n)
    var: dict[str, np.ndarray] = field(default_factory=dict)  # sensor -> variance of each row
    regressor_hz: float = math.nan  # the frequency the design fits for the component
    close: CloseModes = field(default_factory=lambda: CloseModes())
    omegas: tuple[float, ...] = ()  # the design's regressors, rad/s (a clipped sensor's refit)
    design: _Design | None = None  # the design these rows are of (its band rows, matrices)
    #: the sensors' variances stacked in one order (sensors, 4), by sensor ids: the same sensors
    #: repeat between the safety steps (rebuilt with the fit at every refresh)
    var_rows: dict[tuple[str, ...], np.ndarray] = field(default_factory=dict)
    #: the band estimator's (rows, noise ratio, bins) (:meth:`Nowcaster._band_rows`), once known
    band: tuple[np.ndarray, float, tuple[int, ...]] | None = None
    #: the hinged fit's regressors, rad/s (``omegas`` and :meth:`Nowcaster._onset_neighbours`';
    #: empty: ``omegas``)
    onset_omegas: tuple[float, ...] = ()

    def stacked_var(self, sids: tuple[str, ...]) -> np.ndarray:
        """``var`` of the sensors ``sids`` as rows (sensors, 4), kept for the next steps."""
        got = self.var_rows.get(sids)
        if got is None:
            if len(self.var_rows) > 8:
                self.var_rows.clear()
            got = self.var_rows[sids] = np.stack([self.var[sid] for sid in sids])
        return got


#: At most this many designs keep full matrices (:attr:`_Design.matrices`, for the onset
#: refits: ``n x (4 k + 2)`` floats each, ~0.2 MB at 60 s x 20 Hz and five regressors) ...
MAX_DESIGN_MATRICES = 32
#: ... each at most this many (its own regressors, and with other modes' beside them:
#: :meth:`Nowcaster._onset_neighbours`)
MAX_ONSET_DESIGNS = 3

#: At most this many start bands are cached (:meth:`Nowcaster._band_rows` over all the data
#: since a start: ``2 (2 k + 1) x n`` floats each, the span fixed between refreshes).
MAX_START_BANDS = 16


@dataclass
class _Design:
    """One tone-with-trend design (key: samples, rate, support, regressors, steady ones) and
    everything derived from it alone or from it and the noise spectra: the estimator rows of
    its first regressor (:func:`_design`), their response power per grid, their noise
    variances, the band estimator per set of bins, and (on demand, bounded) the hinged fits'
    full matrices per set of regressors."""

    rows: np.ndarray
    h2: dict[int, np.ndarray] = field(default_factory=dict)  # grid length -> |H|^2
    #: (noise group, spectra version) -> h2 @ the group's raw spectra (rows, sensors)
    var: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    var_handled: dict[tuple, np.ndarray] = field(default_factory=dict)  # ... less handled peaks
    #: band bins -> (the band estimator's rows, the ratio of its centre bin's noise 1-sigma to
    #: the amplitude of now's) (:meth:`Nowcaster._band_rows`)
    bands: dict[tuple[int, ...], tuple[np.ndarray, float]] = field(default_factory=dict)
    #: the hinged fit's regressors -> its :func:`design_matrix` and noise ratio
    #: (:meth:`Nowcaster._onset_design`; empty until an onset refit needs one)
    matrices: dict[tuple[float, ...], tuple[np.ndarray, np.ndarray]] = field(
        default_factory=dict)


#: The noise spectra are recomputed every this many full updates (they change slowly: 1 min),
#: at the updates whose index (:meth:`Nowcaster.refresh`'s ``update_index``: the update time on
#: the step grid over the update period) is a multiple of it. At the same updates the hysteresis
#: of the regressor frequencies, supports and neighbours starts afresh, so that everything the
#: nowcast holds is a function of the data and of the refreshes since the last such update:
#: a replay started a few minutes earlier (a catalogue slice's warm-up) holds the same state.
NOISE_EVERY = 12
#: The recent window is searched for untracked peaks at the updates whose index is a multiple
#: of this (and at every one while warming up).
SEARCH_EVERY = 3
#: A regressor off the tone by ``c`` cycles over the support loses up to ``MISMATCH_LOSS c^2`` of
#: the amplitude (measured over phases: 0.9 % at 0.05, 3.4 % at 0.1, 12 % at 0.2 cycles); this
#: model error, for the offset in use plus the frequency's 1-sigma, is added to the 1-sigma.
MISMATCH_LOSS = 3.4
#: A regressor frequency is kept while the component stays within this many cycles of it over
#: the support (0.14 % amplitude), so designs are reused between updates ...
STICKY_CYCLES = 0.02
#: ... and up to this many (<= 8 % of a small amplitude, carried in its 1-sigma) for a component
#: below ``MINOR_FRACTION`` of its smallest limit: buffeting peaks wander and would otherwise
#: need a new design at every update.
LOOSE_CYCLES = 0.15
MINOR_FRACTION = 0.2
#: The fit's phase trend refines the frequency only within this many cycles over the support
#: (the mismatch loss there is <= 8 %, and is added to the 1-sigma).
REFINE_CYCLES = 0.15


@dataclass(frozen=True)
class RecentSpectrum:
    """The Hann power spectra of recent windows summed over the sensors of the most common
    (length, rate) (:func:`recent_spectrum`): ``total`` (one-sided bins, (m/s^2)^2), the
    windows' ``n`` samples at ``fsd`` Hz, over ``sensors`` sensors."""

    total: np.ndarray
    n: int
    fsd: float
    sensors: int


def recent_spectrum(windows: Sequence[RecentWindow]) -> RecentSpectrum | None:
    """The summed Hann spectrum of ``windows`` that :func:`recent_peaks` searches (None for no
    windows): one stacked rfft, shared by the searches of one refresh (the band, the guard
    band)."""
    if not windows:
        return None
    groups: dict[tuple[int, float], list[RecentWindow]] = {}
    for w in windows:
        groups.setdefault((len(w.x), w.fsd), []).append(w)
    (n, fsd), ws = max(groups.items(), key=lambda kv: (len(kv[1]), kv[0][0]))
    rows, scale = windowed_rows(np.stack([w.x for w in ws]))
    spec = np.fft.rfft(rows, axis=1) * scale
    return RecentSpectrum((spec.real**2 + spec.imag**2).sum(axis=0), n, fsd, len(ws))


def recent_peaks(windows: Sequence[RecentWindow] | RecentSpectrum | None,
                 band_hz: tuple[float, float], max_peaks: int,
                 min_ratio: float) -> list[tuple[float, float, float]]:
    """Spectral peaks of recent windows: ``(frequency_hz, frequency_std_hz, amplitude_m)``,
    strongest first (amplitude: the rms over the sensors of their displacement amplitudes, a
    rough hint). ``windows``: the windows, or their :func:`recent_spectrum`.

    Hann spectra summed over the sensors of the most common (length, rate), peak picking as the
    tracker's (:func:`~vivride_ros.estimation.detector.find_peaks`), Hann 3-point interpolation
    (Grandke 1983) and the Cramer-Rao-form frequency uncertainty of the window's length.
    """
    sp = (windows if windows is None or isinstance(windows, RecentSpectrum)
          else recent_spectrum(windows))
    if sp is None:
        return []
    total, n, fsd = sp.total, sp.n, sp.fsd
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
        amp_m = amp / math.sqrt(sp.sensors) / (2 * math.pi * f) ** 2 if f > 0 else 0.0
        out.append((f, frequency_std_hz(snr, n / fsd, HANN3_EFFICIENCY), amp_m))
    return out


@dataclass(frozen=True)
class SensorRows:
    """Equal-length sample rows of several sensors (:meth:`Nowcaster.estimate`'s despiked
    tails at one rate): ``x`` (sensors, n), ``row`` sensor id -> its row."""

    x: np.ndarray
    row: dict[str, int]

    @classmethod
    def of(cls, sids: Sequence[str], x: np.ndarray) -> SensorRows:
        """The rows ``x`` of the sensors ``sids``, in that order."""
        return cls(x, {sid: i for i, sid in enumerate(sids)})

    def tail(self, sid: str, n: int) -> np.ndarray:
        """The newest ``n`` samples of sensor ``sid``'s row (a view)."""
        return self.x[self.row[sid], self.x.shape[1] - n:]

    def take(self, sids: Sequence[str], n: int) -> np.ndarray | None:
        """The newest ``n`` samples of the sensors ``sids`` as a new C-ordered array (sensors,
        n), one indexing instead of one slice per sensor: the same values as
        ``np.stack([tail(s, n) for s in sids])``; None if a sensor has no row here."""
        try:
            idx = [self.row[sid] for sid in sids]
        except KeyError:
            return None
        start = self.x.shape[1] - n
        if idx == list(range(len(self.row))):  # (every row, in order: one contiguous copy)
            return self.x[:, start:].copy()
        return self.x[idx, start:]


def _despike(x: np.ndarray) -> np.ndarray:
    """Rows of ``x`` with isolated spikes clipped (:func:`~vivride_ros.estimation.detector.
    clip_spikes`, 10 robust sigmas of the row itself, so a growing tone is never clipped by an
    older, quieter scale). Only rows with a sample beyond 6 standard deviations are examined:
    a sinusoid peaks at 1.4, Gaussian noise over 10^4 samples at ~4."""
    mean = x.mean(axis=1, keepdims=True)  # (std's own mean: the same sum and division)
    dev = np.abs(x - mean).max(axis=1)
    bad = np.flatnonzero(dev > 6.0 * x.std(axis=1, mean=mean))
    if bad.size:
        x = x.copy()
        for r in bad:
            x[r], _ = clip_spikes(x[r])
    return x


def response_power(rows: np.ndarray, n_grid: int) -> np.ndarray:
    """``|H(f_k)|^2`` of each row (a linear estimator ``row @ x``) on the ``n_grid`` rfft grid."""
    return np.abs(np.fft.rfft(rows, n=n_grid, axis=1)) ** 2


def design_matrix(n: int, fsd: float, omegas: tuple[float, ...], support_s: float,
                  steady: frozenset[int] = frozenset()) -> np.ndarray:
    """The tone-with-trend design over the newest ``n`` samples at ``fsd`` (columns: per
    regressor ``cos, sin, u cos, u sin``, then ``1, u``; ``u = tau / support_s``, ``tau = 0`` at
    the newest sample); the regressors whose index is in ``steady`` (neighbours, >= 1) have
    constant amplitudes (no trend columns)."""
    tau = (np.arange(n) - (n - 1)) / fsd
    u = tau / support_s
    k = len(omegas)
    d = np.empty((n, 4 * k + 2))
    for m, w in enumerate(omegas):
        c, s = np.cos(w * tau), np.sin(w * tau)
        d[:, 4 * m], d[:, 4 * m + 1], d[:, 4 * m + 2], d[:, 4 * m + 3] = c, s, u * c, u * s
    d[:, -2], d[:, -1] = 1.0, u
    if steady:  # (the columns of the neighbours fitted with constant amplitudes dropped)
        d = d[:, [col for col in range(4 * k + 2)
                  if col >= 4 * k or col % 4 < 2 or (col // 4) not in steady]]
    return d


def _design(n: int, fsd: float, omegas: tuple[float, ...], support_s: float,
            steady: frozenset[int] = frozenset()) -> np.ndarray:
    """Estimator rows (a0, b0, a1, b1; per s for the trend) of the first regressor of the
    tone-with-trend design (:func:`design_matrix`) over the newest ``n`` samples at ``fsd``;
    the regressors whose index is in ``steady`` (neighbours, >= 1) have constant amplitudes
    (no trend columns).

    Normal equations with a Cholesky factor: the trend columns are scaled to ``tau / T`` and the
    regressors are ``RESOLVE_CYCLES`` apart (close modes: ``JOINT_MIN_CYCLES``, a steady
    neighbour's trend dropped), so ``D^T D`` is well conditioned.
    """
    d = design_matrix(n, fsd, omegas, support_s, steady)
    g = d.T @ d
    e = np.zeros((g.shape[0], 4))
    e[:4, :4] = np.eye(4)
    try:
        l_ = np.linalg.cholesky(g)
        sel = np.linalg.solve(l_.T, np.linalg.solve(l_, e))
    except np.linalg.LinAlgError:
        sel = np.linalg.lstsq(g, e, rcond=None)[0]
    out = (d @ sel).T  # rows of (D^T D)^-1 D^T for the first regressor
    out[2:] /= support_s
    return np.ascontiguousarray(out)


class Nowcaster:
    """Follows the narrow-band components and estimates their amplitude of now.

    :meth:`refresh` (at every full update, after :meth:`VivTracker.update`) sets the components
    (tracked peaks plus untracked peaks of the recent window) and one fit per component (designs
    and their noise variances are reused while the frequencies stay put; the sensors' noise
    spectra are refreshed every ``NOISE_EVERY`` updates); :meth:`estimate` (cheap: one small
    matrix product per component) fits the newest samples.

    Given the pipeline's ``update_index``, nothing here counts from a start: the cadences are
    multiples of that index, the plan's hysteresis starts afresh at every ``NOISE_EVERY``-th
    update and the caches are keyed on all their value depends on, so a replay started a few
    minutes earlier holds the same state (:meth:`snapshot`) from then on, given the same tracks.
    """

    def __init__(self, tracker: VivTracker, params: NowcastParams | None = None,
                 limit_m: Callable[[float], float] | None = None) -> None:
        self.tracker = tracker
        self.params = params or NowcastParams()
        #: the smallest amplitude that matters at a frequency (m): the safety path's limits;
        #: default the closure amplitude 0.04/f
        self.limit_m = limit_m or (lambda f: 0.04 / f)
        self.components: list[Component] = []
        self._fits: list[_Fit] = []
        self._noise: dict[str, _SensorNoise] = {}
        self._noise_groups: list[NoiseGroup] = []  # the same spectra stacked by (n, fsd)
        self._noise_version = 0  # bumped whenever a spectrum or its excluded peaks change
        self._raw_version = 0  # bumped when the spectra are recomputed
        self._refreshes = 0
        self._index: int | None = None  # the update index of the last refresh
        self._track_ids: tuple[int, ...] = ()  # the tracks of the last refresh
        self._noise_keys: dict[int, float] = {}  # component key -> frequency its peak is out at
        self._noise_df = 1.0  # bin width of the noise spectra, Hz
        self._shapes: dict[tuple[int, tuple[str, ...]], np.ndarray | None] = {}
        #: (n, fsd, support, regressors rad/s, steady) -> the design and what derives from it
        self._designs: dict[tuple, _Design] = {}
        self._with_matrix: list[_Design] = []  # the designs that hold a matrix (bounded)
        self._last: dict[int, float] = {}  # key -> last amplitude of now
        self._refined: dict[int, tuple[float, float]] = {}  # key -> frequency refined by the fit
        self._sticky: dict[int, float] = {}  # key -> regressor frequency in use
        self._gains: dict[tuple[float, float, int], float] = {}
        self._windows: tuple[float, list[RecentWindow]] = (math.nan, [])
        #: the span of the band equivalents while warming up or after a gap (all the data), s;
        #: NaN: each fit's own support (:meth:`_start_band`)
        self._start_band_s = math.nan
        #: start bands (:meth:`_band_rows` over ``n`` samples): key -> (rows, noise ratio)
        self._start_bands: dict[tuple, tuple[np.ndarray, float]] = {}
        self._skip: frozenset[int] = frozenset()
        self._neighbours: dict[int, frozenset[int]] = {}
        self._sticky_nb: dict[int, float] = {}
        self._supports: dict[int, float] = {}
        self._plan_sig: tuple = ()
        self._plan_supports: dict[int, tuple[float, list[int], list[int],
                                             list[tuple[int, float]]]] = {}
        #: key -> key of the stronger component it cannot be told apart from (not estimated)
        self.merged: dict[int, int] = {}

    # -- refresh (full update) ------------------------------------------------------------------
    def refresh(self, tracks: Sequence[TrackEstimate], now_s: float, warming_up: bool,
                skip: Collection[int] = (), update_index: int | None = None,
                unmodelled: Sequence[Unmodelled] = ()) -> None:
        """Set the components from the tracker's ``tracks`` (seen within ``RECENT_TRACK_S`` or
        active), its guard-band motion (``unmodelled`` not ``in_band``: keys of
        :func:`~vivride_ros.estimation.guard.guard_key`, no mode) and the untracked peaks of the
        recent window (all available data while ``warming_up``, the guard band too). Components
        whose key is in ``skip`` are followed (as neighbours) but not fitted until the next
        refresh.

        ``update_index``: the update's absolute index on the step grid
        (:func:`~vivride_ros.pipeline.update_index`); the cadences (``SEARCH_EVERY``,
        ``NOISE_EVERY``) are its multiples, so they do not depend on where a replay started.
        None: the refreshes are counted from this nowcaster's start."""
        p = self.params
        idx = self._refreshes if update_index is None else int(update_index)
        self._index = idx
        self._track_ids = tuple(t.track_id for t in tracks)
        if idx % NOISE_EVERY == 0:
            self._forget_hysteresis()
        tp = self.tracker.params
        band = (tp.band_lo_hz, tp.band_hi_hz)
        self._skip = frozenset(skip)
        comps: list[Component] = []
        for t in tracks:
            # a fast-growing tone can leave the long window's peak list for an update or two
            # (its spectrum smears): tracks stay components for RECENT_TRACK_S
            if t.state != TrackState.QUIET or t.last_seen_s >= now_s - RECENT_TRACK_S:
                hint = max(t.amplitude_m, self._last.get(t.track_id, 0.0))
                f, f_std = t.frequency_hz, t.frequency_std_hz
                ref = self._refined.get(t.track_id)
                if (ref is not None and abs(ref[0] - f) > 2.0 * math.hypot(ref[1], f_std)
                        and abs(ref[0] - f) <= 1.0 / tp.window_s):
                    f, f_std = ref  # the long window lags a fast change (a new, growing tone)
                comps.append(Component(t.track_id, f, f_std, t.bridge_mode_index, True, t.state,
                                       hint, t.amplitude_m))
        for u in unmodelled:  # beyond the band: judged like any component, with no mode
            if not u.in_band:
                comps.append(Component(u.key, u.frequency_hz, u.frequency_std_hz, u.mode_index,
                                       False,
                                       TrackState.QUIET, max(u.amplitude_m,
                                                             self._last.get(u.key, 0.0)),
                                       u.amplitude_m))
        # in frequency order, not the tracker's (its ids count from a replay's start): the fits'
        # regressors and ties are ordered alike in every replay that holds the same tracks
        comps.sort(key=lambda c: (c.frequency_hz, c.key))
        seen_s, seen = self.tracker.last_windows
        long_windows = ([v for w in seen if len((v := w.valid()).x) >= 8] if seen_s == now_s
                        else self.tracker.recent_windows(tp.window_s, now_s))
        self._windows = (now_s, long_windows)
        span = max((len(w.x) / w.fsd for w in long_windows), default=0.0)
        peak_s = min(span, tp.window_s) if warming_up else min(span, p.peak_window_s)
        # the tracker finds new peaks at every update; the recent window (for what it misses:
        # a tone too new for the long window) is searched at every third one, and at every one
        # while warming up
        search = warming_up or idx % SEARCH_EVERY == 0
        if not search:
            comps += [c for c in self.components if not c.tracked and not is_guard_key(c.key)
                      and not any(abs(c.frequency_hz - o.frequency_hz) <= 1.0 / max(peak_s, 1.0)
                                  for o in comps)]
        elif peak_s >= p.min_support_s:
            recent = [w.tail(peak_s) for w in long_windows if len(w.x) / w.fsd >= 0.99 * peak_s]
            new = 0
            spectrum = recent_spectrum(recent)  # (one rfft for the band and the guard band)
            peaks = recent_peaks(spectrum, band, tp.max_tracks, p.min_peak_ratio)
            for f, f_std, amp, same_hz, pair, rate in self._split_close(long_windows, peaks,
                                                                        peak_s):
                known = [k for k, c in enumerate(comps) if abs(f - c.frequency_hz) <= same_hz]
                if known:  # a tracked mode the recent window finds one of a close pair
                    k = known[0]  # (after a start or a gap, while the supports are short)
                    if warming_up and pair and not comps[k].close_pair:
                        comps[k] = replace(comps[k], close_pair=True, steady_rate_m_s=rate)
                    continue
                new += 1
                comps.append(Component(-new, f, f_std, match_mode(f, self.tracker.modes,
                                                                  tp.mode_match_rel_tol),
                                       False, TrackState.QUIET, amp, amp, pair, rate))
                if new >= p.max_new:
                    break
            if warming_up and recent:  # the guard band too: the tracker's is not searched yet
                comps += self._guard_components(recent, comps, peak_s, spectrum)
        self.components = comps
        keys = frozenset(c.key for c in comps)
        sids = {w.sid for w in long_windows if len(w.x) >= 16}
        stale_noise = (idx % NOISE_EVERY == 0 or warming_up or sids != set(self._noise))
        self._refreshes += 1
        moved = [c for c in comps if abs(self._noise_keys.get(c.key, -1.0) - c.frequency_hz)
                 > self._noise_df]
        if not stale_noise and moved:  # a new component, or one whose peak has moved
            self._noise_keys = {**self._noise_keys, **{c.key: c.frequency_hz for c in moved}}
            # (the spectra themselves, ``raw``, are unchanged)
            reexclude(self._noise_groups, self._noise, self._noise_keys)
            self._noise_version += 1  # the variances less the handled peaks change with them
        if stale_noise:  # one stacked periodogram per window length and rate
            last = {w.sid: w for w in long_windows if len(w.x) >= 16}  # (a sensor's last one)
            self._noise, self._noise_groups = sensors_noise(
                [(sid, w.x, w.fsd) for sid, w in last.items()],
                {c.key: c.frequency_hz for c in comps})
            self._noise_version += 1
            self._raw_version += 1
            self._noise_keys = {c.key: c.frequency_hz for c in comps}
            self._noise_df = min((sn.fsd / sn.n for sn in self._noise.values()), default=1.0)
        self._refined = {k: v for k, v in self._refined.items() if k in keys}
        # the hints' memory: the live tracks' last amplitudes of now (a track may be a component
        # again while it lives) and the components'; a dropped track's id never comes back.
        # (Before, pruned only once it held more than 64 keys: a count since the start, so a
        # replay begun later dropped a live track's hint at another update, issue 22.)
        live = keys | set(self._track_ids)
        self._last = {k: v for k, v in self._last.items() if k in live}
        self._plan(span, warming_up)

    def _guard_components(self, recent: Sequence[RecentWindow], comps: Sequence[Component],
                          peak_s: float, spectrum: RecentSpectrum | None = None
                          ) -> list[Component]:
        """Untracked components beyond the estimator band in the ``recent`` windows (warm-up:
        the tracker's guard band needs a full window), keyed by frequency
        (:func:`~vivride_ros.estimation.guard.guard_key`), none near a component already held,
        each with a steady envelope at some sensor (not a heavy vehicle's burst)."""
        tp = self.tracker.params
        fsd = min(w.fsd for w in recent)
        top = guard_top_hz(tp.guard_hi_hz, fsd)
        if not top > tp.band_hi_hz:
            return []
        out: list[Component] = []
        for f, f_std, amp in recent_peaks(spectrum or recent, (tp.band_hi_hz, top),
                                          MAX_GUARD_PEAKS, GUARD_PEAK_RATIO):
            if any(abs(f - c.frequency_hz) <= 1.0 / peak_s for c in (*comps, *out)):
                continue
            if not steady_envelope([w.x for w in recent if w.fsd == fsd], fsd, f):
                continue  # a heavy vehicle's burst, not a tone
            out.append(Component(guard_key(f), f, f_std, -1, False, TrackState.QUIET, amp, amp))
        return out

    def _split_close(self, windows: Sequence[RecentWindow],
                     peaks: Sequence[tuple[float, float, float]], peak_s: float
                     ) -> list[tuple[float, float, float, float, bool, float]]:
        """The recent window's ``peaks``, each strong one (amplitude hint at least
        ``MINOR_FRACTION`` of its smallest limit) that holds two adjacent bridge modes split
        into those two (:func:`~vivride_ros.estimation.closemodes.split_peak` over the newest
        ``peak_s`` of ``windows``, every sensor that holds 90 % of it), strongest peak first:
        ``(frequency_hz, frequency_std_hz, amplitude_m, same_hz, close_pair,
        steady_rate_m_s)``, ``same_hz`` the distance within which a known component is the same
        one (``1 / peak_s``, the search window's resolution; for a split tone, less than half
        the pair's separation), the last two as :class:`Component`'s."""
        out: list[tuple[float, float, float, float, bool, float]] = []
        rows: tuple[np.ndarray, float] | None = None
        recent = [w.tail(peak_s) for w in windows if len(w.x) / w.fsd >= 0.9 * peak_s]
        modes_hz = [m.frequency_hz for m in self.tracker.modes]
        for f, f_std, amp in peaks:
            if any(abs(f - o[0]) <= o[3] for o in out if o[3] < 1.0 / peak_s):
                continue  # a part of a peak already split
            sp = None
            if recent and len(modes_hz) >= 2 and amp >= MINOR_FRACTION * self.limit_m(f):
                rows = rows or common_rows(recent)
                sp = split_peak(rows[0], rows[1], f, modes_hz,
                                self.tracker.params.mode_match_rel_tol)
            if sp is None:
                out.append((f, f_std, amp, 1.0 / peak_s, False, math.nan))
                continue
            same = min(1.0 / peak_s, 0.45 * (sp.frequency_hz[1] - sp.frequency_hz[0]))
            rates = sp.rate_m_s if sp.steady else (math.nan, math.nan)
            out.extend((fk, sk, ak, same, True, rk) for fk, sk, ak, rk in zip(
                sp.frequency_hz, sp.frequency_std_hz, sp.amplitude_m, rates))
        return out

    def _forget_hysteresis(self) -> None:
        """Start the hysteresis of the plan afresh: the regressor frequencies kept while a
        component stays within ``STICKY_CYCLES`` / ``LOOSE_CYCLES`` of them, the supports kept a
        little longer than needed, the neighbours kept down to half the tolerance, and the last
        plan's supports (caches whose reuse could otherwise carry an arbitrarily old choice)."""
        self._sticky = {}
        self._sticky_nb = {}
        self._supports = {}
        self._neighbours = {}
        self._plan_sig = ()
        self._plan_supports = {}

    def snapshot(self) -> tuple:
        """The state that later refreshes and estimates depend on besides the data, with the
        tracker's ids replaced by their rank among the ``components`` (ids count from a
        replay's start): the components, the fits (support, samples, regressor frequency),
        the hysteresis, the last amplitudes and refined frequencies, the components merged,
        and the update index's phase modulo the cadences. Two nowcasters with equal snapshots
        at the same update over the same data go on equally."""
        rank = {c.key: (0, i) for i, c in enumerate(self.components)}
        for i, key in enumerate(sorted(set(self._track_ids) - set(rank))):
            rank[key] = (2, i)  # a track that is no component now (it may come back)

        def k(key: int) -> tuple[int, int]:  # an untracked key (< 0) is its own name
            return rank.get(key, (1, key))

        def live(key: int) -> bool:  # a dropped track's id never comes back
            return key < 0 or key in rank

        def items(d: dict) -> tuple:
            return tuple(sorted((k(key), v) for key, v in d.items() if live(key)))

        comps = tuple((k(c.key), c.tracked, int(c.state), c.mode_index, float(c.frequency_hz),
                       float(c.frequency_std_hz), float(c.amplitude_hint_m), c.close_pair,
                       float(c.steady_rate_m_s)) for c in self.components)
        fits = tuple((k(self.components[f.comp].key), f.n, f.fsd, f.support_s, f.regressor_hz,
                      tuple(sorted(f.close.steady))) for f in self._fits)
        phase = None if self._index is None else self._index % math.lcm(NOISE_EVERY, SEARCH_EVERY)
        return (phase, comps, fits, items(self._sticky), items(self._sticky_nb),
                items(self._supports),
                tuple(sorted((k(key), tuple(sorted(k(x) for x in v)))
                             for key, v in self._neighbours.items() if live(key))),
                tuple(sorted((k(key), v) for key, v in self._last.items() if key in rank
                             and key > 0)),  # read for the tracks' hints only
                items(self._refined),
                tuple(sorted((k(a), k(b)) for a, b in self.merged.items())))

    def choices(self) -> tuple:
        """The plan's choices of :meth:`snapshot` without the estimates' floats: the update
        index's phase, the components (rank, tracked, state, mode), the fits (support, samples,
        regressor frequency), the hysteresis (regressor frequencies, supports, neighbours kept)
        and the components merged. It decides which components are estimated at which
        frequency and support (and so which ones the safety steps watch); the catalogue's
        stitch compares it between two runs."""
        phase, comps, fits, sticky, sticky_nb, supports, neighbours, _, _, merged = self.snapshot()
        return (phase, tuple(c[:4] for c in comps), fits, sticky, sticky_nb, supports, neighbours,
                merged)

    def _regressor_hz(self, c: Component, support_s: float) -> float:
        """The frequency the design uses for ``c``: the previous one while within
        ``STICKY_CYCLES`` (``LOOSE_CYCLES`` for a minor component) over the support, so designs
        are reused; else ``c``'s."""
        old = self._sticky.get(c.key)
        minor = c.amplitude_hint_m < MINOR_FRACTION * self.limit_m(c.frequency_hz)
        tol = LOOSE_CYCLES if minor else STICKY_CYCLES
        if old is not None and abs(old - c.frequency_hz) * support_s <= tol:
            return old
        self._sticky[c.key] = c.frequency_hz
        return c.frequency_hz

    def _distinct_modes(self, i: int, j: int) -> bool:
        """Are components ``i`` and ``j`` matched to two different bridge modes?"""
        a, b = self.components[i].mode_index, self.components[j].mode_index
        return a >= 0 and b >= 0 and a != b

    def _neighbour_hz(self, c: Component, support_s: float) -> float:
        """The frequency a design uses for ``c`` as a neighbour: sticky within ``LOOSE_CYCLES``
        (a neighbour's mismatch only leaks a few % of its own amplitude, itself bounded by the
        leak that made it a neighbour)."""
        old = self._sticky_nb.get(c.key)
        if old is not None and abs(old - c.frequency_hz) * support_s <= LOOSE_CYCLES:
            return old
        self._sticky_nb[c.key] = c.frequency_hz
        return c.frequency_hz

    def _plan(self, span_s: float, warming_up: bool = False) -> None:
        """One fit per component and rate: support, neighbours, estimator rows, their noise
        variance per sensor. While less data than a support is available (warm-up, after a
        gap), the support shrinks to the data, down to ``min_support_s``; while warming up or
        with less data than ``max_support_s``, the band equivalents span all the data
        (:meth:`_start_band`)."""
        p = self.params
        comps = self.components
        self._fits = []
        self.merged = {}
        self._start_band_s = math.nan
        if not comps or span_s < p.min_support_s:
            return
        avail = max(math.floor(span_s / SUPPORT_GRID_S + 1e-9) * SUPPORT_GRID_S, p.min_support_s)
        rates = sorted({sn.fsd for sn in self._noise.values()})
        if len(self._designs) > 256:
            self._designs.clear()
        if len(self._sticky) > 64 or len(self._neighbours) > 64 or len(self._supports) > 64:
            live = {c.key for c in comps}
            self._sticky = {k: v for k, v in self._sticky.items() if k in live}
            self._neighbours = {k: v for k, v in self._neighbours.items() if k in live}
            self._sticky_nb = {k: v for k, v in self._sticky_nb.items() if k in live}
            self._supports = {k: v for k, v in self._supports.items() if k in live}
        planned = [i for i in range(len(comps)) if comps[i].key not in self._skip]
        t_max = min(avail, p.max_support_s)
        # The supports and neighbours follow from the frequencies and sizes; while those stay
        # put (frequencies within 0.002 Hz, sizes within ~25 %), the last plan's are reused.
        sig = (t_max, tuple((c.key, c.mode_index, round(c.frequency_hz / 0.002),
                             round(4 * math.log(c.amplitude_hint_m + 1e-4)),
                             c.key in self._skip, c.close_pair,
                             math.isfinite(c.steady_rate_m_s)) for c in comps))
        if sig == self._plan_sig:
            supports = {i: self._plan_supports[comps[i].key] for i in planned}
        else:
            arrays = self._component_arrays()
            supports = {i: self._support_and_neighbours(i, t_max, arrays) for i in planned}
            self._plan_sig = sig
            self._plan_supports = {comps[i].key: v for i, v in supports.items()}
        hz = {i: self._regressor_hz(comps[i], t) for i, (t, _, _, _) in supports.items()}
        # Of two components one support cannot tell apart, the one with the weaker spectral peak
        # is the same motion as the stronger: it is not estimated (nor judged) on its own, so
        # the motion is not judged at a side peak's frequency too. Two bridge modes are told
        # apart by a longer support; while the data are too short for it (a start, after a gap:
        # ``t_max`` below ``max_support_s``), they are one motion too, or the weaker one's fit
        # would report the stronger's motion at its own frequency (issue 20, item 9: "0.375 Hz,
        # 0.229 m" after a gap for a true 0.328 Hz, 0.20 m).
        short = t_max < p.max_support_s
        if short or warming_up:
            self._start_band_s = avail
        self.merged = {}
        for i, (t, _, absorbed, _) in supports.items():
            f_i = comps[i].frequency_hz
            same = [j for j in absorbed if abs(comps[j].frequency_hz - f_i) * t < RESOLVE_CYCLES
                    and (not self._distinct_modes(i, j) or (
                        short and not (comps[i].close_pair and comps[j].close_pair)
                        and abs(comps[j].frequency_hz - f_i) * p.max_support_s
                        >= RESOLVE_CYCLES))]
            stronger = [j for j in same if (comps[j].spectral_amplitude_m, -j)
                        > (comps[i].spectral_amplitude_m, -i)]
            if stronger:
                j = max(stronger, key=lambda j: comps[j].spectral_amplitude_m)
                self.merged[comps[i].key] = comps[j].key
        for i, (t, neighbours, absorbed, unresolved) in supports.items():
            if comps[i].key in self.merged:
                continue
            close = _close_modes(comps, i, t, neighbours, unresolved)
            regs = (i, *neighbours)
            omegas = (2 * math.pi * hz[i],
                      *(2 * math.pi * self._neighbour_hz(comps[j], t) for j in neighbours))
            handled = [comps[j].key for j in (*regs, *absorbed)]
            extra = self._onset_neighbours(i, t, neighbours, absorbed)
            onset_omegas = (*omegas, *(2 * math.pi * self._neighbour_hz(comps[j], t)
                                       for j in extra)) if extra else ()
            for fsd in rates:
                n = int(round(t * fsd))
                key = (n, fsd, t, omegas, close.steady)
                design = self._designs.get(key)
                if design is None:
                    design = self._designs[key] = _Design(_design(n, fsd, omegas, t,
                                                                  close.steady))
                fit = _Fit(i, n, fsd, t, design.rows, regressor_hz=hz[i], close=close,
                           omegas=omegas, onset_omegas=onset_omegas, design=design)
                for gi, g in enumerate(self._noise_groups):
                    if g.fsd == fsd and g.n >= n:
                        fit.var.update(zip(g.sids, self._group_variance(design, gi, g, handled).T))
                self._fits.append(fit)

    def _onset_neighbours(self, i: int, t: float, neighbours: Sequence[int],
                          absorbed: Sequence[int]) -> list[int]:
        """The components the hinged fit of component ``i`` (:meth:`_refit_onset`) holds
        besides its fit's ``neighbours``: those of another bridge mode, ``RESOLVE_CYCLES`` from
        ``i`` over the support ``t``, that :meth:`_support_and_neighbours` left to a fitted
        neighbour's regressor as the same motion (``absorbed``) although they are of another
        mode than every neighbour within ``RESOLVE_CYCLES`` of them and
        ``JOINT_TREND_MIN_CYCLES`` from every regressor (at most ``MAX_ONSET_EXTRA``).

        The hinge's end is a line over the ramp alone (``-u_h`` of the support): over that
        shorter span a tone a few cycles away over the support is one or two cycles away, and
        the end of a line reads it nearly whole (the endpoint filter's response to a tone 1.0
        cycle off is 0.95). A regressor with a trend does not take out another bridge mode that
        turns a cycle against it (the part of it left is 0.84 at 1 cycle), so such a motion,
        a small leak of the line's, went into the hinge's end: 15 mm buffeting, 2 h, seed 11,
        0.557 Hz left to the 0.499 Hz regressor in the fit of 0.383 Hz put 0.019 m into the
        line's 0.047 m and 0.060 m into the hinge's 0.090 m, whose A + 2 sigma closed the
        bridge on a true 0.026 m. The line's fit (comfort's amplitude of now) keeps its plan."""
        comps = self.components
        regs = [comps[j] for j in (i, *neighbours)]
        out: list[int] = []
        for j in absorbed:
            o = comps[j]
            if (len(out) >= MAX_ONSET_EXTRA or o.mode_index < 0 or not self._distinct_modes(i, j)
                    or abs(o.frequency_hz - comps[i].frequency_hz) * t < RESOLVE_CYCLES - 1e-9):
                continue
            near = [r for r in (*regs, *(comps[k] for k in out))
                    if abs(r.frequency_hz - o.frequency_hz) * t < RESOLVE_CYCLES - 1e-9]
            if any(r.mode_index == o.mode_index or abs(r.frequency_hz - o.frequency_hz) * t
                   < JOINT_TREND_MIN_CYCLES - 1e-9 for r in near):
                continue
            out.append(j)
        return out

    def _group_variance(self, design: _Design, gi: int, group: NoiseGroup,
                        handled: Collection[int]) -> np.ndarray:
        """The noise variance (rows, sensors) of ``design``'s estimator rows at the sensors of
        noise group ``gi`` (:func:`~vivride_ros.estimation.noise_spectra.
        estimator_variance_rows`), the peaks of the components in ``handled`` (keys) not noise;
        cached per design on the spectra's versions."""
        if group.n not in design.h2:
            design.h2[group.n] = response_power(design.rows, group.n)
        h2 = design.h2[group.n]
        vkey = (gi, self._raw_version)
        if vkey not in design.var:  # h2 @ (the sensors' whole spectra)
            if len(design.var) > 64:
                design.var.clear()
            design.var[vkey] = total_variance_rows(h2, group)
        hkey = (gi, self._noise_version, tuple(sorted(k for k in handled if k in group.peaks)))
        if hkey not in design.var_handled:
            if len(design.var_handled) > 64:
                design.var_handled.clear()
            design.var_handled[hkey] = estimator_variance_rows(h2, group, hkey[2],
                                                               design.var[vkey])
        return design.var_handled[hkey]

    def _component_arrays(self) -> tuple[list[float], list[float], list[int]]:
        """The components' frequencies (Hz), accelerations of their amplitude hints (m/s^2,
        ``A (2 pi f)^2``) and mode indices, in component order: what every
        :meth:`_support_and_neighbours` of one plan reads (Python numbers: a handful of
        components, where an array pass costs more than the arithmetic)."""
        comps = self.components
        freqs = np.array([o.frequency_hz for o in comps])
        accel = np.array([o.amplitude_hint_m for o in comps]) * (2 * np.pi * freqs) ** 2
        return freqs.tolist(), accel.tolist(), [int(o.mode_index) for o in comps]

    def _support_and_neighbours(self, i: int, t_max: float,
                                arrays: tuple[list[float], list[float], list[int]]
                                ) -> tuple[float, list[int], list[int], list[tuple[int, float]]]:
        """Support of component ``i`` (``cycles`` periods, lengthened up to ``t_max`` to resolve
        another bridge mode that could leak more than ``LENGTHEN_FRACTION`` of the component's
        limit), the neighbours that leak more than ``LEAK_TOL_M`` (fitted), the ones closer than
        ``RESOLVE_CYCLES`` (absorbed: the same motion at this support) and, of those, the ones
        matched to another bridge mode with their leak, m (unresolved: too close to fit
        jointly). Another bridge mode at least ``JOINT_MIN_CYCLES`` away is fitted jointly,
        resolved or not (close modes: neither absorbs the other; the joint fit's 1-sigma says
        how well the support tells them apart).
        ``arrays``: :meth:`_component_arrays` (the same for every component of a plan)."""
        p = self.params
        comps = self.components
        c = comps[i]
        fl, accel, modes = arrays
        f0 = c.frequency_hz
        # (per component j, in Python floats: the same IEEE operations as array passes)
        df = [abs(f - f0) for f in fl]
        w2 = (2 * math.pi * f0) ** 2
        gain = [a / w2 for a in accel]
        others = [j != i for j in range(len(comps))]

        def leaks(t: float) -> list[float]:  # leak_bound over every component, times its size
            out = []
            for d, g in zip(df, gain):
                cyc = d * t
                if cyc < 1.0:
                    out.append(1.4 * g)
                    continue
                y = 1.2 / cyc  # (np.minimum(1.4, y): NaN stays NaN)
                out.append((y if y != y or y < 1.4 else 1.4) * g)
            return out

        def grid(t: float) -> float:
            return min(max(math.ceil(t / SUPPORT_GRID_S - 1e-9) * SUPPORT_GRID_S, p.min_support_s),
                       t_max)

        before = self._neighbours.get(c.key, frozenset())
        # hysteresis: a neighbour already fitted stays down to half the tolerance
        tol = [0.5 * LEAK_TOL_M if o.key in before else LEAK_TOL_M for o in comps]
        t = grid(p.cycles / c.frequency_hz)
        # Lengthen only to resolve another bridge mode: anything else that close (a side peak
        # of the long window, e.g. around a fast-growing tone) is the same motion here, and a
        # long support would lag a fast onset. (:meth:`_distinct_modes` of i and every j)
        mi = modes[i]
        lk = leaks(t)
        big = LENGTHEN_FRACTION * self.limit_m(c.frequency_hz)
        distinct = [others[j] and mi >= 0 and modes[j] >= 0 and modes[j] != mi
                    for j in range(len(comps))]
        pair = [o.close_pair for o in comps]
        steady = [math.isfinite(o.steady_rate_m_s) for o in comps]
        # Another bridge mode that could leak more than LENGTHEN_FRACTION of the limit: the
        # support is lengthened to resolve it (RESOLVE_CYCLES) where the data allow; of a close
        # pair (split from one peak of the recent window) else as far as a joint fit needs
        # (JOINT_TREND_MIN_CYCLES; a steady one needs no more than JOINT_MIN_CYCLES, its trend
        # is not fitted).
        targets = []
        for j, (d, l_j) in enumerate(zip(df, lk)):
            if not (distinct[j] and d > 0 and d * t < RESOLVE_CYCLES and l_j > big):
                continue
            if d * (t_max + 1e-9) >= RESOLVE_CYCLES:
                targets.append(RESOLVE_CYCLES / d)
            elif (pair[i] and pair[j] and not steady[j] and d * t < JOINT_TREND_MIN_CYCLES
                  and d * (t_max + 1e-9) >= JOINT_TREND_MIN_CYCLES):
                targets.append(JOINT_TREND_MIN_CYCLES / d)
        if targets:
            t = max(t, grid(float(max(targets))))
        prev_t = self._supports.get(c.key)
        if prev_t is not None and t < prev_t < t + 4 * SUPPORT_GRID_S and prev_t <= t_max:
            t = prev_t  # keep a support a little longer than needed rather than a new design
        lk = leaks(t)
        # Close modes: the two bridge modes of a close pair closer than RESOLVE_CYCLES are
        # fitted jointly where one of them could leak more than LENGTHEN_FRACTION of the limit
        # into this fit and they are JOINT_TREND_MIN_CYCLES apart (JOINT_MIN_CYCLES where one
        # is steady). Other components that close stay absorbed, as smaller ones do: a joint fit
        # of two random narrow-band motions (buffeting) a cycle apart follows their misfit.
        bigger = [j != i and lk[j] > big for j in range(len(comps))]

        def apart(j: int, m: int, d: float) -> bool:  # can one fit hold both j and m?
            if d * t >= RESOLVE_CYCLES - 1e-9:
                return True
            least = JOINT_MIN_CYCLES if steady[j] or steady[m] else JOINT_TREND_MIN_CYCLES
            return (d * t >= least - 1e-9 and (bigger[j] or bigger[m]) and pair[j] and pair[m]
                    and modes[j] >= 0 and modes[m] >= 0 and modes[j] != modes[m])

        resolved = [j != i and apart(i, j, d) for j, d in enumerate(df)]
        cand = [j for j in range(len(comps)) if others[j] and resolved[j] and lk[j] > tol[j]]
        # Strongest leaks first; a candidate within RESOLVE_CYCLES of a neighbour already taken
        # (of the same mode) is the same motion as that one at this support (fitting both would
        # be collinear): the neighbour's regressor takes it out, so it is handled, not fitted.
        fitted: list[int] = []
        absorbed = [j for j in range(len(comps)) if others[j] and not resolved[j]]
        for j in sorted(cand, key=lambda j: -lk[j]):  # (stable, as argsort "stable")
            if any(not apart(j, m, abs(fl[j] - fl[m])) for m in fitted):
                absorbed.append(j)
            elif len(fitted) < MAX_NEIGHBOURS:
                fitted.append(j)
        fitted.sort()  # the components' order: by frequency (tracked), then by strength
        self._neighbours[c.key] = frozenset(comps[j].key for j in fitted)
        self._supports[c.key] = t
        # Another bridge mode this support cannot hold apart: its motion is in this amplitude
        # (up to its leak, m), which the 1-sigma then says.
        unresolved = [(j, lk[j]) for j in absorbed if distinct[j] and bigger[j] and pair[i]
                      and pair[j] and not resolved[j]]
        # Closer than RESOLVE_CYCLES: the same motion at this support (a split peak, a beat);
        # its motion is in this component's amplitude, so it is not noise of this fit either.
        return t, fitted, absorbed, unresolved

    # -- estimate (every step) ------------------------------------------------------------------
    def estimate(self, now_s: float, keys: Collection[int] | None = None) -> tuple[ComponentNow, ...]:
        """Amplitude of now of every component (or of those whose key is in ``keys``)."""
        p = self.params
        comps = self.components
        fits = [f for f in self._fits if keys is None or comps[f.comp].key in keys]
        if not fits:
            return ()
        need_s = max(f.support_s for f in fits)
        start_s = self._start_band_s
        if start_s > need_s:  # (NaN: no start band)
            need_s = start_s
        by_rate: dict[float, list[RecentWindow]] = {}
        cached_s, cached = self._windows
        windows = cached if cached_s == now_s else self.tracker.recent_windows(need_s, now_s)
        for w in windows:
            if w.sid in self._noise:
                by_rate.setdefault(w.fsd, []).append(w)
        # spikes clipped once per sensor, over the longest support any fit needs: per rate one
        # block (sensors, n_max) of the sensors that hold n_max samples, the others one by one
        tails: dict[str, np.ndarray] = {}
        blocks: dict[float, SensorRows] = {}
        for fsd, ws in by_rate.items():
            n_max = max((f.n for f in fits if f.fsd == fsd), default=0)
            full = [w for w in ws if len(w.x) >= n_max]
            if full:
                blocks[fsd] = SensorRows.of([w.sid for w in full],
                                            _despike(np.stack([w.x[-n_max:] for w in full])))
            for w in ws:
                if not full or w.sid not in blocks[fsd].row:
                    tails[w.sid] = _despike(w.x[None, :])[0]
        fills: dict[tuple[str, int], float] = {}  # (the fits of one rate share their windows)

        def fill(w: RecentWindow, n: int) -> float:
            got = fills.get((w.sid, n))
            if got is None:
                got = fills[w.sid, n] = w.fill(n)
            return got

        start_tails: dict[float, dict[str, np.ndarray]] = {}  # (per rate, at a start)
        results: dict[int, ComponentNow] = {}
        for fit in fits:
            ws = [w for w in by_rate.get(fit.fsd, ()) if len(w.x) >= fit.n and w.sid in fit.var
                  and fill(w, fit.n) >= p.min_fill]
            if not ws:
                continue
            sids = tuple(w.sid for w in ws)
            block = blocks.get(fit.fsd)
            x = (block.take(sids, fit.n) if block is not None else None)
            if x is None:
                x = np.stack([(block.tail(sid, fit.n) if block is not None and sid in block.row
                               else tails[sid][-fit.n:]) for sid in sids])
            beta = x @ fit.rows.T  # (sensors, 4)
            var = fit.stacked_var(sids)
            clipping = self.tracker.clipping
            clipped = bool(clipping) and any(w.sid in clipping for w in ws)
            band: tuple[np.ndarray, float, tuple[int, ...]] | None = None
            c = comps[fit.comp]
            if clipped:
                beta, var, keep = self._refit_clipped(fit, ws, x, beta, var)
                if not keep.all():  # clipped sensors at a harmonic of a tone measure nothing
                    ws = [w for w, k in zip(ws, keep) if k]
                    beta, var = beta[keep], var[keep]
                    if not ws:
                        continue
            elif not (c.tracked and c.state != TrackState.QUIET):
                # (clipped samples: no band power, the history takes the amplitude of now; a
                # classified track's (onset, locked, decaying: the safety path's `classified`)
                # is judged on its amplitude of now, and its samples up to its last classified
                # update are not averaged, ExposureHistory.equivalent: none is measured)
                band = self._start_band(fit, ws, by_rate, start_tails)
                if band is None:
                    rows, ratio, bins = self._band_rows(fit)
                    band = (x @ rows.T, ratio, bins, fit.n)
            # the closure's amplitude first (a hinge's fit): the comfort one's refinement stands
            onset = None if clipped or not c.tracked else self._refit_onset(fit, x, beta, var)
            r_h = None if onset is None else self._component_now(c, ws, onset[0], onset[1], fit)
            r = self._component_now(c, ws, beta, var, fit, band)
            r = self._for_closure(r, r_h, math.nan if onset is None else onset[2])
            prev = results.get(fit.comp)
            if prev is None or r.amplitude_m > prev.amplitude_m:
                results[fit.comp] = r
        for i, r in results.items():
            self._last[comps[i].key] = r.amplitude_m  # (bounded: refresh keeps the live keys)
        return tuple(results[i] for i in sorted(results))

    def _band_rows(self, fit: _Fit, n: int | None = None
                   ) -> tuple[np.ndarray, float, tuple[int, ...]]:
        """The band estimator of ``fit`` (:func:`~vivride_ros.estimation.meansquare.band_rows`)
        over its support, or over the newest ``n`` samples (a start band, :meth:`_start_band`),
        and the ratio of its centre bin's noise 1-sigma to the amplitude of now's (rows' norms:
        white noise over the band). The support's band is kept on the fit (its bins follow from
        the fit and the configured modes) and on its design (shared by the fits of later
        refreshes with the same design); a start band (its span grows with the data since the
        start) in a small cache of its own (``MAX_START_BANDS``)."""
        support_band = n is None or n == fit.n
        if support_band and fit.band is not None:
            return fit.band
        n = fit.n if n is None else n
        support = fit.support_s if support_band else n / fit.fsd
        f = fit.omegas[0] / (2 * math.pi)
        own = self.components[fit.comp].mode_index
        others = (*(m.frequency_hz for i, m in enumerate(self.tracker.modes) if i != own),
                  *(w / (2 * math.pi) for w in fit.omegas[1:]))
        # (over a longer span, as many bins as hold at least the support's band: as much of a
        # line's spectrum, at most a bin more beside it)
        k = BAND_BINS if support_band else max(
            BAND_BINS, math.ceil((BAND_BINS + 0.5) * n / fit.n - 0.5 - 1e-9))
        bins = band_bins(f, n / fit.fsd, others, k)
        if support_band:
            design = fit.design if fit.design is not None else _Design(fit.rows)
            cache, key, limit = design.bands, bins, 4  # (one set of bins per design, modes stay)
        else:
            cache = self._start_bands
            key, limit = (n, fit.fsd, support, fit.omegas, fit.close.steady, bins), MAX_START_BANDS
        got = cache.get(key)
        if got is None:
            if len(cache) > limit:
                cache.clear()
            rows = band_rows(n, fit.fsd, fit.omegas, support, fit.close.steady, bins)
            ratio = float(np.linalg.norm(rows[2 * bins.index(0)]) / np.linalg.norm(fit.rows[0]))
            got = cache[key] = (rows, ratio)
        out = (got[0], got[1], bins)
        if support_band:
            fit.band = out
        return out

    def _start_band(self, fit: _Fit, ws: list[RecentWindow],
                    by_rate: Mapping[float, list[RecentWindow]],
                    tails: dict[float, dict[str, np.ndarray]]
                    ) -> tuple[np.ndarray, float, tuple[int, ...], int] | None:
        """At a start or after a gap (while the tracker warms up, or with less data than
        ``max_support_s``: ``_start_band_s``), the band of ``fit`` over all the data since then
        (the sensors of ``ws``, each holding it at ``min_fill``), as ``(coefficients, noise
        ratio, bins, samples)``; None otherwise (the band over the fit's own support). Its bins
        keep the support's band: ``(BAND_BINS + 1/2) / T`` each side at the support ``T``.

        The fit's support is the shortest that resolves its neighbours, so after a start the
        data before the first support that resolves them had no band (the supports before it
        read the sum of modes they could not tell apart, and wait,
        :func:`~vivride_ros.exposure.waiting_for_hz`): the crossing average then weighed the
        unseen start as the support's own, and a crossing is felt over what there is. On
        bench_decision's 12 mm stream (seed 12) the 0.557 Hz band read 32.3 mm over its 37.5 s
        support 54 s after the start (the truth there 31.7 mm, accurate), but the truth over
        the 54 s the crossing oracle averages was 28.0 mm (a SPEED_LIMIT it does not found).
        Over the longer span the neighbours are resolved better (``d T`` is larger), its
        1-sigma holds its own noise, truncation and mismatch; the amplitude of now (closure) is
        not touched. Spikes are clipped over the span, as over a support."""
        span = self._start_band_s
        if not span > fit.support_s:  # (NaN: none)
            return None
        n = int(round(span * fit.fsd))
        if any(len(w.x) < n or w.fill(n) < self.params.min_fill for w in ws):
            return None
        got = tails.get(fit.fsd)
        if got is None:
            full = [w for w in by_rate.get(fit.fsd, ()) if len(w.x) >= n]
            got = tails[fit.fsd] = dict(zip(
                (w.sid for w in full), _despike(np.stack([w.x[-n:] for w in full])))) if full else {}
        if any(w.sid not in got for w in ws):
            return None
        rows, ratio, bins = self._band_rows(fit, n)
        return np.stack([got[w.sid] for w in ws]) @ rows.T, ratio, bins, n

    def _refit_clipped(self, fit: _Fit, ws: list[RecentWindow], x: np.ndarray, beta: np.ndarray,
                       var: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``beta`` and ``var`` with each clipped sensor's fit made over its unclipped samples
        alone (the levels of the tracker's last update, :class:`~vivride_ros.estimation.
        saturation.Clipping`; :func:`~vivride_ros.estimation.saturation.masked_fit`): the same
        design without the neighbours that are harmonics of the component, the same support; the
        variance the larger of the noise spectrum's scaled as for white noise and the
        residuals'. At a harmonic of a stronger component a clipped sensor measures nothing
        (:func:`~vivride_ros.estimation.saturation.harmonic_order`): False in the returned mask
        of the sensors kept. A sensor saturated beyond use (or whose unclipped samples cannot
        determine the fit) keeps the plain fit, a lower bound that the modal fit takes for the
        floor only."""
        beta, var = beta.copy(), var.copy()
        keep = np.ones(len(ws), dtype=bool)
        tol = 2.0 / self.tracker.params.window_s  # two bins of the long window
        f = fit.omegas[0] / (2 * math.pi)
        comps = self.components
        acc = comps[fit.comp].spectral_amplitude_m * (2 * math.pi * f) ** 2
        # (a harmonic comes from a stronger tone: the acceleration of each component's peak)
        stronger = [c.frequency_hz for c in comps
                    if c.spectral_amplitude_m * (2 * math.pi * c.frequency_hz) ** 2 > acc]
        at_harmonic = any(harmonic_order(f, g, tol) for g in stronger)
        design = None
        for j, w in enumerate(ws):
            clip = self.tracker.clipping.get(w.sid)
            if clip is None or clip.beyond_use:
                continue
            if at_harmonic:
                keep[j] = False
                continue
            usable = clip.usable_of(w.x[-fit.n:])
            if usable.all():
                continue
            if design is None:  # (a close pair's steady neighbours keep no trend columns)
                kept = [0] + [m for m, o in enumerate(fit.omegas) if m > 0
                              and not harmonic_order(o / (2 * math.pi), f, tol)]
                design = design_matrix(fit.n, fit.fsd, tuple(fit.omegas[m] for m in kept),
                                       fit.support_s, frozenset(
                                           i for i, m in enumerate(kept) if m in fit.close.steady))
            got = masked_fit(design, x[j], usable, 4, clip)
            if got is None:
                continue
            b, ratio, v_resid = got
            per_s = np.array([1.0, 1.0, fit.support_s, fit.support_s])  # (trend per s, as _design)
            beta[j] = b / per_s
            var[j] = np.maximum(var[j] * ratio, v_resid / per_s ** 2)
        return beta, var, keep

    def _refit_onset(self, fit: _Fit, x: np.ndarray, beta: np.ndarray, var: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, float] | None:
        """``beta`` and ``var`` of the hinged envelope (:func:`~vivride_ros.estimation.onset.
        onset_fit`) and the onset's age, s, where a motion of VIV size (a sensor amplitude >=
        ``amplitude_off_m``) grows significantly (``onset.GROWTH_SIGMA``) and is young (its age
        under ``ONSET_MAX_AGE_SUPPORTS`` supports: the onset may lie inside the support) and a
        hinge explains the samples better than the line; None otherwise (the line kept). For
        the closure's amplitude only (:meth:`_for_closure`)."""
        if len(x) == 0:
            return None
        w = fit.omegas[0]
        acc = np.hypot(beta[:, 0], beta[:, 1])
        j = int(np.argmax(acc))
        if acc[j] / (w * w) < self.tracker.params.amplitude_off_m:
            return None
        rate = (beta[j, 0] * beta[j, 2] + beta[j, 1] * beta[j, 3]) / acc[j]  # m/s^2 per s
        rate_std = math.sqrt(max((var[j, 2] + var[j, 3]) / 2, 0.0))
        if not (rate > GROWTH_SIGMA * rate_std
                and acc[j] / rate < ONSET_MAX_AGE_SUPPORTS * fit.support_s):
            return None
        design, more = self._onset_design(fit)
        got = onset_fit(design, x)
        if got is None:
            return None
        per_s = np.array([1.0, 1.0, fit.support_s, fit.support_s])
        return got.beta / per_s, var * got.var_ratio * more, -got.u_h * fit.support_s

    def _onset_design(self, fit: _Fit) -> tuple[np.ndarray, np.ndarray]:
        """The hinged fit's full :func:`design_matrix` for ``fit`` (its regressors
        ``onset_omegas``, or ``omegas``) and, per row of the line, the white-noise variance with
        the extra regressors (:meth:`_onset_neighbours`) over the fit's own, at least 1 (ones
        without extras: ``var`` is the fit's, its noise spectrum through its rows). Kept on the
        design (at most ``MAX_DESIGN_MATRICES`` designs hold any; then all are dropped)."""
        omegas = fit.onset_omegas or fit.omegas
        design = fit.design
        got = None if design is None else design.matrices.get(omegas)
        if got is not None:
            return got
        d = design_matrix(fit.n, fit.fsd, omegas, fit.support_s, fit.close.steady)
        more = np.ones(4) if omegas == fit.omegas else np.maximum(
            np.sum(_design(fit.n, fit.fsd, omegas, fit.support_s, fit.close.steady) ** 2, axis=1)
            / np.maximum(np.sum(fit.rows ** 2, axis=1), 1e-300), 1.0)
        got = (d, more)
        if design is not None:
            if not design.matrices:
                if len(self._with_matrix) >= MAX_DESIGN_MATRICES:
                    for held in self._with_matrix:
                        held.matrices.clear()
                    self._with_matrix = []
                self._with_matrix.append(design)
            elif len(design.matrices) >= MAX_ONSET_DESIGNS:
                design.matrices.clear()  # (it stays listed: it holds one again at once)
            design.matrices[omegas] = got
        return got

    def _for_closure(self, r: ComponentNow, hinged: ComponentNow | None,
                     onset_s: float) -> ComponentNow:
        """``r`` with the amplitude the closure reads (:attr:`ComponentNow.
        amplitude_for_closure_m`) for a tracked motion of VIV size (a sensor amplitude >=
        ``amplitude_off_m``): the hinged envelope's end where one was fitted (``hinged``, its
        onset ``onset_s`` s back), else ``r``'s own. Unchanged otherwise."""
        if not (r.tracked and max(r.sensor_amplitude_m, default=0.0)
                >= self.tracker.params.amplitude_off_m):
            return r
        base = r if hinged is None else hinged
        return replace(r, amplitude_for_closure_m=base.amplitude_m,
                       amplitude_for_closure_std_m=base.amplitude_std_m, onset_age_s=onset_s)

    def _component_now(self, c: Component, ws: list[RecentWindow], beta: np.ndarray,
                       var: np.ndarray, fit: _Fit,
                       band: tuple[np.ndarray, float, tuple[int, ...], int] | None = None
                       ) -> ComponentNow:
        f = c.frequency_hz
        f_fit = fit.regressor_hz  # the phases (and their rotation) are relative to the fit's tone
        w = 2 * math.pi * f
        t_end = np.array([s.t_end for s in ws])
        rot = np.exp(-2j * math.pi * f_fit * t_end)
        gkey = (f, tuple((s.fs, s.factor) for s in ws))  # exact: a value of the key alone
        gain = self._gains.get(gkey)
        if gain is None:
            if len(self._gains) > 256:
                self._gains.clear()
            of_rate = {r: float(block_mean_gain(f, *r)) for r in {(s.fs, s.factor) for s in ws}}
            gain = self._gains[gkey] = np.array([of_rate[s.fs, s.factor] for s in ws]) * (w * w)
        c0, c1, s0, s1 = sensor_terms(beta, var, rot, gain)
        # One time for every sensor: each C0 belongs to its own newest sample, and blocks of
        # the sensors arrive one after another (a second apart at 1-s blocks), so during a
        # growth the sensors a block behind read low and the combination with them (the
        # standing wave's extrapolation above all) lags the envelope. Each is carried along
        # its own fitted trend to the newest sample of all (within ALIGN_MAX_SUPPORT of the
        # support, where the local-linear model holds), its 1-sigma with the trend's.
        lag = float(t_end.max()) - t_end
        if lag.any():
            lag = np.where(lag <= ALIGN_MAX_SUPPORT * fit.support_s, lag, 0.0)
            c0 = c0 + lag * c1
            s0 = np.hypot(s0, lag * s1)
        # The complex trend holds the phase rotation of a frequency error: C1 ~ i dw C0. Where
        # it is significant, the displacement conversion uses the refined frequency (and the
        # next refresh fits at it).
        p0 = np.abs(c0) ** 2
        wts = p0 / s1**2
        dw = float(np.sum(wts * np.imag(c1 * np.conj(c0)) / np.maximum(p0, 1e-300)) / np.sum(wts))
        dw_std = 1.0 / math.sqrt(float(np.sum(wts)))
        f_std = c.frequency_std_hz
        # Beyond REFINE_CYCLES over the support the linear phase model does not hold (a random
        # narrow-band response wanders in phase): no refinement then.
        f_scale = 1.0  # (the displacement conversion at the refined frequency)
        if 2.0 * dw_std < abs(dw) <= 2 * math.pi * REFINE_CYCLES / fit.support_s:
            f_now = f_fit + dw / (2 * math.pi)
            f_scale = scale = (f / f_now) ** 2
            c0, c1, s0, s1 = c0 * scale, c1 * scale, s0 * scale, s1 * scale
            f, f_std = f_now, max(f_std, dw_std / (2 * math.pi))
            self._refined[c.key] = (f, f_std)
        else:
            self._refined.pop(c.key, None)
        sids = tuple(s.sid for s in ws)
        key = (c.mode_index, sids)
        if key not in self._shapes:
            if len(self._shapes) > 64:
                self._shapes.clear()
            self._shapes[key] = sensor_shape(ws, self.tracker.mode(c.mode_index))
        psi = self._shapes[key]
        mode = self.tracker.mode(c.mode_index)
        anti = mode.antinode_value if mode is not None else 1.0
        # The amplitude through the long window's own combination (floor, shape check); the
        # growth rate differentiates the plain least squares and is scaled to that amplitude.
        fit_now = self.tracker.combine_now(f, c.mode_index, ws, c0, s0,
                                           in_event=c.state != TrackState.QUIET)
        a, a_std = fit_now.amplitude_m, fit_now.amplitude_std_m
        d = self.params.delta_s
        a_plain, a_hi, a_lo, g_std = growth_terms(c0, c1, s0, s1, psi, anti, d)
        scale = a / a_plain if a_plain > 0 else 1.0
        a_hi, a_lo, g_std = a_hi * scale, a_lo * scale, g_std * scale
        mismatch = MISMATCH_LOSS * ((abs(f - fit.regressor_hz) + f_std) * fit.support_s) ** 2
        a_std = math.sqrt(a_std**2 + (2.0 * a * f_std / f) ** 2 + (mismatch * a) ** 2
                          + fit.close.leak_m**2)
        band_a = band_std = band_t = math.nan
        if band is not None:  # the mean square over the support, through the same combination
            coef, ratio, bins, n_b = band
            band_t = n_b / fit.fsd if n_b != fit.n else fit.support_s
            q, q_side = band_squares(coef, 2 * math.pi * f_fit, n_b, fit.fsd, bins)
            mag = np.sqrt(np.maximum(q, 0.0)) * (f_scale / gain)
            phase = np.exp(1j * np.angle(c0))
            band_fit = self.tracker.combine_now(f, c.mode_index, ws, mag * phase,
                                                s0 * ratio * math.sqrt(len(bins)),
                                                in_event=c.state != TrackState.QUIET)
            band_a = band_fit.amplitude_m
            # the Lorentzian's tails beyond the bins (a bias low under buffeting, none for a
            # tone): measured from the side bins' share of the power, the sensors pooled
            lam_t = 2 * math.pi * f_fit * self.tracker.params.damping_ratio_min * n_b / fit.fsd
            trunc = truncation_ratio(float(q_side.sum()), float(q.sum()), lam_t, bins)
            # (a tone off the bins: the amplitude of now's mismatch loss bounds the band's too
            # over the support; over a start band's longer span its bins' own loss, whose side
            # bins keep what moves off the centre: the support's bound scaled with the span,
            # (T_b / T)^2, made the 0.557 Hz band's 1-sigma 6.1 mm of 29.8 at 70 s, seed 12)
            loss = mismatch if n_b == fit.n else tone_mismatch_loss(
                (abs(f - fit.regressor_hz) + f_std) * band_t, bins)
            band_std = math.sqrt(band_fit.amplitude_std_m**2 + (2.0 * band_a * f_std / f) ** 2
                                 + (loss * band_a) ** 2 + fit.close.leak_m**2
                                 + (band_a * (math.sqrt(1.0 + trunc) - 1.0)) ** 2)
        return ComponentNow(c.key, f, f_std, c.mode_index, c.tracked, c.state,
                            float(t_end.max()), a, a_std, (a_hi - a_lo) / (2 * d), g_std,
                            fit.support_s, sids, tuple(np.abs(c0).tolist()),
                            fit.close.joint_hz, fit.close.unresolved_hz,
                            unresolved_modes_hz(
                                f, c.mode_index, [m.frequency_hz for m in self.tracker.modes],
                                fit.support_s, [w / (2 * math.pi) for w in fit.omegas[1:]]),
                            band_amplitude_m=band_a, band_amplitude_std_m=band_std,
                            band_support_s=band_t)
