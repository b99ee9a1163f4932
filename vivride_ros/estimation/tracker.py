"""Streaming VIV tracker: blocks of samples in, tracked modes with a VIV state machine out.

Each :meth:`VivTracker.update` call
1. takes every usable sensor's latest window (block-mean decimated, gaps <= gap limit bridged),
2. computes Hann spectra, sums their power over sensors and picks peaks in the analysis band,
3. interpolates each peak (Hann 3-point, Grandke 1983) and measures every sensor's complex
   amplitude at that frequency (windowed DTFT, phase referenced to absolute time),
4. combines sensors by weighted least squares on the mode shape when the peak matches a bridge
   mode (:mod:`~vivride_ros.estimation.modeshape`), else takes the largest sensor amplitude,
5. associates peaks with tracks by frequency, smooths frequency and amplitude with scalar
   random-walk Kalman filters (which carry the 1-sigma uncertainties), and
6. advances each track's state machine QUIET -> ONSET -> LOCKED -> DECAYING -> QUIET with
   amplitude and dominance hysteresis and minimum durations.

The tracker is deterministic: the same sequence of calls gives the same results. Memory is
bounded: rings of fixed size per sensor and at most ``2 * max_tracks`` tracks.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from enum import IntEnum
from typing import Any

import numpy as np

from vivride_ros.estimation.buffer import MAX_SAMPLE_RATE_HZ, RATE_TOLERANCE, SensorBuffer
from vivride_ros.estimation.detector import (
    DEFAULT_AMPLITUDE_THRESHOLD_M,
    DEFAULT_BAND_HZ,
    DEFAULT_ENVELOPE_CV_MAX,
    DEFAULT_MIN_SNR_DB,
    DOMINANCE_HALF_BINS,
    HANN3_EFFICIENCY,
    MIN_CYCLES,
    band_bins_n,
    clip_spikes,
    find_peaks,
    frequency_std_hz,
)
from vivride_ros.estimation.modeshape import Mode, antinode_amplitude, as_mode, match_mode
from vivride_ros.estimation.sensors import MAX_SENSORS, SensorConfig
from vivride_ros.estimation.spectrum import (
    Spectrum,
    block_mean_gain,
    envelope_cv,
    hann_interpolate,
    noise_floor_power,
    windowed_rows,
)


class TrackState(IntEnum):
    """VIV state of a track (values as in vivride_msgs/VivMode)."""

    QUIET = 0
    ONSET = 1
    LOCKED = 2
    DECAYING = 3


class HealthStatus(IntEnum):
    """Per-sensor health (values as diagnostic_msgs/DiagnosticStatus levels)."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


#: Longest analysis window, s (a 10-minute baseline with margin; each sensor's ring holds it).
MAX_WINDOW_S = 1200.0
#: Longest reorder span, s (how late a block may come; the ring holds it beside the window).
MAX_REORDER_S = 120.0
#: Most peaks tracked per update.
MAX_TRACKS = 32


