"""Streaming VIV tracker: blocks of samples in, tracked modes with a VIV state machine out.

Each :meth:`VivTracker.update` call
1. takes every usable sensor's latest window (block-mean decimated, gaps <= gap limit bridged),
2. computes Hann spectra, sums their power over sensors and picks peaks in the analysis band,
3. interpolates each peak (Hann 3-point, Grandke 1983) and measures every sensor's complex
   amplitude at that frequency (windowed DTFT, phase referenced to absolute time),
4. combines sensors in :func:`~vivride_ros.estimation.modeshape.modal_fit`: weighted least
   squares on the matched bridge mode's shape, never below the largest sensor amplitude (the
   floor), with the measured shape checked against every configured mode near the frequency
   (MAC, residual) and a conservative amplitude when it does not fit; per-sensor gains against
   the other sensors accumulate in :class:`~vivride_ros.estimation.modeshape.SensorFaultEvidence`
   and name sign-inverted or mis-scaled sensors on their diagnostics,
5. associates peaks with tracks by frequency, smooths frequency and amplitude with scalar
   random-walk Kalman filters (which carry the 1-sigma uncertainties), and
6. advances each track's state machine QUIET -> ONSET -> LOCKED -> DECAYING -> QUIET with
   amplitude and dominance hysteresis and minimum durations.

Sensors that say nothing about the deck (stale, stuck at one value, misread: a vertical axis
that fails the gravity check, saturated beyond use) are out of the evidence
(:mod:`~vivride_ros.estimation.health`): out of the spectra and the safety path; and each update
reports which bridge modes the healthy sensors observe
(:mod:`~vivride_ros.estimation.observability`, :attr:`TrackerResult.observability`).

The tracker is deterministic: the same sequence of calls gives the same results. Memory is
bounded: rings of fixed size per sensor and at most ``2 * max_tracks`` tracks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np

from vivride_ros.estimation.association import associate, kalman_update, predict_variance
from vivride_ros.estimation.buffer import SensorBuffer
from vivride_ros.estimation.detector import (
    DOMINANCE_HALF_BINS,
    HANN3_EFFICIENCY,
    band_bins_n,
    clip_spikes_many,
    per_length,
    frequency_std_hz,
)
from vivride_ros.estimation.evidence import (
    DecisionEvidence,
    PersistencePrior,
    PersistenceScale,
    TrackHistory,
    amplitude_gate_m,
    held_span,
    history_statistics,
)
from vivride_ros.estimation.modeshape import (
    Mode,
    ModalFit,
    SensorFault,
    SensorFaultEvidence,
    ShapeCandidate,
    ShapeStack,
    WaveFamily,
    as_mode,
    describe_fit,
    far_from_modes,
    match_mode,
    modal_fit,
    mode_label,
    modes_near,
    wave_family,
)
from vivride_ros.estimation.shapes import (
    DtftKernels,
    block_mean_gains,
    displacement_shapes,
    reference_phases,
    windowed_dtfts,
)
from vivride_ros.estimation.guard import (
    Unmodelled,
    guard_key,
    guard_peaks,
    guard_top_hz,
    steady_envelope,
)
from vivride_ros.estimation.rate_inference import RateInference, _first
from vivride_ros.estimation.saturation import Clipping, find_clipping, fit_tones, harmonic_order
from vivride_ros.estimation.health import EvidenceGate, constant_tails
from vivride_ros.estimation.peaks import (
    exclusion_mask,
    interpolate_peaks,
    peak_exclusions,
    spectral_peaks,
)
from vivride_ros.estimation.state_machine import Timers, TrackState, next_state, run_timers
from vivride_ros.estimation.params import (  # (the schema's room; importable from here too)
    MAX_HISTORY_S,
    MAX_REORDER_S,
    MAX_TRACKS,
    MAX_WINDOW_S,
    ORDERED_PAIRS,
    TrackerParamError,
    TrackerParams,
)
from vivride_ros.estimation.observability import (
    Observability,
    ObservabilityLayout,
    observe,
    shape_fractions,
)
from vivride_ros.estimation.sensors import SensorConfig
from vivride_ros.estimation.spectrum import (
    Spectrum,
    argmax_measured,
    envelope_cv,
    median_rows,
    noise_floor_power,
    windowed_rows,
)


#: No prior: the persistence curve as configured.
_NO_SCALE = PersistenceScale()
#: Shortest time between two history entries, s: faster updates are merged into one entry, so
#: memory is bounded whatever the update rate (MAX_HISTORY_S / this = 2880 entries per track).
HISTORY_STEP_S = 2.5
#: Most history entries kept per track (a hard bound on memory).
MAX_HISTORY_ENTRIES = 4096


class HealthStatus(IntEnum):
    """Per-sensor health (values as diagnostic_msgs/DiagnosticStatus levels)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


#: Most sets of modal-fit inputs kept (sensors in use x modes near x faults; then afresh).
MAX_FIT_INPUTS = 256


@dataclass(frozen=True)
class TrackEstimate:
    """One tracked mode (maps 1:1 onto vivride_msgs/VivMode).

    Amplitudes are zero-to-peak vertical displacement, m; ``sensor_amplitude_m`` is per sensor
    in ``sensor_ids`` order. ``event_start_s`` is when the state last left QUIET (None if QUIET).
    ``envelope_cv`` and ``snr_db`` are the last decision features (NaN when not measured).

    Shape check of the last observation (:class:`~vivride_ros.estimation.modeshape.ModalFit`):
    ``shape_mac`` (MAC of the measured deflection shape vs the matched mode; NaN when not
    checkable), ``shape_residual`` (reduced chi-square of the fit), ``best_mode_index`` /
    ``best_mode_mac`` (best-fitting configured mode near the frequency), ``shape_ok`` (False when
    the data contradict the configured shape), ``sensor_phase_rad`` (per sensor, relative to the
    sensor with the largest amplitude: with ``sensor_amplitude_m`` the measured operational
    deflection shape), ``amplitude_floor_m`` (largest trusted sensor amplitude; ``amplitude_m``
    is never below it) and ``shape_note`` (one sentence for /diagnostics and the advisory).

    ``evidence``: which decision criteria hold at this update
    (:class:`~vivride_ros.estimation.evidence.DecisionEvidence`; None when the track was not
    observed in this update).
    """

    track_id: int
    state: TrackState
    frequency_hz: float
    frequency_std_hz: float
    amplitude_m: float
    amplitude_std_m: float
    bridge_mode_index: int
    accel_rms_ms2: float
    dominance: float
    sensor_ids: tuple[str, ...]
    sensor_amplitude_m: tuple[float, ...]
    event_start_s: float | None
    envelope_cv: float
    snr_db: float
    last_seen_s: float
    shape_mac: float = math.nan
    shape_residual: float = math.nan
    best_mode_index: int = -1
    best_mode_mac: float = math.nan
    shape_ok: bool = True
    sensor_phase_rad: tuple[float, ...] = ()
    amplitude_floor_m: float = 0.0
    shape_note: str = ""
    evidence: DecisionEvidence | None = None

    @property
    def state_name(self) -> str:
        return self.state.name.lower()


@dataclass(frozen=True)
class SensorHealth:
    """Per-sensor diagnostics (maps onto one /diagnostics status)."""

    sensor_id: str
    status: HealthStatus
    message: str
    samples: int
    nan_dropped: int
    out_of_order: int
    duplicates: int
    gaps: int
    rate_mismatch: int
    late_dropped: int
    last_sample_time_s: float | None
    window_fill: float
    fs_hz: float | None = None  # the sampling rate in use (configured or inferred), Hz
    rate_changes: int = 0  # rate changes adopted for a sensor without fs_hz
    #: why the sensor is not healthy evidence now ('' when it is): stale, filling, constant,
    #: stuck, misread, saturated, recovering or faulty (:mod:`~vivride_ros.estimation.health`)
    evidence: str = ""
    #: fraction of the window's slots at (or, decimated, next to) a clip level (0: not clipped)
    clipped_fraction: float = 0.0
    #: clipped so much that its amplitude is only a lower bound (too few unclipped samples to
    #: recover the motion, :mod:`~vivride_ros.estimation.saturation`): no evidence of its size
    #: (it is then out of the evidence, reason ``saturated``)
    saturated_beyond_use: bool = False


@dataclass(frozen=True)
class TrackerResult:
    """Output of :meth:`VivTracker.update` (maps onto vivride_msgs/VivState)."""

    time_s: float
    newest_sample_time_s: float | None
    tracks: tuple[TrackEstimate, ...]
    is_viv: bool
    dominant_index: int
    stale: bool
    window_s: float
    sensors_ok: int
    sensor_health: tuple[SensorHealth, ...]
    unknown_sensor_blocks: int
    unknown_sensor_ids: tuple[str, ...]
    #: narrow-band motion the configured model does not cover: guard-band peaks beyond the band,
    #: and observed tracks at least the VIV gate far from every configured mode (in_band)
    unmodelled: tuple[Unmodelled, ...] = ()
    #: which bridge modes of the band the healthy sensors observe (None: no bridge modes)
    observability: Observability | None = None

    @property
    def blind(self) -> bool:
        """Some bridge mode in the band is observed by no healthy sensor."""
        return self.observability is not None and self.observability.blind

    @property
    def dominant(self) -> TrackEstimate | None:
        """The governing track, or None when no track exists."""
        return self.tracks[self.dominant_index] if self.dominant_index >= 0 else None


@dataclass
class _Track:
    track_id: int
    f: float
    p_f: float
    a: float
    p_a: float
    t_last: float
    state: TrackState = TrackState.QUIET
    event_start_s: float | None = None
    on_since: float | None = None  # onset criteria continuously met since
    fail_since: float | None = None  # sustain criteria continuously failed since
    off_since: float | None = None  # onset criteria continuously failed since (decaying)
    state_since: float = 0.0
    mode_index: int = -1
    accel_rms: float = 0.0
    dominance: float = 0.0
    cv: float = math.nan
    snr_db: float = math.nan
    sensor_ids: tuple[str, ...] = ()
    sensor_amp: tuple[float, ...] = ()
    sensor_phase: tuple[float, ...] = ()
    fit: ModalFit | None = None
    shape_note: str = ""
    seen: bool = False
    f_peak: float = math.nan  # this update's peak frequency (before the filter)
    # history for the persistence and span criteria; its phasor is the measured deflection
    # shape at ``hist_f_ref`` projected on ``hist_u`` (both fixed per segment)
    hist: TrackHistory = field(default_factory=TrackHistory)
    hist_f_ref: float = math.nan
    hist_u: np.ndarray | None = None
    hist_ids: tuple[str, ...] = ()
    hist_segment: int = 0
    evidence: DecisionEvidence | None = None


class _Spectra(NamedTuple):
    """One update's windows and spectra, what every :meth:`VivTracker._shape_at` of the update
    needs (computed once in :meth:`VivTracker._peaks`): the sensors are grouped by (samples,
    decimated rate) ``keys``, one matrix per group."""

    #: the analysis windows (:class:`RecentWindow`, spike-clipped, full)
    windows: list[RecentWindow]
    #: the groups' (samples, decimated rate, Hz), in order of first appearance
    keys: list[tuple[int, float]]
    #: each group's row indices into ``windows``
    groups: dict[tuple[int, float], list[int]]
    #: each group's detrended Hann-windowed rows, complex (one matrix product for the update's
    #: frequencies, :mod:`~vivride_ros.estimation.shapes`)
    rows: dict[tuple[int, float], np.ndarray]
    #: each group's amplitude scale of the windowed DTFT (2 / sum of the window)
    scales: dict[tuple[int, float], float]
    #: every window's first slot time, s
    t_first: np.ndarray
    #: the windows' distinct (raw rate, Hz; decimation factor) pairs, for the block-mean gain
    rates: list[tuple[float, int]]
    #: each window's index into ``rates``
    rate_of: np.ndarray
    #: the shapes measured so far in this update, by frequency (Hz)
    known: dict[float, np.ndarray]


@dataclass
class _Peak:
    f: float
    f_std: float
    a: float
    a_std: float
    dominance: float
    snr_db: float
    cv: float
    mode_index: int
    sensor_ids: tuple[str, ...]
    sensor_amp: tuple[float, ...]
    accel_rms: float = 0.0
    sensor_phase: tuple[float, ...] = ()
    fit: ModalFit | None = None
    shape_note: str = ""
    best_sensor: int = 0  # the sensor with the best amplitude SNR (envelope steadiness)


def sensor_shape(sensors: Sequence[Any], mode: Mode | None) -> np.ndarray | None:
    """Mode-shape values ``psi`` at the sensors (objects with ``x_m`` and ``mode_shape``; the
    configured ``mode_shape`` wins over the bridge model), or None when no mode is matched."""
    if mode is None:
        return None
    return np.array([s.mode_shape if s.mode_shape is not None else float(mode.shape(s.x_m))
                     for s in sensors])


@dataclass(frozen=True)
class RecentWindow:
    """The newest samples of one sensor for the safety path (:meth:`VivTracker.recent_windows`).

    ``x`` block-mean decimated vertical acceleration, m/s^2, at ``fsd`` Hz (raw rate ``fs``,
    decimation ``factor``), first slot centred at ``t_first`` s; ``ok`` marks the slots that
    hold data (the others are interpolated; None: all, as in the tracker's own analysis
    windows, which are filled to ``min_fill`` and spike-clipped); ``x_m``/``mode_shape`` as in
    the sensor configuration.
    """

    sid: str
    x: np.ndarray
    fsd: float
    fs: float
    factor: int
    t_first: float
    ok: np.ndarray | None
    x_m: float
    mode_shape: float | None

    def fill(self, n: int | None = None) -> float:
        """Fraction of the last ``n`` slots (all when None) that hold data."""
        if self.ok is None:
            return 1.0 if len(self.x) else 0.0
        ok = self.ok if n is None else self.ok[-n:]
        # (ok.mean()'s value: a count and a length are exact in floats, the quotient rounded once)
        return np.count_nonzero(ok) / len(ok) if len(ok) else 0.0

    def valid(self) -> RecentWindow:
        """This window from its first slot that holds data (after a start or a long gap)."""
        if self.ok is None or not len(self.ok) or self.ok[0]:
            return self
        first = int(np.argmax(self.ok)) if self.ok.any() else len(self.ok)
        return RecentWindow(self.sid, self.x[first:], self.fsd, self.fs, self.factor,
                            self.t_first + first / self.fsd, self.ok[first:], self.x_m,
                            self.mode_shape)

    def tail(self, seconds: float) -> RecentWindow:
        """The newest ``seconds`` of this window (all of it when shorter)."""
        n = int(math.ceil(seconds * self.fsd))
        if n >= len(self.x):
            return self
        return RecentWindow(self.sid, self.x[-n:], self.fsd, self.fs, self.factor,
                            self.t_first + (len(self.x) - n) / self.fsd,
                            None if self.ok is None else self.ok[-n:], self.x_m, self.mode_shape)

    @property
    def t_end(self) -> float:
        """Time of the newest slot's centre, s."""
        return self.t_first + (len(self.x) - 1) / self.fsd