@dataclass(frozen=True)
class TrackerParams:
    """Tunable parameters of :class:`VivTracker` (exposed by the node as ROS parameters).

    Estimation: ``window_s`` analysis window, s (60-120 s resolves 0.08-0.6 Hz; it must hold
    >= 4 cycles of ``band_lo_hz``); ``update_period_s`` nominal update period, s (window overlap
    is ``1 - update_period_s / window_s``); ``band_lo_hz``/``band_hi_hz`` analysis band, Hz;
    ``max_tracks`` peaks per update; ``min_peak_ratio`` peak power over the noise floor to be a
    peak; ``track_gate_hz`` minimum association gate, Hz; ``track_timeout_s`` unobserved quiet
    tracks are dropped after this, s; ``freq_process_std_hz`` and ``amp_process_rel`` random-walk
    process noise per sqrt(s) (Hz, and fraction of the amplitude); ``mode_match_rel_tol`` relative
    frequency tolerance to match a bridge mode.

    Decision: onset needs amplitude >= ``amplitude_on_m``, dominance >= ``dominance_on``,
    envelope CV <= ``envelope_cv_max`` and SNR >= ``min_snr_db`` continuously for
    ``onset_min_s``; ONSET becomes LOCKED after ``lock_min_s`` more; an event is sustained while
    amplitude >= ``amplitude_off_m`` and dominance >= ``dominance_off`` (hysteresis) and decays
    when that fails for ``release_min_s``; DECAYING returns to QUIET after ``quiet_min_s``
    without the onset criteria (or re-locks when they hold for ``onset_min_s``).

    Ingest: ``gap_limit_s`` longer gaps reset the sensor's window; ``stale_timeout_s`` a sensor
    without samples this long is STALE; ``reorder_s`` how late a block may arrive and still be
    used; ``jitter_tolerance_s`` a block stamped within this of the expected time is taken as
    contiguous; ``min_fill`` fraction of the window a sensor must hold to be used;
    ``min_sensors`` usable sensors needed for a non-stale estimate.

    Default choices: the 3 cm amplitude gate (2 cm release) flags VIV before it matters for
    comfort (limits from ~5-10 cm at 0.3-0.5 Hz) and sits ~10x above the real Bergsoysund ambient
    response; ``dominance_on = 0.5`` and ``onset_min_s = 25`` come from
    bench/bench_estimation.py (false events vs buffeting level, lightly damped modes) while keeping
    detection within one window after the amplitude crosses the gate (about 75 s at 90 s windows).
    """

    window_s: float = 90.0
    update_period_s: float = 5.0
    band_lo_hz: float = DEFAULT_BAND_HZ[0]
    band_hi_hz: float = DEFAULT_BAND_HZ[1]
    amplitude_on_m: float = DEFAULT_AMPLITUDE_THRESHOLD_M
    amplitude_off_m: float = 0.02
    dominance_on: float = 0.5
    dominance_off: float = 0.3
    envelope_cv_max: float = DEFAULT_ENVELOPE_CV_MAX
    min_snr_db: float = DEFAULT_MIN_SNR_DB
    onset_min_s: float = 25.0
    lock_min_s: float = 30.0
    release_min_s: float = 15.0
    quiet_min_s: float = 30.0
    gap_limit_s: float = 2.0
    stale_timeout_s: float = 10.0
    reorder_s: float = 10.0
    jitter_tolerance_s: float = 0.02
    min_fill: float = 0.9
    min_sensors: int = 1
    max_tracks: int = 6
    min_peak_ratio: float = 10.0
    track_gate_hz: float = 0.012
    track_timeout_s: float = 60.0
    freq_process_std_hz: float = 2e-4
    amp_process_rel: float = 0.03
    mode_match_rel_tol: float = 0.05

    def __post_init__(self) -> None:
        def bad(name: str, rng: str) -> None:
            raise ValueError(f"TrackerParams.{name}: must be {rng}, got {getattr(self, name)!r}")

        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(f.name, "a finite number")
        positive = (
            "window_s", "update_period_s", "band_lo_hz", "band_hi_hz", "amplitude_on_m",
            "amplitude_off_m", "gap_limit_s", "stale_timeout_s", "track_gate_hz",
            "track_timeout_s", "mode_match_rel_tol", "jitter_tolerance_s",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                bad(name, "> 0")
        for name in ("onset_min_s", "lock_min_s", "release_min_s", "quiet_min_s", "reorder_s",
                     "freq_process_std_hz", "amp_process_rel"):
            if not getattr(self, name) >= 0:
                bad(name, ">= 0")
        for name in ("dominance_on", "dominance_off", "min_fill"):
            if not 0 <= getattr(self, name) <= 1:
                bad(name, "in [0, 1]")
        if not self.band_hi_hz > self.band_lo_hz:
            bad("band_hi_hz", f"> band_lo_hz={self.band_lo_hz:g}")
        if self.band_hi_hz >= 10.0:
            bad("band_hi_hz", "< 10 Hz (the decimated Nyquist rate)")
        if self.window_s * self.band_lo_hz < MIN_CYCLES:
            bad("window_s", f">= {MIN_CYCLES:g} / band_lo_hz = {MIN_CYCLES / self.band_lo_hz:g} s")
        if self.update_period_s > self.window_s:
            bad("update_period_s", f"<= window_s={self.window_s:g}")
        if self.amplitude_off_m > self.amplitude_on_m:
            bad("amplitude_off_m", f"<= amplitude_on_m={self.amplitude_on_m:g}")
        if self.dominance_off > self.dominance_on:
            bad("dominance_off", f"<= dominance_on={self.dominance_on:g}")
        if self.envelope_cv_max <= 0:
            bad("envelope_cv_max", "> 0")
        if self.min_peak_ratio < 1:
            bad("min_peak_ratio", ">= 1")
        if self.jitter_tolerance_s >= self.gap_limit_s:
            bad("jitter_tolerance_s", f"< gap_limit_s={self.gap_limit_s:g}")
        for name in ("min_sensors", "max_tracks"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                bad(name, "an integer >= 1")
        # Bounds on work and memory: each sensor's ring holds (window_s + reorder_s) of samples.
        for name, limit in (("window_s", MAX_WINDOW_S), ("reorder_s", MAX_REORDER_S),
                            ("max_tracks", MAX_TRACKS), ("min_sensors", MAX_SENSORS)):
            if getattr(self, name) > limit:
                bad(name, f"<= {limit:g} (limit on memory and work per update)")

    @property
    def overlap(self) -> float:
        """Fraction of overlap between successive windows at the nominal update period."""
        return 1.0 - self.update_period_s / self.window_s


@dataclass(frozen=True)
class TrackEstimate:
    """One tracked mode (maps 1:1 onto vivride_msgs/VivMode).

    Amplitudes are zero-to-peak vertical displacement, m; ``sensor_amplitude_m`` is per sensor
    in ``sensor_ids`` order. ``event_start_s`` is when the state last left QUIET (None if QUIET).
    ``envelope_cv`` and ``snr_db`` are the last decision features (NaN when not measured).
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
    seen: bool = False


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


@dataclass
class _Window:
    sid: str
    x: np.ndarray
    fsd: float
    fs: float
    factor: int
    t_first: float
    x_m: float
    mode_shape: float | None
    spec_power: np.ndarray = field(default_factory=lambda: np.zeros(0))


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
        p = self.params
        self._buffers = {
            s.id: SensorBuffer(s.id, s.fs_hz, p.window_s, p.reorder_s, p.gap_limit_s,
                               p.jitter_tolerance_s)
            for s in sensors
        }
        self._tracks: list[_Track] = []
        self._next_id = 1
        self._unknown_blocks = 0
        self._unknown_ids: list[str] = []
        self._last_update_s: float | None = None
        self._seen_counters: dict[str, tuple[int, int, int, int]] = {}
        self._seen_errors: dict[str, int] = {}
        #: Sensors whose rate is not configured: the running estimate of their rate.
        self._rates = {s.id: _RateInference(s.id) for s in sensors if s.fs_hz is None}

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
        rates as a running estimate (:class:`_RateInference`): the majority of its first
        :data:`RATE_PROBE_BLOCKS` blocks, then a new rate once :data:`RATE_CHANGE_BLOCKS`
        consecutive blocks agree on it (reported, the window restarts).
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
        from the timestamps as a running estimate (:class:`_RateInference`: the first
        :data:`RATE_PROBE_SAMPLES` stamps, then checked on every :data:`RATE_CHECK_SAMPLES`;
        a change seen in :data:`RATE_CHANGE_BLOCKS` consecutive checks is adopted and reported).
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

    # -- update ---------------------------------------------------------------------------------
    def update(self, now_s: float) -> TrackerResult:
        """Recompute all tracks from the current windows at time ``now_s``, s."""
        p = self.params
        for sid, inference in self._rates.items():  # no data is held across an update
            inference.settle(self._buffers[sid])
        windows, health = self._collect(now_s)
        stale = len(windows) < p.min_sensors
        if not stale:
            peaks = self._peaks(windows)
            self._associate(peaks, now_s)
        self._last_update_s = now_s
        return self._result(now_s, stale, health, len(windows))

    def _collect(self, now_s: float) -> tuple[list[_Window], list[SensorHealth]]:
        p = self.params
        windows: list[_Window] = []
        health: list[SensorHealth] = []
        for sid, buf in self._buffers.items():
            cfg = self.sensors[sid]
            buf.confirm_gaps(now_s)
            c = buf.counters
            prev = self._seen_counters.get(sid, (0, 0, 0, 0))
            now_counts = (c.nan_dropped, c.out_of_order + c.late_dropped, c.duplicates, c.gaps)
            self._seen_counters[sid] = now_counts
            status, msgs = HealthStatus.OK, []
            fill = 0.0
            last_t = buf.last_sample_time_s
            recent_error = bool(buf.last_error) and buf.error_serial != self._seen_errors.get(sid)
            self._seen_errors[sid] = buf.error_serial
            if last_t is None or now_s - last_t > p.stale_timeout_s:
                status = HealthStatus.STALE
                msgs.append("no samples" if last_t is None
                            else f"no samples for {now_s - last_t:.3g} s")
            else:
                x, t_first, fill = buf.window()
                if fill < p.min_fill:
                    status = HealthStatus.WARN
                    msgs.append(f"window filling ({100 * fill:.0f} %)")
                else:
                    xc, n_clip = clip_spikes(x)
                    flat, sat = _flat_or_saturated(x)
                    if flat:
                        status = HealthStatus.ERROR
                        msgs.append("signal is constant (dead sensor?)")
                    else:
                        if sat:
                            status = HealthStatus.WARN
                            msgs.append("signal clipped at its extremes (saturation?)")
                        if n_clip:
                            # isolated spikes (heavy vehicles, glitches) are normal: note them;
                            # warn only when more than 1 % of the window is clipped
                            if n_clip > 0.01 * len(x):
                                status = max(status, HealthStatus.WARN)
                            msgs.append(f"{n_clip} spike(s) clipped")
                        assert buf.fs_hz is not None
                        windows.append(_Window(sid, xc, buf.fsd_hz, buf.fs_hz, buf.factor,
                                               t_first, cfg.x_m, cfg.mode_shape))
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
            health.append(SensorHealth(
                sid, status, "; ".join(msgs) if msgs else "ok", c.samples, c.nan_dropped,
                c.out_of_order, c.duplicates, c.gaps, c.rate_mismatch, c.late_dropped,
                last_t, fill, buf.fs_hz, c.rate_changes,
            ))
        return windows, health

    def _peaks(self, windows: list[_Window]) -> list[_Peak]:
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
            rows[key], scales[key] = xw, scale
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
        ks = find_peaks(total, lo, hi, p.max_tracks, p.min_peak_ratio)
        if not ks:
            return []
        band_power = float(total[lo:hi].sum())
        floor_all = noise_floor_power(total, lo, hi, [(k - 4, k + 5) for k in ks])
        # per-sensor noise floors (amplitude-scaled power per bin) and band rms
        floors = np.zeros(len(windows))
        rms = np.zeros(len(windows))
        for key in keys:
            df = key[1] / key[0]
            slo, shi = band_bins_n(df, powers[key].shape[1], band)
            mask = np.zeros(powers[key].shape[1], dtype=bool)
            mask[slo:shi] = True
            for k in ks:
                kk = int(round(k * ref.df_hz / df))
                mask[max(kk - 4, 0): kk + 5] = False
            if not mask.any():
                mask[slo:shi] = True
            idx = groups[key]
            floors[idx] = np.median(powers[key][:, mask], axis=1) / math.log(2.0)
            rms[idx] = np.sqrt(powers[key][:, slo:shi].sum(axis=1) / 3.0)
        accel_rms = float(np.mean(rms))
        t_first = np.array([w.t_first for w in windows])
        mag = np.sqrt(total)
        peaks: list[_Peak] = []
        for k in ks:
            delta, _ = hann_interpolate(float(mag[k - 1]), float(mag[k]), float(mag[k + 1]))
            f = (k + delta) * ref.df_hz
            mode_index = match_mode(f, self.modes, p.mode_match_rel_tol)
            c = np.empty(len(windows), dtype=complex)
            for key in keys:
                n, fsd = key
                e = np.exp(-2j * np.pi * f * (np.arange(n) / fsd))
                c[groups[key]] = (rows[key] @ e) * scales[key]
            gains = np.array([float(block_mean_gain(f, w.fs, w.factor)) for w in windows])
            c = c * np.exp(-2j * np.pi * f * t_first) / gains
            omega2 = (2.0 * np.pi * f) ** 2
            c_m = c / omega2
            sig_m = np.sqrt(floors / 2.0) / omega2
            amp = np.abs(c_m)
            est = None
            if mode_index >= 0:
                mode = self.modes[mode_index]
                psi = np.array([w.mode_shape if w.mode_shape is not None else
                                float(mode.shape(w.x_m)) for w in windows])
                est = antinode_amplitude(c_m, sig_m, psi, mode.antinode_value)
            if est is None:
                i_max = int(np.argmax(amp))
                a, a_std = float(amp[i_max]), float(sig_m[i_max])
            else:
                a, a_std = est.amplitude, est.amplitude_std
            snr = float(total[k] / floor_all) if floor_all > 0 else math.inf
            snr_db = 10 * math.log10(snr) if snr > 0 else -math.inf
            dom = float(total[max(k - DOMINANCE_HALF_BINS, 0): k + DOMINANCE_HALF_BINS + 1].sum())
            cv = math.nan
            if a >= p.amplitude_off_m:
                best = int(np.argmax(amp / np.maximum(sig_m, 1e-300)))
                cv = envelope_cv(windows[best].x, windows[best].fsd, f,
                                 max(2.5 * ref.df_hz, 0.01))
            f_std = frequency_std_hz(snr, ref.n / ref.fs_hz, HANN3_EFFICIENCY)
            peaks.append(_Peak(f, f_std, a, a_std, dom, snr_db, cv, mode_index,
                               tuple(w.sid for w in windows), tuple(float(v) for v in amp)))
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
        return peaks

    def _associate(self, peaks: list[_Peak], now_s: float) -> None:
        p = self.params
        dt = 0.0 if self._last_update_s is None else max(now_s - self._last_update_s, 0.0)
        for tr in self._tracks:
            tr.p_f += p.freq_process_std_hz**2 * dt
            tr.p_a += (p.amp_process_rel * max(tr.a, p.amplitude_off_m * 0.1)) ** 2 * dt
            tr.seen = False
        pairs = []
        for i, tr in enumerate(self._tracks):
            for j, pk in enumerate(peaks):
                d = abs(pk.f - tr.f)
                gate = max(p.track_gate_hz, 3.0 * math.sqrt(tr.p_f + pk.f_std**2))
                if d <= gate:
                    pairs.append((d, tr.track_id, i, j))
        pairs.sort()
        used_t, used_p = set(), set()
        for _, _, i, j in pairs:
            if i in used_t or j in used_p:
                continue
            used_t.add(i)
            used_p.add(j)
            self._observe(self._tracks[i], peaks[j], now_s)
        for j, pk in enumerate(peaks):
            if j not in used_p:
                tr = _Track(self._next_id, pk.f, pk.f_std**2, pk.a, pk.a_std**2, now_s,
                            state_since=now_s)
                self._next_id = (self._next_id % 0xFFFFFFFF) + 1
                self._observe(tr, pk, now_s, new=True)
                self._tracks.append(tr)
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
            k = tr.p_f / (tr.p_f + pk.f_std**2)
            tr.f += k * (pk.f - tr.f)
            tr.p_f *= 1.0 - k
            k = tr.p_a / (tr.p_a + pk.a_std**2) if tr.p_a + pk.a_std**2 > 0 else 1.0
            tr.a += k * (pk.a - tr.a)
            tr.p_a *= 1.0 - k
        tr.t_last = now_s
        tr.seen = True
        tr.mode_index = pk.mode_index
        tr.dominance = pk.dominance
        tr.cv = pk.cv
        tr.snr_db = pk.snr_db
        tr.accel_rms = pk.accel_rms
        tr.sensor_ids = pk.sensor_ids
        tr.sensor_amp = pk.sensor_amp

    def _advance(self, tr: _Track, now_s: float) -> None:
        """State machine QUIET -> ONSET -> LOCKED -> DECAYING -> QUIET (see TrackerParams)."""
        p = self.params
        if tr.seen:
            on = (tr.a >= p.amplitude_on_m and tr.dominance >= p.dominance_on
                  and tr.cv <= p.envelope_cv_max and tr.snr_db >= p.min_snr_db)
            sustain = tr.a >= p.amplitude_off_m and tr.dominance >= p.dominance_off
        else:
            on = sustain = False
            tr.dominance = 0.0
        tr.on_since = (tr.on_since if tr.on_since is not None else now_s) if on else None
        tr.fail_since = None if sustain else (tr.fail_since if tr.fail_since is not None
                                              else now_s)
        tr.off_since = None if on else (tr.off_since if tr.off_since is not None else now_s)
        s = tr.state

        def go(new: TrackState) -> None:
            tr.state = new
            tr.state_since = now_s

        if s == TrackState.QUIET:
            if tr.on_since is not None and now_s - tr.on_since >= p.onset_min_s:
                go(TrackState.ONSET)
                tr.event_start_s = now_s
        elif s == TrackState.ONSET:
            if tr.fail_since is not None and now_s - tr.fail_since >= p.release_min_s:
                go(TrackState.DECAYING)
            elif tr.on_since is not None and now_s - tr.state_since >= p.lock_min_s:
                go(TrackState.LOCKED)
        elif s == TrackState.LOCKED:
            if tr.fail_since is not None and now_s - tr.fail_since >= p.release_min_s:
                go(TrackState.DECAYING)
        elif s == TrackState.DECAYING:
            if tr.on_since is not None and now_s - tr.on_since >= p.onset_min_s:
                go(TrackState.LOCKED)
            elif tr.off_since is not None and now_s - tr.off_since >= p.quiet_min_s:
                go(TrackState.QUIET)
                tr.event_start_s = None

    def _result(self, now_s: float, stale: bool, health: list[SensorHealth],
                n_ok: int) -> TrackerResult:
        tracks = tuple(
            TrackEstimate(
                track_id=t.track_id, state=t.state, frequency_hz=float(t.f),
                frequency_std_hz=math.sqrt(max(t.p_f, 0.0)), amplitude_m=float(t.a),
                amplitude_std_m=math.sqrt(max(t.p_a, 0.0)), bridge_mode_index=t.mode_index,
                accel_rms_ms2=t.accel_rms, dominance=t.dominance, sensor_ids=t.sensor_ids,
                sensor_amplitude_m=t.sensor_amp, event_start_s=t.event_start_s,
                envelope_cv=t.cv, snr_db=t.snr_db, last_seen_s=t.t_last,
            )
            for t in self._tracks
        )
        active = [i for i, t in enumerate(tracks) if t.state != TrackState.QUIET]
        pool = active if active else list(range(len(tracks)))
        dominant = max(pool, key=lambda i: (tracks[i].amplitude_m, -i)) if pool else -1
        times = [h.last_sample_time_s for h in health if h.last_sample_time_s is not None]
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
        )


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


#: Common data-acquisition rates, Hz; an inferred rate within 2 % of one is snapped to it.
STANDARD_RATES_HZ = (10.0, 20.0, 25.0, 40.0, 50.0, 64.0, 100.0, 125.0, 128.0, 200.0, 250.0,
                     256.0, 400.0, 500.0, 512.0, 1000.0, 2000.0)
#: Stamps collected before inferring an unconfigured sensor's rate from its timestamps.
RATE_PROBE_SAMPLES = 64
#: After that, the rate is checked on every run of this many stamps.
RATE_CHECK_SAMPLES = 64
#: Blocks whose declared rates decide an unconfigured sensor's first rate (majority by
#: duration) ...
RATE_PROBE_BLOCKS = 5
#: ... or fewer blocks once they hold this much data, s.
RATE_PROBE_SPAN_S = 5.0
#: Consecutive blocks (or stamp checks) that must agree on another rate before it is adopted ...
RATE_CHANGE_BLOCKS = 5
#: ... or fewer blocks once they hold this much data, s.
RATE_CHANGE_SPAN_S = 10.0
#: Relative difference between stamp-derived rates that counts as another rate.
RATE_STAMP_TOLERANCE = 0.02


def _rate_from_times(t: np.ndarray) -> float | None:
    """Sampling rate from timestamps: span / (count - 1) of the sorted finite, distinct stamps,
    snapped to a standard rate within 2 % (None if fewer than 2 distinct stamps)."""
    t = np.unique(t[np.isfinite(t)])
    if len(t) < 2 or not t[-1] > t[0]:
        return None
    d = np.diff(t)
    step = float(np.partition(d, len(d) // 2)[len(d) // 2])  # a median, at a fraction of the cost
    # count the samples the span holds at the median step (tolerates a few lost samples)
    n_steps = max(1, int(round((t[-1] - t[0]) / step)))
    rate = n_steps / float(t[-1] - t[0])
    for std in STANDARD_RATES_HZ:
        if abs(rate - std) <= 0.02 * std:
            return std
    return rate


def _rates_of_runs(runs: np.ndarray) -> list[float | None]:
    """:func:`_rate_from_times` of every row of ``runs`` (k runs of stamps), vectorised for
    rows of strictly increasing finite stamps (the same arithmetic, so the same results); other
    rows go through :func:`_rate_from_times` itself."""
    out: list[float | None] = [None] * len(runs)
    d = np.diff(runs, axis=1)
    clean = np.isfinite(runs).all(axis=1) & (d > 0).all(axis=1)
    for i in np.flatnonzero(~clean).tolist():
        out[i] = _rate_from_times(runs[i])
    if clean.any():
        dc, rc = d[clean], runs[clean]
        mid = dc.shape[1] // 2
        step = np.partition(dc, mid, axis=1)[:, mid]
        span = rc[:, -1] - rc[:, 0]
        rate = np.maximum(1.0, np.rint(span / step)) / span
        snapped = rate.copy()
        done = np.zeros(len(rate), dtype=bool)
        for std in STANDARD_RATES_HZ:
            hit = ~done & (np.abs(rate - std) <= 0.02 * std)
            snapped[hit] = std
            done |= hit
        for i, r in zip(np.flatnonzero(clean).tolist(), snapped.tolist()):
            out[i] = r
    return out


def _same_rate(a: float, b: float) -> bool:
    return abs(a - b) <= RATE_TOLERANCE * max(a, b)


def _usable_rate(fs: float | None) -> bool:
    return fs is not None and math.isfinite(fs) and 0 < fs <= MAX_SAMPLE_RATE_HZ


class _RateInference:
    """The sampling rate of a sensor whose configuration does not give ``fs_hz``.

    A running estimate, never a first impression:

    * blocks: the first rate is the majority (by duration) of the declared rates of the first
      :data:`RATE_PROBE_BLOCKS` blocks or :data:`RATE_PROBE_SPAN_S` of data (held meanwhile, then
      added; the minority is counted as a rate mismatch). Later, :data:`RATE_CHANGE_BLOCKS`
      consecutive blocks (or :data:`RATE_CHANGE_SPAN_S` of data) agreeing on another rate make
      it the sensor's rate: the change is reported, the window restarts, and those blocks are
      added.
    * timestamped samples: the first rate comes from :data:`RATE_PROBE_SAMPLES` stamps; then
      every run of :data:`RATE_CHECK_SAMPLES` stamps is checked, and :data:`RATE_CHANGE_BLOCKS`
      consecutive runs at another rate (beyond :data:`RATE_STAMP_TOLERANCE`) make it the rate.
      Runs are counted in sample order, so how samples are batched (live per step, offline per
      read) does not change the outcome.

    Memory is bounded: at most :data:`RATE_CHANGE_BLOCKS` blocks or runs are held.
    """

    def __init__(self, sensor_id: str) -> None:
        self.sensor_id = sensor_id
        self.probe: list[tuple[float, float, np.ndarray]] = []
        self.candidate: float | None = None
        self.held: list[tuple[float, float, np.ndarray]] = []
        self.run_t: list[np.ndarray] = []
        self.run_v: list[np.ndarray] = []
        self.run_n = 0
        self.runs: list[tuple[np.ndarray, np.ndarray]] = []
        #: what decided the rate ("blocks": declared rates; "stamps": timestamps): only the same
        #: kind of input may change it (Imu stamps never override a block sensor's rate)
        self.source = ""

    def settle(self, buf: SensorBuffer) -> None:
        """Decide the first rate from what the probe holds now (called at every update, so no
        data waits for more blocks across an update)."""
        if buf.fs_hz is not None:
            return
        if self.probe:
            buf.set_rate(_majority([(b[1], _duration(b)) for b in self.probe]))
            self.source = "blocks"
            probe, self.probe = self.probe, []
            for b in probe:
                buf.add(*b)
        if self.run_n >= 2:
            rt, rv = np.concatenate(self.run_t), np.concatenate(self.run_v)
            rate = _rate_from_times(rt)
            if rate is not None and _usable_rate(rate):
                self.run_t, self.run_v, self.run_n = [], [], 0
                buf.set_rate(rate)
                self.source = "stamps"
                _add_stamped(buf, rt, rv)

    # -- blocks ---------------------------------------------------------------------------------
    def block(self, buf: SensorBuffer, t0: float, fs: float, x: np.ndarray) -> None:
        """Add one block to ``buf``, deciding the sensor's rate on the way."""
        if not _usable_rate(fs):
            buf.add(t0, fs, x)  # the buffer counts and reports it
            return
        if buf.fs_hz is None:
            self.probe.append((t0, fs, x))
            if (len(self.probe) < RATE_PROBE_BLOCKS
                    and sum(_duration(b) for b in self.probe) < RATE_PROBE_SPAN_S):
                return
            buf.set_rate(_majority([(b[1], _duration(b)) for b in self.probe]))
            self.source = "blocks"
            probe, self.probe = self.probe, []
            for b in probe:
                buf.add(*b)
            return
        if _same_rate(fs, buf.fs_hz) or self.source != "blocks":
            self.candidate, self.held = None, []
            buf.add(t0, fs, x)
            return
        if self.candidate is None or not _same_rate(fs, self.candidate):
            self.candidate, self.held = fs, []
        self.held.append((t0, fs, x))
        if (len(self.held) < RATE_CHANGE_BLOCKS
                and sum(_duration(b) for b in self.held) < RATE_CHANGE_SPAN_S):
            buf.add(t0, fs, x)  # counted as a mismatch by the buffer; kept in case
            return
        old, new = buf.fs_hz, self.candidate
        _adopt(buf, new, f"sampling rate changed from {old:g} to {new:g} Hz "
                         f"({len(self.held)} consecutive blocks); window restarted", t0)
        held, self.held, self.candidate = self.held, [], None
        for b in held:
            buf.add(*b)

    # -- timestamped samples ----------------------------------------------------------------------
    def samples(self, buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> None:
        """Add timestamped samples to ``buf``, deciding (and checking) the rate on the way.

        Only samples with finite stamps and values count towards the rate (the others are
        dropped and counted by the buffer); a rate decided from blocks is kept."""
        good = np.isfinite(t) & np.isfinite(v)
        if not good.all():
            if buf.fs_hz is not None:
                _add_stamped(buf, t[~good], v[~good])  # counted there
            else:
                buf.counters.nan_dropped += int((~good).sum())
            t, v = t[good], v[good]
        if self.source == "blocks":
            _add_stamped(buf, t, v)
            return
        pos, n = 0, len(t)
        while pos < n:
            if buf.fs_hz is None:  # probing: hold the first stamps until the rate is known
                need = RATE_PROBE_SAMPLES - self.run_n
                self._run_add(t[pos: pos + need], v[pos: pos + need])
                pos = min(n, pos + need)
                if self.run_n < RATE_PROBE_SAMPLES:
                    return
                rt, rv = self._run_take()
                rate = _rate_from_times(rt)
                if rate is None or not _usable_rate(rate):
                    buf.counters.rate_mismatch += 1
                    buf._error("sampling rate unknown (timestamps do not advance, or imply a "
                               f"rate above {MAX_SAMPLE_RATE_HZ:g} Hz): configure fs_hz for "
                               "this sensor", _first(rt))
                    continue
                buf.set_rate(rate)
                self.source = "stamps"
                _add_stamped(buf, rt, rv)
                continue
            # settled: the rest goes in at once at the current rate, then its runs are checked
            _add_stamped(buf, t[pos:], v[pos:])
            adopted = self._check_runs(buf, t[pos:], v[pos:])
            if adopted is None:
                return
            pos += adopted  # what followed the change went in at the old rate: again, at the new

    def _run_add(self, t: np.ndarray, v: np.ndarray) -> None:
        self.run_t.append(t)
        self.run_v.append(v)
        self.run_n += len(t)

    def _run_take(self) -> tuple[np.ndarray, np.ndarray]:
        rt, rv = np.concatenate(self.run_t), np.concatenate(self.run_v)
        self.run_t, self.run_v, self.run_n = [], [], 0
        return rt, rv

    def _check_runs(self, buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> int | None:
        """Check the rate on every complete run of :data:`RATE_CHECK_SAMPLES` stamps in ``t``
        (the first continues the run in progress). When a change is adopted, the ring restarts
        at the new rate with the runs that showed it; returns the index in ``t`` after them
        (None: no change)."""
        m, n = RATE_CHECK_SAMPLES, len(t)
        starts = [0]
        if self.run_n:
            starts = [m - self.run_n]
        first = starts[0]
        k = max(0, (n - first) // m)
        bounds = ([(0, first)] if self.run_n else []) + [(first + i * m, first + (i + 1) * m)
                                                         for i in range(k)]
        rates = _rates_of_runs(t[first: first + k * m].reshape(k, m)) if k else []
        if self.run_n:
            if first > n:  # the run in progress is still not complete
                self._run_add(t, v)
                return None
            self._run_add(t[:first], v[:first])
            rt, rv = self._run_take()
            rates = [_rate_from_times(rt)] + list(rates)
            runs = [(rt, rv)] + [(t[a: b], v[a: b]) for a, b in bounds[1:]]
        else:
            runs = [(t[a: b], v[a: b]) for a, b in bounds]
        tail = first + k * m
        assert buf.fs_hz is not None
        for (a, b), (rt, rv), rate in zip(bounds, runs, rates):
            if rate is None or not _usable_rate(rate) or (
                    abs(rate - buf.fs_hz) <= RATE_STAMP_TOLERANCE * buf.fs_hz):
                self.candidate, self.runs = None, []
                continue
            if self.candidate is None or (
                    abs(rate - self.candidate) > RATE_STAMP_TOLERANCE * self.candidate):
                self.candidate, self.runs = rate, []
            self.runs.append((np.array(rt), np.array(rv)))
            if len(self.runs) < RATE_CHANGE_BLOCKS:
                continue
            old, new = buf.fs_hz, self.candidate
            _adopt(buf, new, f"sampling rate changed from {old:g} to {new:g} Hz (timestamps of "
                             f"{RATE_CHANGE_BLOCKS * RATE_CHECK_SAMPLES} samples); window "
                             "restarted", _first(rt))
            held, self.runs, self.candidate = self.runs, [], None
            for r_t, r_v in held:
                _add_stamped(buf, r_t, r_v)
            return b
        if tail < n:
            self._run_add(t[tail:], v[tail:])
        return None


def _first(t: np.ndarray) -> float:
    return float(np.nanmin(t)) if np.isfinite(t).any() else math.nan


def _add_stamped(buf: SensorBuffer, t: np.ndarray, v: np.ndarray) -> None:
    assert buf.fs_hz is not None
    if len(t):
        buf.add(_first(t), float(buf.fs_hz), v, t_s=t)


def _adopt(buf: SensorBuffer, rate: float, message: str, t_s: float) -> None:
    buf.set_rate(rate)
    buf.counters.rate_changes += 1
    buf._error(message, t_s)


def _duration(block: tuple[float, float, np.ndarray]) -> float:
    return len(block[2]) / block[1]


def _majority(votes: list[tuple[float, float]]) -> float:
    """The rate most of the data agrees on: ``votes`` are (rate, weight) pairs, rates within
    RATE_TOLERANCE are one; ties go to the latest vote's rate."""
    best, best_w = votes[-1][0], -1.0
    for r, _ in reversed(votes):
        w = sum(q_w for q, q_w in votes if _same_rate(q, r))
        if w > best_w:
            best, best_w = r, w
    return best