class VivTracker:
    """Streaming multi-sensor VIV detector and mode tracker.

    Args:
        sensors: the deck sensors (:func:`~vivride_ros.estimation.sensors.load_sensors`).
        modes: optional bridge modes: objects with ``frequency_hz`` and ``shape(x_m) -> psi``
            (normalised to ``max |psi| = 1`` unless they carry ``antinode_value``), or tuples.
        params: a :class:`TrackerParams`; keyword overrides of its fields are accepted too.
    """

    def __init__(
        self,
        sensors: Sequence[SensorConfig],
        modes: Sequence[Any] | None = None,
        params: TrackerParams | None = None,
        **overrides: Any,
    ) -> None:
        if not sensors:
            raise ValueError("sensors: at least one sensor is required")
        base = params or TrackerParams()
        if overrides:
            names = {f.name for f in fields(TrackerParams)}
            unknown = sorted(set(overrides) - names)
            if unknown:
                raise ValueError(f"unknown tracker parameter(s) {', '.join(unknown)}")
            base = TrackerParams(**{**{f.name: getattr(base, f.name) for f in fields(base)},
                                    **overrides})
        self.params = base
        self.sensors = {s.id: s for s in sensors}
        if len(self.sensors) != len(sensors):
            raise ValueError("sensors: ids must be unique")
        self.modes: list[Mode] = [as_mode(m) for m in (modes or [])]
        # every mode's shape at every sensor (the sensors.yaml value overrides the matched one's)
        self._psi = {s.id: np.array([float(m.shape(s.x_m)) for m in self.modes], dtype=float)
                     for s in sensors}
        self._evidence = SensorFaultEvidence()
        self._faults: dict[str, SensorFault] = {}
        self._faults_key: tuple[tuple[str, bool], ...] = ()
        #: sensors saturated beyond use at this update: their amplitude is a lower bound (in the
        #: floor, out of the shape fit)
        self._lower_bound: frozenset[str] = frozenset()
        #: _fit_inputs' values by their key (bounded: MAX_FIT_INPUTS)
        self._fit_cache: dict[tuple, tuple] = {}
        p = self.params
        self._buffers = {
            s.id: SensorBuffer(s.id, s.fs_hz, p.window_s, p.reorder_s, p.gap_limit_s,
                               p.jitter_tolerance_s)
            for s in sensors
        }
        self._tracks: list[_Track] = []
        self._spectra: _Spectra | None = None  # this update's windows and spectra
        self._kernels = DtftKernels()  # the DTFTs' kernels of this update and of the last
        self._next_id = 1
        self._unknown_blocks = 0
        self._unknown_ids: list[str] = []
        self._last_update_s: float | None = None
        self._seen_counters: dict[str, tuple[int, int, int, int]] = {}
        self._seen_errors: dict[str, int] = {}
        #: Sensors whose rate is not configured: the running estimate of their rate.
        self._rates = {s.id: RateInference(s.id) for s in sensors if s.fs_hz is None}
        #: (time, the raw windows of the last update with their masks), for the safety path
        self.last_windows: tuple[float, list[RecentWindow]] = (math.nan, [])
        #: the persistence prior of the update in progress (:meth:`update`'s ``prior``)
        self._prior: PersistencePrior | None = None
        #: the sensors whose window was clipped at the last update (the safety path fits their
        #: newest samples away from the same levels)
        self.clipping: dict[str, Clipping] = {}
        #: this update's peak frequencies (a clipped sensor's tones are fitted jointly) and the
        #: clipped sensors' noise inflation at each frequency asked for (:meth:`_shape_at`)
        self._peak_hz: list[tuple[float, float]] = []  # (frequency, Hz; summed power)
        self._power: tuple[float, np.ndarray] = (1.0, np.zeros(0))
        #: this update's guard-band motion (:meth:`_guard`)
        self._unmodelled: list[Unmodelled] = []
        self._sat_inflation: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        #: the evidence (health.py): probation after a flag, the sensors out of the safety path
        #: since the last update, each sensor's amplitude noise (m/s^2, long window) and the
        #: shape fractions (sensors x modes) with the modes of the band (observability.py)
        self._gate = EvidenceGate(self.sensors, p.window_s)
        self._excluded: frozenset[str] = frozenset()
        self._noise_acc: dict[str, float] = {}
        self._fractions = shape_fractions(
            np.array([self._psi[s.id] for s in sensors]).reshape(len(sensors), len(self.modes)),
            np.array([m.antinode_value for m in self.modes]))
        self._layout: ObservabilityLayout | None = None
        self._layout_band = (math.nan, math.nan)

    # -- ingest ---------------------------------------------------------------------------------
    def _buffer(self, sensor_id: str) -> SensorBuffer | None:
        buf = self._buffers.get(sensor_id)
        if buf is None:
            self._unknown_blocks += 1
            name = str(sensor_id)[:64]
            if name not in self._unknown_ids and len(self._unknown_ids) < 16:
                self._unknown_ids.append(name)
        return buf

    def add_block(
        self,
        sensor_id: str,
        t0_s: float,
        fs_hz: float,
        samples: np.ndarray,
        sequence: int | None = None,
    ) -> None:
        """Add a block of one sensor's vertical acceleration, m/s^2, first sample at ``t0_s``.

        Never raises for bad data (NaN/inf, unknown sensor, bad rate, late or duplicated blocks
        are counted and reported by :meth:`update`). Raises ValueError if ``samples`` is not 1-D.
        ``sequence`` is accepted for the node's convenience; duplicates are found from the
        sample timestamps, which also catches re-sent blocks with a new sequence number.

        A sensor without ``fs_hz`` in its configuration gets its rate from the blocks' declared
        rates as a running estimate (:class:`~.rate_inference.RateInference`): the majority of
        its first :data:`~.rate_inference.RATE_PROBE_BLOCKS` blocks, then a new rate once
        :data:`~.rate_inference.RATE_CHANGE_BLOCKS` consecutive blocks agree on it (reported,
        the window restarts).
        """
        x = np.asarray(samples, dtype=float)
        if x.ndim != 1:
            raise ValueError(f"samples must be 1-D, got shape {x.shape}")
        buf = self._buffer(sensor_id)
        if buf is None or x.size == 0:
            return
        inference = self._rates.get(sensor_id)
        if inference is None:
            buf.add(float(t0_s), float(fs_hz), x)
            return
        inference.block(buf, float(t0_s), float(fs_hz), x)

    def add_samples(self, sensor_id: str, t_s: np.ndarray, values: np.ndarray,
                    fs_hz: float | None = None) -> None:
        """Add samples with individual timestamps (e.g. one sensor_msgs/Imu per sample).

        ``fs_hz`` defaults to the sensor's configured rate; without one the rate is inferred
        from the timestamps as a running estimate (:class:`~.rate_inference.RateInference`: the
        first :data:`~.rate_inference.RATE_PROBE_SAMPLES` stamps, then checked on every
        :data:`~.rate_inference.RATE_CHECK_SAMPLES`; a change seen in
        :data:`~.rate_inference.RATE_CHANGE_BLOCKS` consecutive checks is adopted and reported).
        Timestamps are rounded to that rate's grid. Raises ValueError if the arrays are not 1-D
        of equal length.
        """
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        v = np.atleast_1d(np.asarray(values, dtype=float))
        if t.ndim != 1 or v.ndim != 1 or t.shape != v.shape:
            raise ValueError(
                f"t_s and values must be 1-D of equal length, got {t.shape}, {v.shape}"
            )
        buf = self._buffer(sensor_id)
        if buf is None or v.size == 0:
            return
        inference = self._rates.get(sensor_id)
        if fs_hz is not None or inference is None:
            rate = fs_hz if fs_hz is not None else buf.fs_hz
            if rate is not None:
                buf.add(_first(t), float(rate), v, t_s=t)
            return
        inference.samples(buf, t, v)

    # -- safety path --------------------------------------------------------------------------
    def recent_windows(self, seconds: float, now_s: float) -> list[RecentWindow]:
        """The newest ``seconds`` of every sensor with fresh data (not stale at ``now_s``).

        Read-only (counters and health are untouched): the safety path reads the same buffers
        as :meth:`update` between two updates. Windows are trimmed to data after the sensor's
        last start or gap, so they may be shorter than ``seconds``.
        """
        out: list[RecentWindow] = []
        excluded = self._excluded
        for sid, buf in self._buffers.items():
            if sid in excluded:  # out of the evidence at the last update (health.py)
                continue
            last_t = buf.last_sample_time_s
            if last_t is None or now_s - last_t > self.params.stale_timeout_s or buf.fs_hz is None:
                continue
            x, t_first, ok = buf.recent(int(math.ceil(seconds * buf.fsd_hz)))
            if len(x) < 8:
                continue
            cfg = self.sensors[sid]
            out.append(RecentWindow(sid, x, buf.fsd_hz, buf.fs_hz, buf.factor, t_first, ok,
                                    cfg.x_m, cfg.mode_shape))
        return out

    def newest_sample_time_s(self) -> float | None:
        """Time of the newest sample of any sensor, s (None before any)."""
        times = [b.last_sample_time_s for b in self._buffers.values() if not b.empty]
        return max(times) if times else None

    def mode(self, index: int) -> Mode | None:
        """Configured bridge mode ``index`` (None for -1 or out of range)."""
        return self.modes[index] if 0 <= index < len(self.modes) else None

    # -- update ---------------------------------------------------------------------------------
    def update(self, now_s: float, axis_checks: Mapping[str, Any] | None = None,
               prior: PersistencePrior | None = None) -> TrackerResult:
        """Recompute all tracks from the current windows at time ``now_s``, s.

        ``axis_checks``: sensor id -> the failed gravity check of its vertical axis
        (:class:`~vivride_ros.estimation.gravity.GravityVerdict`: ``message``, ``misread``), from
        the ingest that sees every axis; a misread sensor is out of the evidence. ``prior``:
        scales of the persistence the decision requires, by bridge mode (None: none; see
        :class:`~vivride_ros.estimation.evidence.PersistencePrior`), for this update."""
        self._prior = prior
        p = self.params
        for sid, inference in self._rates.items():  # no data is held across an update
            inference.settle(self._buffers[sid])
        self._unmodelled = []
        windows, health, flags = self._collect(now_s)
        self._lower_bound = frozenset(sid for sid, c in self.clipping.items() if c.beyond_use)
        windows, health = self._out_of_evidence(now_s, windows, health, flags, axis_checks or {})
        stale = len(windows) < p.min_sensors
        if not stale:
            self._set_faults(self._evidence.faults(list(self._buffers)))
            peaks = self._peaks(windows)
            self._associate(peaks, now_s)
            self._spectra = None
            self._kernels.roll()
        health = [self._with_fault(h) for h in health]
        self._last_update_s = now_s
        return self._result(now_s, stale, health, len(windows), self._observability(windows))

    def _out_of_evidence(self, now_s: float, windows: list[RecentWindow],
                         health: list[SensorHealth], flags: dict[str, str],
                         axis_checks: Mapping[str, Any]
                         ) -> tuple[list[RecentWindow], list[SensorHealth]]:
        """Dead, stuck, misread and saturated sensors are missing data (health.py): out of the
        spectra (``windows``) and the safety path (``last_windows``, :meth:`recent_windows`) until
        their window holds no flagged sample; every sensor's health says why it is not evidence."""
        out: list[SensorHealth] = []
        excluded: set[str] = set()
        judge = self._gate.judge
        for h in health:
            sid = h.sensor_id
            named = flag = flags.get(sid, "")  # (what _collect already said: constant, stuck)
            check = axis_checks.get(sid) if axis_checks else None
            if check is not None and check.misread and not flag:
                flag = "misread"
            if h.saturated_beyond_use and not flag:
                flag = "saturated"
            reason = judge(sid, now_s, flag)
            if reason:
                excluded.add(sid)
            if check is None and reason == named:  # the usual case: nothing to add
                out.append(h)
                continue
            status, msgs = h.status, [] if h.message == "ok" else [h.message]
            if check is not None:
                msgs.append(check.message)
                status = max(status, HealthStatus.ERROR)
            if reason == "recovering":
                msgs.append(f"recovering: out of the evidence for {self._gate.remaining_s(sid, now_s):.0f}"
                            " s more (its window still holds the flagged samples)")
                status = max(status, HealthStatus.WARN)
            out.append(replace(h, status=status, message="; ".join(msgs) if msgs else "ok",
                               evidence=reason or h.evidence))
        self._excluded = frozenset(excluded)
        if excluded:
            t, recent = self.last_windows
            self.last_windows = (t, [w for w in recent if w.sid not in excluded])
            windows = [w for w in windows if w.sid not in excluded]
        return windows, out

    def _observability(self, windows: list[RecentWindow]) -> Observability | None:
        """Which bridge modes of the band the healthy sensors observe (observability.py):
        healthy = in this update's spectra and not diagnosed faulty."""
        if not self.modes:
            return None
        p = self.params
        lay = self._layout
        if lay is None or lay.minimum != p.observability_min or self._layout_band != (
                p.band_lo_hz, p.band_hi_hz):
            self._layout_band = (p.band_lo_hz, p.band_hi_hz)
            lay = self._layout = ObservabilityLayout.build(
                list(self._buffers), self._fractions, self.modes, self._layout_band,
                p.observability_min)
        healthy_ids = {w.sid for w in windows}
        faults = self._faults
        n = len(lay.sensor_ids)
        healthy = [sid in healthy_ids and sid not in faults for sid in lay.sensor_ids]
        noise = np.fromiter((self._noise_acc.get(sid, math.nan) for sid in lay.sensor_ids),
                            dtype=float, count=n)
        return observe(lay, healthy, noise)

    def _collect(self, now_s: float) -> tuple[list[RecentWindow], list[SensorHealth], dict[str, str]]:
        p = self.params
        windows: list[RecentWindow] = []
        health: list[SensorHealth] = []
        recent: list[RecentWindow] = []
        flags: dict[str, str] = {}  # sensor -> constant / stuck (health.py)
        self.last_windows = (now_s, recent)
        # the windows first (each sensor's buffer on its own, in the same order of calls), so
        # that the spike clipping of the full ones is one call for all
        read: list[tuple[np.ndarray, float, float, Any] | None] = []
        bufs = list(self._buffers.values())
        for buf in bufs:
            buf.confirm_gaps(now_s)
            last_t = buf.last_sample_time_s
            stale = last_t is None or now_s - last_t > p.stale_timeout_s
            read.append(None if stale else buf.window_with_mask())
        full = [i for i, r in enumerate(read) if r is not None and r[2] >= p.min_fill]
        clipped = dict(zip(full, clip_spikes_many([read[i][0] for i in full])))  # type: ignore[index]
        edges = dict(zip(full, _flat_or_saturated_many([read[i][0] for i in full])))  # type: ignore[index]
        # the clipping of each filling window's samples with data (the safety path judges them)
        filling = [i for i, r in enumerate(read) if r is not None and r[2] < p.min_fill
                   and r[3].any()]
        filling_clips = dict(zip(filling, _clippings_many(
            [read[i][0][read[i][3]] for i in filling],  # type: ignore[index]
            [bufs[i].factor for i in filling])))
        self.clipping = {}
        # the newest stale_timeout_s of each fresh window (health.py: a stuck sensor)
        fresh = [i for i, r in enumerate(read) if r is not None]
        tails = dict(zip(fresh, constant_tails(
            [read[i][0] for i in fresh],  # type: ignore[index]
            [int(math.ceil(p.stale_timeout_s * bufs[i].fsd_hz)) for i in fresh])))
        for i_buf, (sid, buf) in enumerate(self._buffers.items()):
            cfg = self.sensors[sid]
            c = buf.counters
            prev = self._seen_counters.get(sid, (0, 0, 0, 0))
            now_counts = (c.nan_dropped, c.out_of_order + c.late_dropped, c.duplicates, c.gaps)
            self._seen_counters[sid] = now_counts
            status, msgs = HealthStatus.OK, []
            evidence = ""
            fill = 0.0
            last_t = buf.last_sample_time_s
            recent_error = bool(buf.last_error) and buf.error_serial != self._seen_errors.get(sid)
            self._seen_errors[sid] = buf.error_serial
            if read[i_buf] is None:  # stale (as judged above)
                status = HealthStatus.STALE
                evidence = "stale"
                msgs.append("no samples" if last_t is None
                            else f"no samples for {now_s - last_t:.3g} s")
            else:
                x, t_first, fill, ok = read[i_buf]  # type: ignore[misc]
                if len(x):  # the safety path reads the same windows (RecentWindow.valid())
                    recent.append(RecentWindow(sid, x, buf.fsd_hz, buf.fs_hz, buf.factor,
                                               t_first, ok, cfg.x_m, cfg.mode_shape))
                if tails[i_buf] and (fill < p.min_fill or not edges[i_buf][0]):
                    # the newest stale_timeout_s are one value: no news, as from a silent sensor
                    flags[sid] = evidence = "stuck"
                    status = HealthStatus.ERROR
                    msgs.append(f"signal constant for the last {p.stale_timeout_s:g} s "
                                "(stuck sensor?)")
                elif fill < p.min_fill:
                    evidence = "filling"
                    status = HealthStatus.WARN
                    msgs.append(f"window filling ({100 * fill:.0f} %)")
                    # the levels for the safety path, which judges partial windows
                    clip = filling_clips.get(i_buf)
                    if clip is not None:
                        self.clipping[sid] = clip
                        msgs.append(_clipping_note(clip))
                else:
                    xc, n_clip = clipped[i_buf]
                    flat, sat = edges[i_buf]
                    if flat:
                        flags[sid] = evidence = "constant"
                        status = HealthStatus.ERROR
                        msgs.append("signal is constant (dead sensor?)")
                    else:
                        clip = find_clipping(x, buf.factor) if sat else None
                        if clip is not None:
                            self.clipping[sid] = clip
                            status = (HealthStatus.ERROR if clip.beyond_use
                                      else HealthStatus.WARN)
                            msgs.append(_clipping_note(clip))
                        elif sat:
                            status = HealthStatus.WARN
                            msgs.append("signal clipped at its extremes (saturation?)")
                        if n_clip:
                            # isolated spikes (heavy vehicles, glitches) are normal: note them;
                            # warn only when more than 1 % of the window is clipped
                            if n_clip > 0.01 * len(x):
                                status = max(status, HealthStatus.WARN)
                            msgs.append(f"{n_clip} spike(s) clipped")
                        assert buf.fs_hz is not None
                        windows.append(RecentWindow(sid, xc, buf.fsd_hz, buf.fs_hz, buf.factor,
                                                    t_first, None, cfg.x_m, cfg.mode_shape))
            labels = ("NaN/inf dropped", "late/out-of-order", "duplicates", "gaps")
            for label, a, b in zip(labels, now_counts, prev):
                if a > b:
                    msgs.append(f"{a - b} {label}")
                    if status == HealthStatus.OK:
                        status = HealthStatus.WARN
            if recent_error:
                msgs.append(buf.last_error)
                if "rate" in buf.last_error:  # a wrong rate is a configuration error
                    status = HealthStatus.ERROR
            clip_now = self.clipping.get(sid)
            health.append(SensorHealth(
                sid, status, "; ".join(msgs) if msgs else "ok", c.samples, c.nan_dropped,
                c.out_of_order, c.duplicates, c.gaps, c.rate_mismatch, c.late_dropped,
                last_t, fill, buf.fs_hz, c.rate_changes, evidence=evidence,
                clipped_fraction=0.0 if clip_now is None else float(clip_now.fraction_clipped),
                saturated_beyond_use=clip_now is not None and bool(clip_now.beyond_use),
            ))
        return windows, health, flags

    def _peaks(self, windows: list[RecentWindow]) -> list[_Peak]:
        p = self.params
        band = (p.band_lo_hz, p.band_hi_hz)
        # group sensors with equal window length and rate: one matrix FFT per group
        groups: dict[tuple[int, float], list[int]] = {}
        for i, w in enumerate(windows):
            groups.setdefault((len(w.x), w.fsd), []).append(i)
        keys = list(groups)
        rows, scales, powers, freqs = {}, {}, {}, {}
        for key in keys:
            n, fsd = key
            xw, scale = windowed_rows(np.stack([windows[i].x for i in groups[key]]))
            spec = np.fft.rfft(xw, axis=1) * scale
            # complex once per update: a real matrix times a complex vector casts the matrix on
            # every call (the same values and product, ten times the cost at 9000 samples)
            rows[key], scales[key] = xw.astype(complex), scale
            powers[key] = spec.real**2 + spec.imag**2
            freqs[key] = np.fft.rfftfreq(n, 1.0 / fsd)
        ref_key = keys[0]
        ref = Spectrum(freqs[ref_key], np.zeros(0, dtype=complex), ref_key[1] / ref_key[0],
                       ref_key[0], ref_key[1])
        total = np.zeros(len(freqs[ref_key]))
        for key in keys:
            if key == ref_key:
                total += powers[key].sum(axis=0)
            else:
                for pw in powers[key]:
                    total += np.interp(freqs[ref_key], freqs[key], pw)
        lo, hi = band_bins_n(ref.df_hz, len(total), band)
        band_peaks = spectral_peaks(total, ref.df_hz, lo, hi, p.max_tracks, p.min_peak_ratio)
        ks = band_peaks.bins.tolist()
        # beyond the band: motion of no configured mode (guard.py), up to the lowest Nyquist
        gks = guard_peaks(total, ref.df_hz, p.band_hi_hz, p.guard_hi_hz,
                          min(key[1] for key in keys), ks)
        if not ks and not gks:
            return []
        # every peak's interpolated frequency at once (the band's, then the guard band's)
        f_band = band_peaks.frequency_hz.tolist()
        f_guard = interpolate_peaks(total, np.array(gks, dtype=np.intp), ref.df_hz)[0].tolist()
        self._peak_hz = (list(zip(f_band + f_guard, total[ks + gks].tolist()))
                         if self.clipping else [])
        self._power = (ref.df_hz, total)
        t_first = np.array([w.t_first for w in windows])
        # the sensors' (rate, decimation) pairs: what every _shape_at of this update needs
        distinct: dict[tuple[float, int], int] = {}
        rate_of = np.array([distinct.setdefault((w.fs, w.factor), len(distinct)) for w in windows],
                           dtype=np.intp)
        self._spectra = _Spectra(windows, keys, groups, rows, scales, t_first,
                                 list(distinct), rate_of, {})
        self._sat_inflation = {}
        # the shapes at the band's and the guard band's peaks, measured together (the tracks'
        # history references once the association knows which tracks are seen: _associate)
        self._measure_shapes(f_band + f_guard)
        if gks:
            self._unmodelled = self._guard(gks, f_guard, total, ref, keys, groups, powers,
                                           windows)
        if not ks:
            return []
        band_power = float(total[lo:hi].sum())
        floor_all = noise_floor_power(total, lo, hi, peak_exclusions(ks))
        # per-sensor noise floors (amplitude-scaled power per bin) and band rms
        floors = np.zeros(len(windows))
        rms = np.zeros(len(windows))
        for key in keys:
            df = key[1] / key[0]
            slo, shi = band_bins_n(df, powers[key].shape[1], band)
            mask = exclusion_mask(powers[key].shape[1], slo, shi, ks, ref.df_hz, df)
            idx = groups[key]
            floors[idx] = median_rows(powers[key][:, mask]) / math.log(2.0)
            rms[idx] = np.sqrt(powers[key][:, slo:shi].sum(axis=1) / 3.0)
        accel_rms = float(np.mean(rms))
        peaks: list[_Peak] = []
        # the tracks in an event so far (a peak near one is judged as part of that event)
        events = [(tr.f, max(p.track_gate_hz, 3.0 * math.sqrt(tr.p_f))) for tr in self._tracks
                  if tr.state != TrackState.QUIET]
        noise_acc = np.sqrt(floors / 2.0)  # (each peak's noise: this over its (2 pi f)^2)
        ids = tuple(w.sid for w in windows)
        fit_sensors = _fit_sensors(windows)  # (the modal fits' key: once for every peak)
        self._noise_acc.update(zip(ids, noise_acc.tolist()))  # (the observability's noise)
        for k, f in zip(ks, f_band):
            mode_index = match_mode(f, self.modes, p.mode_match_rel_tol)
            c_m = self._shape_at(f)
            omega2 = (2.0 * np.pi * f) ** 2
            sig_m = noise_acc / omega2
            if self._sat_inflation:  # a clipped sensor's fit is noisier (saturation.fit_tones)
                infl, sig_fit = self._sat_inflation[f]
                sig_m = np.maximum(sig_m * infl, sig_fit)
            amp = np.abs(c_m)
            fit = self._modal_fit(f, mode_index, windows, c_m, sig_m,
                                  in_event=any(abs(f - fe) <= g for fe, g in events),
                                  sensors=fit_sensors)
            a, a_std = fit.amplitude_m, fit.amplitude_std_m
            snr = float(total[k] / floor_all) if floor_all > 0 else math.inf
            snr_db = 10 * math.log10(snr) if snr > 0 else -math.inf
            dom = float(total[max(k - DOMINANCE_HALF_BINS, 0): k + DOMINANCE_HALF_BINS + 1].sum())
            cv = math.nan  # measured below, once the dominance is known
            best_sensor = argmax_measured(amp / np.maximum(sig_m, 1e-300))
            f_std = frequency_std_hz(snr, ref.n / ref.fs_hz, HANN3_EFFICIENCY)
            phase = reference_phases(c_m)[1]  # (the reference sensor's exactly 0)
            peaks.append(_Peak(f, f_std, a, a_std, dom, snr_db, cv, mode_index, ids,
                               tuple(amp.tolist()), sensor_phase=tuple(phase.tolist()), fit=fit,
                               shape_note=describe_fit(fit, f, mode_index, self.modes, ids),
                               best_sensor=best_sensor))
        # Dominance: narrow-band energy over the broadband background of the band. Other peaks
        # that are themselves VIV-sized are not background (simultaneous lock-in of two modes
        # must not make each look "not dominant"); small peaks (ambient modes) are.
        big = sum(pk.dominance for pk in peaks if pk.a >= p.amplitude_off_m)
        for pk in peaks:
            other = big - (pk.dominance if pk.a >= p.amplitude_off_m else 0.0)
            denom = band_power - other
            pk.dominance = min(pk.dominance / denom, 1.0) if denom > 0 else 0.0
        for pk in peaks:
            pk.accel_rms = accel_rms
            # the envelope steadiness of VIV-sized, dominant peaks (the only ones it can decide)
            if (pk.a >= amplitude_gate_m(pk.f, p.accel_rms_off_ms2, p.amplitude_off_m)
                    and pk.dominance >= p.dominance_off):
                w = windows[pk.best_sensor]
                pk.cv = envelope_cv(w.x, w.fsd, pk.f, max(2.5 * ref.df_hz, 0.01))
        return peaks

    def _guard(self, gks: Sequence[int], f_guard: Sequence[float], total: np.ndarray,
               ref: Spectrum, keys: list, groups: dict, powers: dict,
               windows: list[RecentWindow]) -> list[Unmodelled]:
        """The guard band's peaks (bins ``gks`` of ``total``, interpolated at ``f_guard``) as
        :class:`~vivride_ros.
        estimation.guard.Unmodelled` motion: every sensor's amplitude at the interpolated
        frequency (:meth:`_shape_at`), each sensor's noise from its own spectrum's median over
        the guard band (not the band's: traffic lives there), combined by the modal fit with the
        configured mode matched there if any (else the floor, with the 1-sigma of a floor
        without a shape). Only motion of at least the release gate (``accel_rms_off_ms2`` /
        ``amplitude_off_m``) whose envelope is steady at the sensor that shows it best
        (:func:`~vivride_ros.estimation.guard.steady_envelope`: not a heavy vehicle's burst) is
        kept."""
        p = self.params
        top = guard_top_hz(p.guard_hi_hz, min(key[1] for key in keys))
        noise = np.zeros(len(windows))
        for key in keys:
            df = key[1] / key[0]
            glo = band_bins_n(df, powers[key].shape[1], (0.0, p.band_hi_hz))[1]
            ghi = band_bins_n(df, powers[key].shape[1], (0.0, top))[1]
            mask = exclusion_mask(powers[key].shape[1], max(glo - 3, 2), ghi, gks, ref.df_hz, df,
                                  fallback=False)
            if mask.any():
                noise[groups[key]] = np.sqrt(median_rows(powers[key][:, mask]) / math.log(2.0)
                                             / 2.0)
        floor_all = noise_floor_power(total, max(band_bins_n(ref.df_hz, len(total), (
            0.0, p.band_hi_hz))[1] - 3, 2), band_bins_n(ref.df_hz, len(total), (0.0, top))[1],
            peak_exclusions(gks))
        ids = tuple(w.sid for w in windows)
        out = []
        for k, f in zip(gks, f_guard):
            c_m = self._shape_at(f)
            sig_m = noise / (2.0 * np.pi * f) ** 2
            if self._sat_inflation:
                infl, sig_fit = self._sat_inflation[f]
                sig_m = np.maximum(sig_m * infl, sig_fit)
            mode_index = match_mode(f, self.modes, p.mode_match_rel_tol)  # a mode beyond the band
            fit = self._modal_fit(f, mode_index, windows, c_m, sig_m, record_evidence=False)
            if fit.amplitude_m < amplitude_gate_m(f, p.accel_rms_off_ms2, p.amplitude_off_m):
                continue
            best = argmax_measured(np.abs(c_m) / np.maximum(sig_m, 1e-300))
            if not steady_envelope([windows[best].x], windows[best].fsd, f):
                continue  # a heavy vehicle's burst, not a tone
            snr = float(total[k] / floor_all) if floor_all > 0 else math.inf
            f_std = frequency_std_hz(snr, ref.n / ref.fs_hz, HANN3_EFFICIENCY)
            out.append(Unmodelled(guard_key(f), f, f_std, fit.amplitude_m, fit.amplitude_std_m,
                                  ids, tuple(np.abs(c_m).tolist()), False, mode_index,
                                  mode_label(self.modes, mode_index) if mode_index >= 0 else ""))
        return out

    def _shape_at(self, f: float) -> np.ndarray:
        """Every sensor's complex displacement amplitude at ``f``, m, in this update's windows
        (windowed DTFT, block-mean gain corrected, phase referenced to absolute time zero): the
        measured deflection shape at ``f``. The update's frequencies known in advance are
        measured together (:meth:`_measure_shapes`); another one on its own."""
        sp = self._spectra
        assert sp is not None
        got = sp.known.get(f)
        if got is None:
            self._measure_shapes([f])
            got = sp.known[f]
        return got

    def _measure_shapes(self, freqs: Sequence[float]) -> None:
        """The deflection shapes at the frequencies ``freqs`` (Hz) not yet measured in this
        update, into ``self._spectra.known``: one DTFT matrix product per group of windows
        (:mod:`~vivride_ros.estimation.shapes`), each clipped sensor refitted per frequency."""
        if not freqs:  # (nothing asked: also an update without peaks, hence without spectra)
            return
        sp = self._spectra
        assert sp is not None
        fs = list(dict.fromkeys(f for f in freqs if f not in sp.known))
        if not fs:
            return
        f_arr = np.array(fs, dtype=float)
        if len(sp.keys) == 1:  # one group (the usual case): its rows are every window's
            key = sp.keys[0]
            c = windowed_dtfts(sp.rows[key], self._kernels.matrix(fs, *key), sp.scales[key])
        else:
            c = np.empty((len(sp.windows), len(fs)), dtype=complex)
            for key in sp.keys:
                kernels = self._kernels.matrix(fs, *key)
                c[sp.groups[key]] = windowed_dtfts(sp.rows[key], kernels, sp.scales[key])
        # one evaluation per distinct (rate, decimation), taken by every window of it
        gains = block_mean_gains(f_arr, sp.rates)[sp.rate_of]
        if self.clipping:
            for j, f in enumerate(fs):
                c[:, j] = self._clipped_at(f, sp.windows, c[:, j])
                infl, sig = self._sat_inflation[f]  # (the fit's own 1-sigma as a displacement)
                self._sat_inflation[f] = (infl, sig / gains[:, j] / (2.0 * np.pi * f) ** 2)
        out = displacement_shapes(c, sp.t_first, gains, f_arr)
        out.flags.writeable = False  # shared by the callers of this update
        sp.known.update(zip(fs, out))

    def _clipped_at(self, f: float, windows: Sequence[RecentWindow], c: np.ndarray) -> np.ndarray:
        """``c`` (the windowed DTFTs at ``f``) with each clipped sensor's amplitude fitted to its
        unclipped samples (:func:`~vivride_ros.estimation.saturation.fit_tones`, jointly with
        this update's other peaks more than two bins away and no harmonic of ``f``), and the
        noise inflation of each sensor at ``f`` kept for :meth:`_peaks`. At a harmonic of another
        peak (:func:`~vivride_ros.estimation.saturation.harmonic_order`) a clipped sensor
        measures nothing: NaN, left out of the modal fit. A sensor saturated beyond use, or whose
        fit the unclipped samples cannot determine, keeps its DTFT: a lower bound (the clipped
        tone's fundamental is below the tone), which the modal fit uses for the floor only."""
        c = c.copy()
        infl, sig = np.ones(len(windows)), np.zeros(len(windows))
        df, total = self._power  # (a harmonic comes from a stronger tone: the power at f)
        power = float(np.interp(f / df, np.arange(len(total)), total))
        for i, w in enumerate(windows):
            clip = self.clipping.get(w.sid)
            if clip is None or clip.beyond_use:
                continue
            tol = 2.0 * w.fsd / len(w.x)  # two bins
            if any(harmonic_order(f, g, tol) for g, pw in self._peak_hz if pw > power):
                c[i] = complex(math.nan, math.nan)  # at a harmonic of a tone: measures nothing
                continue
            others = [g for g, pw in self._peak_hz if abs(g - f) > tol
                      and not (pw < power and harmonic_order(g, f, tol))]
            amp, inflation, sigma = fit_tones(w.x, clip.usable, w.fsd, [f, *others], clip)
            if math.isfinite(inflation[0]):
                c[i] = amp[0]
                infl[i] = max(float(inflation[0]), 1.0)
                sig[i] = float(sigma[0])
        self._sat_inflation[f] = (infl, sig)
        return c

    def _modal_fit(self, f: float, mode_index: int, windows: Sequence[Any], c_m: np.ndarray,
                   sig_m: np.ndarray, record_evidence: bool = True,
                   in_event: bool = False,
                   sensors: tuple[tuple[str, float | None], ...] | None = None) -> ModalFit:
        """The sensors combined for one set of per-sensor complex amplitudes ``c_m`` (m) with
        noise ``sig_m`` at frequency ``f`` (the one call of :func:`modal_fit`). With
        ``record_evidence`` the sensors' gains against the others feed the fault evidence when
        the amplitudes are VIV-sized (pass False for a second estimate of the same data).
        ``in_event``: the frequency belongs to a track in onset, locked or decaying; only there
        is a misfit a model fault (a quiet peak's shape holds its neighbours' responses) and the
        standing wave (:class:`~vivride_ros.estimation.modeshape.WaveFamily`) one of its
        explanations. ``sensors``: ``windows``' (id, configured mode shape) pairs when the caller
        has them (one tuple per update for all its peaks)."""
        p = self.params
        near = modes_near(f, self.modes, p.shape_search_rel_tol)
        if mode_index >= 0 and mode_index not in near:
            near.append(mode_index)
        if sensors is None:
            sensors = _fit_sensors(windows)
        cands, bad_shape, bad_floor, wave = self._fit_inputs(
            sensors, tuple(near), mode_index, mode_index >= 0 and in_event)
        viv_sized = record_evidence and float(np.max(np.abs(c_m))) >= p.amplitude_off_m
        fit = modal_fit(c_m, sig_m, cands, mode_index, have_model=bool(self.modes),
                        shape_untrusted=bad_shape, floor_untrusted=bad_floor,
                        mac_warn=p.shape_mac_warn, with_gains=viv_sized, wave=wave,
                        unshaped=mode_index < 0 and far_from_modes(f, self.modes))
        if viv_sized and fit.checkable and fit.floor_m >= p.amplitude_off_m:
            for w, g in zip(windows, fit.gains):
                self._evidence.add(w.sid, g)
        return fit

    def _fit_inputs(self, sensors: tuple[tuple[str, float | None], ...], near: tuple[int, ...],
                    mode_index: int, with_wave: bool
                    ) -> tuple[ShapeStack, np.ndarray, np.ndarray, WaveFamily | None]:
        """What :func:`modal_fit` gets besides the amplitudes, for the sensors ``sensors`` ((id,
        configured mode shape) in amplitude order): the candidate shapes of the modes ``near``
        (the matched one with the configured values; a
        :class:`~vivride_ros.estimation.modeshape.ShapeStack`), the sensors whose shape (and floor) the
        diagnosed faults leave out, and the standing waves of the matched mode (``with_wave``).
        A function of its arguments and of the faults (``self._faults``, the key's last part):
        kept while those repeat (bounded: ``MAX_FIT_INPUTS`` entries, then afresh)."""
        key = (sensors, near, mode_index, with_wave, self._faults_key, self._lower_bound)
        got = self._fit_cache.get(key)
        if got is not None:
            return got
        sids = [sid for sid, _ in sensors]
        cands = []
        for j in near:
            psi = np.array([self._psi[sid][j] for sid in sids])
            if j == mode_index:
                psi = np.array([shape if shape is not None else v
                                for (_, shape), v in zip(sensors, psi)])
            psi.flags.writeable = False
            cands.append(ShapeCandidate(j, psi, self.modes[j].antinode_value))
        bad_shape = np.array([sid in self._faults or sid in self._lower_bound
                              for sid in sids], dtype=bool)
        bad_floor = np.array([sid in self._faults and self._faults[sid].over_reads
                              for sid in sids], dtype=bool)
        bad_shape.flags.writeable = bad_floor.flags.writeable = False
        wave = None if mode_index < 0 or not with_wave else wave_family(
            self.modes[mode_index], np.array([self.sensors[sid].x_m for sid in sids]))
        if len(self._fit_cache) >= MAX_FIT_INPUTS:
            self._fit_cache.clear()
        # (stacked once: what modal_fit derives from the shapes alone is kept with them)
        got = self._fit_cache[key] = (ShapeStack(cands), bad_shape, bad_floor, wave)
        return got

    def _set_faults(self, faults: dict[str, SensorFault]) -> None:
        """The diagnosed faults in force (and their key for :meth:`_fit_inputs`)."""
        self._faults = faults
        self._faults_key = tuple((sid, f.over_reads) for sid, f in faults.items())

    def combine_now(self, f: float, mode_index: int, windows: Sequence[Any], c_m: np.ndarray,
                    sig_m: np.ndarray, in_event: bool = False) -> ModalFit:
        """The safety path's sensor combination (:mod:`~vivride_ros.estimation.nowcast`): the
        same :func:`modal_fit` as the long-window estimate (floor at the largest sensor
        amplitude, shape check, conservative amplitude on a misfit), without feeding the fault
        evidence a second time. ``windows``: objects with ``sid`` and ``mode_shape``;
        ``in_event`` as for the long window (the component's track is not quiet).

        Here a VIV-sized motion (a sensor amplitude of now >= ``amplitude_off_m``) counts as in
        an event whatever its track's state: the closure is judged on this amplitude, and a
        lock-in grows through the closure amplitude before the classifier declares it (a quiet
        track's neighbours' responses are below that size). Without it, a growing lock-in
        against a wrong configured shape was judged on the largest sensor amplitude (the
        floor: 0.951 of the antinode at the finite-element case's sensors) until classified,
        its standing wave tried only after (bench/bench_coverage.py ``fallback``)."""
        big = bool(c_m.size) and float(np.nanmax(np.abs(c_m))) >= self.params.amplitude_off_m
        return self._modal_fit(f, mode_index, windows, c_m, sig_m, record_evidence=False,
                               in_event=in_event or big)

    def _with_fault(self, h: SensorHealth) -> SensorHealth:
        """``h`` with the sensor's diagnosed configuration fault (if any) named, as an ERROR."""
        fault = self._faults.get(h.sensor_id)
        if fault is None:
            return h
        msg = fault.describe() if h.message == "ok" else f"{h.message}; {fault.describe()}"
        return replace(h, status=max(h.status, HealthStatus.ERROR), message=msg,
                       evidence=h.evidence or "faulty")

    def _associate(self, peaks: list[_Peak], now_s: float) -> None:
        p = self.params
        dt = 0.0 if self._last_update_s is None else max(now_s - self._last_update_s, 0.0)
        for tr in self._tracks:
            tr.p_f = predict_variance(tr.p_f, p.freq_process_std_hz, dt)
            tr.p_a = predict_variance(tr.p_a, p.amp_process_rel * max(
                tr.a, p.amplitude_off_m * 0.1), dt)
            tr.seen = False
        trs = self._tracks
        pairs = associate([tr.f for tr in trs], [tr.p_f for tr in trs],
                          [tr.track_id for tr in trs], [pk.f for pk in peaks],
                          [pk.f_std for pk in peaks], p.track_gate_hz)
        used_p = set()
        for i, j in pairs:
            used_p.add(j)
            self._observe(trs[i], peaks[j], now_s)
        for j, pk in enumerate(peaks):
            if j not in used_p:
                tr = _Track(self._next_id, pk.f, pk.f_std**2, pk.a, pk.a_std**2, now_s,
                            state_since=now_s)
                self._next_id = (self._next_id % 0xFFFFFFFF) + 1
                self._observe(tr, pk, now_s, new=True)
                self._tracks.append(tr)
        # the history shapes the seen tracks' _record will ask for, measured together
        self._measure_shapes([self._history_reference_hz(tr) for tr in self._tracks if tr.seen])
        for tr in self._tracks:
            self._advance(tr, now_s)
        keep = [tr for tr in self._tracks
                if not (tr.state == TrackState.QUIET and now_s - tr.t_last > p.track_timeout_s)]
        if len(keep) > 2 * p.max_tracks:
            active = [t for t in keep if t.state != TrackState.QUIET]
            quiet = sorted((t for t in keep if t.state == TrackState.QUIET),
                           key=lambda t: (-t.t_last, -t.a, t.track_id))
            keep = active + quiet[: max(2 * p.max_tracks - len(active), 0)]
        keep.sort(key=lambda t: t.track_id)
        self._tracks = keep

    def _observe(self, tr: _Track, pk: _Peak, now_s: float, new: bool = False) -> None:
        if not new:
            tr.f, tr.p_f = kalman_update(tr.f, tr.p_f, pk.f, pk.f_std**2)
            tr.a, tr.p_a = kalman_update(tr.a, tr.p_a, pk.a, pk.a_std**2)
        if pk.fit is not None and tr.a < pk.fit.floor_m:
            # the physical floor binds the filtered estimate too (growth: the filter lags)
            tr.a = pk.fit.floor_m
            tr.p_a = max(tr.p_a, pk.fit.floor_std_m**2)
        tr.t_last = now_s
        tr.seen = True
        tr.f_peak = pk.f
        tr.mode_index = pk.mode_index
        tr.dominance = pk.dominance
        tr.cv = pk.cv
        tr.snr_db = pk.snr_db
        tr.accel_rms = pk.accel_rms
        tr.sensor_ids = pk.sensor_ids
        tr.sensor_amp = pk.sensor_amp
        tr.sensor_phase = pk.sensor_phase
        tr.fit = pk.fit
        tr.shape_note = pk.shape_note

    def _record(self, tr: _Track, now_s: float, window_on: bool) -> None:
        """Append this update's observation to the track's history.

        The phasor is the measured deflection shape at the segment's fixed reference frequency,
        projected on the segment's reference shape, so that phases compare across updates. A
        new segment starts when the sensors in use change or the track's frequency leaves the
        reference by more than half a bin (the phasor would lose the tone). Entries older than
        the track's slow span are dropped."""
        p = self.params
        assert self._spectra is not None
        ids = tr.sensor_ids
        if self._new_segment(tr):
            tr.hist_segment += 1
            tr.hist_f_ref = float(tr.f)
            c = _measured(self._shape_at(tr.hist_f_ref))
            norm = float(np.linalg.norm(c))
            tr.hist_u = c / norm if norm > 0 else np.ones(len(c)) / math.sqrt(max(len(c), 1))
            tr.hist_ids = ids
        z = complex(np.vdot(tr.hist_u, _measured(self._shape_at(tr.hist_f_ref))))
        fit = tr.fit
        entry = (now_s, z, float(tr.a), float(tr.f_peak),
                 True if fit is None else bool(fit.shape_ok),
                 False if fit is None else bool(fit.checkable), window_on, tr.hist_segment)
        t, seg, on = tr.hist.col("t"), tr.hist.col("segment"), tr.hist.col("on")
        # keep entries >= HISTORY_STEP_S apart, but never merge into the first entry of a run of
        # the one-window criteria (the persistence counts from its time) or of a segment
        if (len(t) >= 2 and now_s - t[-2] < HISTORY_STEP_S
                and seg[-2] == seg[-1] == tr.hist_segment and on[-2] == on[-1] == window_on):
            tr.hist.merge_last(*entry)
        else:
            tr.hist.append(*entry)
        # one window beyond the slowest span (a prior's longer one): the span is measured from
        # an entry's time
        tr.hist.prune(now_s, p.history_keep_s(tr.f, self._scale(tr).time_scale),
                      MAX_HISTORY_ENTRIES)

    def _new_segment(self, tr: _Track) -> bool:
        """This update starts a new segment of ``tr``'s history (:meth:`_record`): none yet,
        other sensors, or the frequency more than half a bin from the segment's reference."""
        return (tr.hist_u is None or tr.sensor_ids != tr.hist_ids
                or abs(tr.f - tr.hist_f_ref) > 0.5 / self.params.window_s)

    def _history_reference_hz(self, tr: _Track) -> float:
        """The frequency, Hz, of the shape :meth:`_record` projects ``tr``'s observation of this
        update from: the segment's reference, or the track's frequency where one starts."""
        return float(tr.f) if self._new_segment(tr) else tr.hist_f_ref

    def _scale(self, tr: _Track) -> PersistenceScale:
        """The update's prior scale of the persistence curve for ``tr``'s bridge mode."""
        return _NO_SCALE if self._prior is None else self._prior.scale(tr.mode_index)

    def _decision_evidence(self, tr: _Track, now_s: float, window: tuple[bool, bool, bool, bool],
                           gate_m: float) -> DecisionEvidence:
        """Which criteria hold (see TrackerParams and :mod:`~vivride_ros.estimation.evidence`):
        the span judged is :func:`~vivride_ros.estimation.evidence.held_span` (its requirement
        scaled by the update's prior); below the evidence amplitude (``evidence_amplitude_multiple``
        times the fast one) its history must also show a tone."""
        p = self.params
        sc = self._scale(tr)
        scale, fast = sc.time_scale, p.amplitude_on_m * sc.amplitude_scale
        top = fast * p.evidence_amplitude_multiple
        start, persistence, required, held = held_span(
            tr.hist, now_s, tr.f, fast_amplitude_m=fast, onset_min_s=p.onset_min_s,
            slow_tau=p.persistence_slow_tau, damping_ratio_min=p.damping_ratio_min, scale=scale,
            evidence_amplitude_m=top, span_min_tau=p.span_min_tau)
        ev = DecisionEvidence(gate_m=gate_m, window=window, persistence_s=persistence,
                              required_s=required, held_amplitude_m=held, persistence_scale=scale)
        if start < 0 or held >= top or persistence < required:
            # the fast path (one-window criteria and onset_min_s), or not yet due
            return ev
        st = history_statistics(tr.hist, start)
        fstd_rel = st.frequency_std_hz / (p.damping_ratio_min * tr.f)
        shape = tr.hist.col("shape_ok")[start:]
        span = (st.coherence >= p.span_coherence_min,
                st.envelope_cv <= p.span_envelope_cv_max,
                fstd_rel <= p.span_frequency_std_max,
                bool(shape.all()))
        return replace(ev, span=span, coherence=st.coherence, span_envelope_cv=st.envelope_cv,
                       frequency_std_rel=fstd_rel,
                       shape_checked=bool(tr.hist.col("checked")[start:].any()))

    def _still_tonal(self, tr: _Track, now_s: float) -> bool:
        """Below the fast amplitudes, whether an event goes on: over the last slow span of its
        history the phasors stay coherent (>= ``span_coherence_off``) and the peak frequency
        stable (std <= 2 ``span_frequency_std_max`` ``damping_ratio_min`` f; hysteresis of the
        onset's criteria). A buffeting burst that was declared at the fast amplitude decays with
        a wandering frequency and ends here; a small lock-in stays."""
        p = self.params
        if not len(tr.hist):
            return False
        t = tr.hist.col("t")
        start = int(np.searchsorted(t, now_s - p.slow_span_s(tr.f), side="left"))
        st = history_statistics(tr.hist, min(start, len(t) - 1))
        return (st.coherence >= p.span_coherence_off and st.frequency_std_hz
                <= 2.0 * p.span_frequency_std_max * p.damping_ratio_min * tr.f)

    def _advance(self, tr: _Track, now_s: float) -> None:
        """The criteria of this update for ``tr``, then its state machine QUIET -> ONSET ->
        LOCKED -> DECAYING -> QUIET (:mod:`~vivride_ros.estimation.state_machine`)."""
        p = self.params
        if tr.seen:
            gate_on = amplitude_gate_m(tr.f, p.accel_rms_on_ms2, p.amplitude_on_m)
            gate_off = amplitude_gate_m(tr.f, p.accel_rms_off_ms2, p.amplitude_off_m)
            window = (tr.a >= gate_on, tr.dominance >= p.dominance_on,
                      tr.cv <= p.envelope_cv_max, tr.snr_db >= p.min_snr_db)
            on = all(window)
            self._record(tr, now_s, on)
            tr.evidence = self._decision_evidence(tr, now_s, window, gate_on)
            declared = tr.evidence.declared
            sustain = tr.a >= gate_off and tr.dominance >= p.dominance_off
            # below the fast amplitudes an event lasts only while its history stays coherent
            # (computed only where it decides something: an active track)
            if tr.state != TrackState.QUIET and tr.a < p.amplitude_off_m and sustain:
                sustain = self._still_tonal(tr, now_s)
            strict = on  # the "onset criteria" whose absence lets DECAYING return to QUIET
            if tr.state == TrackState.DECAYING and tr.a < p.amplitude_on_m and strict:
                strict = self._still_tonal(tr, now_s)
        else:
            on = sustain = declared = strict = False
            tr.dominance = 0.0
            tr.hist.clear()
            tr.hist_u = None
            tr.evidence = None
        timers = run_timers(Timers(tr.on_since, tr.fail_since, tr.off_since), now_s, on,
                            sustain, strict)
        tr.on_since, tr.fail_since, tr.off_since = timers
        new = next_state(tr.state, tr.state_since, now_s, declared, timers, p.lock_min_s,
                         p.release_min_s, p.quiet_min_s)
        if new != tr.state:
            if tr.state == TrackState.QUIET:
                tr.event_start_s = now_s  # (QUIET -> ONSET: the event starts)
            elif new == TrackState.QUIET:
                tr.event_start_s = None
            tr.state, tr.state_since = new, now_s

    def _result(self, now_s: float, stale: bool, health: list[SensorHealth],
                n_ok: int, observability: Observability | None = None) -> TrackerResult:
        tracks = tuple(
            TrackEstimate(
                track_id=t.track_id, state=t.state, frequency_hz=float(t.f),
                frequency_std_hz=math.sqrt(max(t.p_f, 0.0)), amplitude_m=float(t.a),
                amplitude_std_m=math.sqrt(max(t.p_a, 0.0)), bridge_mode_index=t.mode_index,
                accel_rms_ms2=t.accel_rms, dominance=t.dominance, sensor_ids=t.sensor_ids,
                sensor_amplitude_m=t.sensor_amp, event_start_s=t.event_start_s,
                envelope_cv=t.cv, snr_db=t.snr_db, last_seen_s=t.t_last,
                evidence=t.evidence, **_shape_fields(t),
            )
            for t in self._tracks
        )
        active = [i for i, t in enumerate(tracks) if t.state != TrackState.QUIET]
        pool = active if active else list(range(len(tracks)))
        dominant = max(pool, key=lambda i: (tracks[i].amplitude_m, -i)) if pool else -1
        times = [h.last_sample_time_s for h in health if h.last_sample_time_s is not None]
        p = self.params
        in_band = tuple(
            Unmodelled(t.track_id, t.frequency_hz, t.frequency_std_hz, t.amplitude_m,
                       t.amplitude_std_m, t.sensor_ids, t.sensor_amplitude_m, in_band=True)
            for t in tracks if t.last_seen_s >= now_s
            and t.amplitude_m >= amplitude_gate_m(t.frequency_hz, p.accel_rms_on_ms2,
                                                  p.amplitude_on_m)
            and far_from_modes(t.frequency_hz, self.modes))
        return TrackerResult(
            time_s=now_s,
            newest_sample_time_s=max(times) if times else None,
            tracks=tracks,
            is_viv=any(t.state in (TrackState.ONSET, TrackState.LOCKED) for t in tracks),
            dominant_index=dominant,
            stale=stale,
            window_s=self.params.window_s,
            sensors_ok=n_ok,
            sensor_health=tuple(health),
            unknown_sensor_blocks=self._unknown_blocks,
            unknown_sensor_ids=tuple(self._unknown_ids),
            unmodelled=(*in_band, *self._unmodelled),
            observability=observability,
        )


def _shape_fields(t: _Track) -> dict[str, Any]:
    """The shape-check fields of TrackEstimate from a track's last observation."""
    fit = t.fit
    if fit is None:
        return {"sensor_phase_rad": t.sensor_phase}
    return {"shape_mac": fit.mac, "shape_residual": fit.residual,
            "best_mode_index": fit.best_mode_index, "best_mode_mac": fit.best_mode_mac,
            "shape_ok": fit.shape_ok, "sensor_phase_rad": t.sensor_phase,
            "amplitude_floor_m": fit.floor_m, "shape_note": t.shape_note}


def _fit_sensors(windows: Sequence[Any]) -> tuple[tuple[str, float | None], ...]:
    """The (id, configured mode shape) of each window: the sensors part of a modal fit's key."""
    return tuple((w.sid, w.mode_shape) for w in windows)


def _measured(c: np.ndarray) -> np.ndarray:
    """Complex amplitudes with the sensors that measured nothing (NaN) at 0."""
    return c if np.isfinite(c).all() else np.where(np.isfinite(c), c, 0.0)


def _clipping_note(clip: Clipping) -> str:
    """The diagnostic of a clipped window: the levels, how much is clipped, and whether the
    amplitude is recovered from the rest or only a lower bound."""
    head = (f"signal clipped at its extremes (saturation at {clip.describe()}, "
            f"{100 * clip.fraction_clipped:.0f} % of the window)")
    if clip.beyond_use:
        return (f"{head}: saturated beyond use, its amplitude is only a lower bound "
                "(sensor range too small for this motion?)")
    return f"{head}: amplitude fitted to the unclipped samples"


def _flat_or_saturated(x: np.ndarray) -> tuple[bool, bool]:
    """(constant signal, more than 1 % of samples sitting at the window's max or min)."""
    if len(x) == 0:
        return True, False
    lo, hi = float(x.min()), float(x.max())
    if hi - lo <= 1e-12 * max(abs(hi), 1.0):
        return True, False
    tol = 1e-9 * (hi - lo)
    at_edge = np.count_nonzero(x >= hi - tol) + np.count_nonzero(x <= lo + tol)
    return False, at_edge > 0.01 * len(x)


def _clippings_many(xs: Sequence[np.ndarray], factors: Sequence[int]) -> list[Clipping | None]:
    """``find_clipping(x, factor)`` of each window of ``xs``, asked only of those that
    :func:`_flat_or_saturated_many` (windows of one length at once) finds saturated (never a
    flat one): find_clipping's own test (a range above 1e-12 relative, more than
    ``SATURATED_FRACTION`` of the samples within ``EDGE_TOLERANCE`` of an edge), so the others'
    are None."""
    return [find_clipping(x, m) if sat else None
            for x, m, (_flat, sat) in zip(xs, factors, _flat_or_saturated_many(xs))]


def _flat_or_saturated_many(xs: Sequence[np.ndarray]) -> list[tuple[bool, bool]]:
    """:func:`_flat_or_saturated` of each array of ``xs``; arrays of one length at once (a
    row's min and max are its own, the counts exact: the same results)."""
    def many(rows: np.ndarray, _group: list[np.ndarray]) -> list[tuple[bool, bool]]:
        n = rows.shape[1]
        lo, hi = rows.min(axis=1), rows.max(axis=1)
        tol = 1e-9 * (hi - lo)
        at_edge = (np.count_nonzero(rows >= (hi - tol)[:, None], axis=1)
                   + np.count_nonzero(rows <= (lo + tol)[:, None], axis=1))
        flat = hi - lo <= 1e-12 * np.maximum(np.abs(hi), 1.0)
        return [(True, False) if f else (False, e > 0.01 * n)
                for f, e in zip(flat.tolist(), at_edge.tolist())]

    return per_length(xs, _flat_or_saturated, many)
