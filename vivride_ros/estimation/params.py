"""The tracker's parameter schema: :class:`TrackerParams` (every tunable of
:class:`~vivride_ros.estimation.tracker.VivTracker`, exposed by the node as ``estimator.*`` ROS
parameters), its refusal :class:`TrackerParamError`, the ordered pairs of thresholds and the
limits on work and memory the schema enforces.

Pure data and validation: no state, no numerics beyond the checks. Re-exported by
:mod:`~vivride_ros.estimation.tracker` (its names are importable from there as before).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from vivride_ros.estimation.detector import (
    DEFAULT_ACCEL_RMS_THRESHOLD_MS2,
    DEFAULT_AMPLITUDE_THRESHOLD_M,
    DEFAULT_BAND_HZ,
    DEFAULT_ENVELOPE_CV_MAX,
    DEFAULT_MIN_SNR_DB,
    MIN_CYCLES,
)
from vivride_ros.estimation.evidence import correlation_time_s
from vivride_ros.estimation.guard import DEFAULT_GUARD_HI_HZ
from vivride_ros.estimation.modeshape import DEFAULT_MAC_ERROR, DEFAULT_MAC_WARN
from vivride_ros.estimation.observability import DEFAULT_OBSERVABILITY_MIN
from vivride_ros.estimation.sensors import MAX_SENSORS

#: Longest track history kept for the persistence and span criteria, s.
MAX_HISTORY_S = 7200.0
#: Longest analysis window, s (a 10-minute baseline with margin; each sensor's ring holds it).
MAX_WINDOW_S = 1200.0
#: Longest reorder span, s (how late a block may come; the ring holds it beside the window).
MAX_REORDER_S = 120.0
#: Most peaks tracked per update.
MAX_TRACKS = 32


#: Thresholds with a hysteresis or an order: (lower, upper) fields, ``lower <= upper`` always.
#: A change that crosses the other one must set both at once.
ORDERED_PAIRS: tuple[tuple[str, str], ...] = (
    ("amplitude_off_m", "amplitude_on_m"),
    ("accel_rms_off_ms2", "accel_rms_on_ms2"),
    ("dominance_off", "dominance_on"),
    ("span_coherence_off", "span_coherence_min"),
    ("shape_mac_error", "shape_mac_warn"),
)


class TrackerParamError(ValueError):
    """A :class:`TrackerParams` field out of its range or its order with other fields.

    ``name`` the field, ``value`` its value, ``requirement`` what it must be, in which
    ``{field}`` placeholders stand for the ``related`` fields (name -> value) it is judged
    against. :meth:`describe` names the fields as the caller knows them (the node:
    ``estimator.<field>``).
    """

    def __init__(self, name: str, requirement: str, value: Any,
                 related: dict[str, Any] | None = None) -> None:
        self.name, self.requirement, self.value = name, requirement, value
        self.related = dict(related or {})
        super().__init__(self.describe(lambda f: f"TrackerParams.{f}"))

    def __reduce__(self) -> tuple[Any, ...]:  # (raised in a Dask worker, read in the client)
        return (type(self), (self.name, self.requirement, self.value, self.related))

    @property
    def fields(self) -> tuple[str, ...]:
        """Every field the refusal involves: ``name`` first, then the related ones."""
        return (self.name, *self.related)

    def describe(self, label: Any = str) -> str:
        """The refusal with each field named ``label(field)``, e.g.
        ``estimator.amplitude_off_m: must be <= estimator.amplitude_on_m (0.01), got 0.02``."""
        req = self.requirement.format(**{k: f"{label(k)} ({v:g})" for k, v in self.related.items()})
        return f"{label(self.name)}: must be {req}, got {self.value!r}"


@dataclass(frozen=True)
class TrackerParams:
    """Tunable parameters of :class:`~vivride_ros.estimation.tracker.VivTracker` (exposed by the
    node as ROS parameters).

    Estimation: ``window_s`` analysis window, s (60-120 s resolves 0.08-0.6 Hz; it must hold
    >= 4 cycles of ``band_lo_hz``); ``update_period_s`` nominal update period, s (window overlap
    is ``1 - update_period_s / window_s``); ``band_lo_hz``/``band_hi_hz`` analysis band, Hz;
    ``max_tracks`` peaks per update; ``min_peak_ratio`` peak power over the noise floor to be a
    peak; ``track_gate_hz`` minimum association gate, Hz; ``track_timeout_s`` unobserved quiet
    tracks are dropped after this, s; ``freq_process_std_hz`` and ``amp_process_rel`` random-walk
    process noise per sqrt(s) (Hz, and fraction of the amplitude); ``mode_match_rel_tol`` relative
    frequency tolerance to match a bridge mode.

    Shape check (:mod:`~vivride_ros.estimation.modeshape`): the measured deflection shape is
    compared with every configured mode within ``shape_search_rel_tol`` (relative) of the
    frequency; below a MAC of ``shape_mac_warn`` with the matched mode the shape fails (the
    amplitude becomes the conservative one; WARN on /diagnostics), below ``shape_mac_error`` it
    is an ERROR.

    Decision (:mod:`~vivride_ros.estimation.evidence`): the one-window criteria are the gate
    (antinode amplitude >= ``min(amplitude_on_m, sqrt(2) accel_rms_on_ms2 / (2 pi f)^2)``: a
    harmonic RMS acceleration of ``accel_rms_on_ms2`` or a displacement of ``amplitude_on_m``),
    dominance >= ``dominance_on``, envelope CV <= ``envelope_cv_max`` and SNR >= ``min_snr_db``.
    A track that has held them, and at least the amplitude ``A``, for the persistence
    ``onset_min_s + persistence_slow_tau * tau_min(f) * (1 - min(A / amplitude_on_m, 1)^2)``
    (``tau_min = 1 / (2 pi f damping_ratio_min)``, the envelope correlation time of the least
    damped buffeted mode) becomes ONSET, provided that below ``amplitude_on_m`` its history over
    that span also shows a tone: phasor coherence >= ``span_coherence_min``, detrended envelope
    CV <= ``span_envelope_cv_max``, peak-frequency std <= ``span_frequency_std_max * damping_ratio_min
    * f`` and a mode shape never contradicted; below ``evidence_amplitude_multiple *
    amplitude_on_m`` that span is at least ``onset_min_s + span_min_tau * tau_min(f)``. At and
    above ``evidence_amplitude_multiple * amplitude_on_m`` (the fast path) it is the fixed gate
    with ``onset_min_s``. ONSET becomes LOCKED after ``lock_min_s`` more
    with the one-window criteria; an event is sustained while its amplitude is >= ``min(
    amplitude_off_m, sqrt(2) accel_rms_off_ms2 / (2 pi f)^2)`` and dominance >= ``dominance_off``
    (hysteresis) -- below ``amplitude_off_m`` only while its history over the slowest span
    (``onset_min_s + persistence_slow_tau * tau_min``) stays tonal: coherence >=
    ``span_coherence_off`` and peak-frequency std <= ``2 * span_frequency_std_max *
    damping_ratio_min * f`` -- and decays when that fails for ``release_min_s``; DECAYING returns
    to QUIET after ``quiet_min_s`` without the one-window criteria (below ``amplitude_on_m``:
    or without a tonal history), or re-locks when the onset decision holds again.

    History: one entry per update (updates closer than ``HISTORY_STEP_S`` are merged, except
    into the first entry of a run of the one-window criteria, so persistence is counted exactly
    as before), kept for the slowest span plus a window and at most ``MAX_HISTORY_S``; a track
    not observed in an update loses it (its persistence restarts, as before).

    Guard band (:mod:`~vivride_ros.estimation.guard`): narrow-band peaks from the band's top up
    to ``guard_hi_hz`` (at most 0.9 of the decimated Nyquist rate; 0 or anything up to
    ``band_hi_hz``: off) are motion of no configured mode, reported as
    :class:`~vivride_ros.estimation.guard.Unmodelled` and judged by the safety path.

    Ingest: ``gap_limit_s`` longer gaps reset the sensor's window; ``stale_timeout_s`` a sensor
    without samples this long is STALE; ``reorder_s`` how late a block may arrive and still be
    used; ``jitter_tolerance_s`` a block stamped within this of the expected time is taken as
    contiguous; ``min_fill`` fraction of the window a sensor must hold to be used;
    ``min_sensors`` usable sensors needed for a non-stale estimate.

    Evidence (:mod:`~vivride_ros.estimation.health`, :mod:`~vivride_ros.estimation.observability`):
    a sensor whose newest ``stale_timeout_s`` of samples are one value is stuck (out of the
    evidence like a stale one); ``observability_min`` is the shape fraction ``|psi| / max|psi|``
    a healthy sensor needs to observe a bridge mode (0.3: at most 3.3x noise amplification at the
    antinode, and out of the tenth of a half-wave around a node where the shape is least
    certain; 0: any healthy sensor observes every mode).

    Default choices: ``accel_rms_on_ms2 = 0.02`` (2/3 of the published 3 cm/s^2 RMS, so a lock-in
    at the published threshold is declared with margin; 0.66 cm at 0.33 Hz, 0.26 cm at 0.52 Hz)
    sits ~5x above the whole 0.06-1 Hz RMS of the real Bergsoysund ambient (<= 0.0042 m/s^2);
    the 3 cm displacement gate (2 cm release) keeps the sensitivity below 0.155 Hz, and the
    persistence curve reaches ``onset_min_s = 25`` there. ``evidence_amplitude_multiple = 2.5``
    and ``span_min_tau = 1`` (:mod:`~vivride_ros.estimation.evidence`): buffeting of 15 mm rms
    per mode passes 3 cm 13.5 % of the time and was declared VIV 20-23 times per 2 h, every time
    by the one-window fast path; over one correlation time its peak frequency wanders out of the
    span criterion, and 7.5 cm is 5 of its rms (exp(-12.5) of the time). ``dominance_on = 0.5`` and
    ``onset_min_s`` come from bench/bench_estimation.py (false events vs buffeting level, lightly
    damped modes). ``damping_ratio_min = 0.005`` is the benchmark's (and a light real deck's)
    damping. ``persistence_slow_tau = 8`` and the span thresholds come from
    bench/bench_detection.py: with 4, buffeting spans of 8-10 mm rms per mode passed every span
    criterion within a day; with 8, none did, the frequency criterion refusing each with a
    margin of 1.8x (their std >= 0.53 ``damping_ratio_min * f``), while injected lock-ins at the
    published level on the real Bergsoysund ambient, also with +-10 % wander, show coherence >=
    0.999, envelope CV <= 0.07 and frequency std <= 0.14, and are declared within 14 minutes.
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
    accel_rms_on_ms2: float = DEFAULT_ACCEL_RMS_THRESHOLD_MS2
    accel_rms_off_ms2: float = 0.014
    damping_ratio_min: float = 0.005
    persistence_slow_tau: float = 8.0
    span_coherence_min: float = 0.95
    span_coherence_off: float = 0.7
    span_envelope_cv_max: float = 0.15
    span_frequency_std_max: float = 0.3
    evidence_amplitude_multiple: float = 2.5
    span_min_tau: float = 1.0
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
    shape_mac_warn: float = DEFAULT_MAC_WARN
    shape_mac_error: float = DEFAULT_MAC_ERROR
    shape_search_rel_tol: float = 0.3
    guard_hi_hz: float = DEFAULT_GUARD_HI_HZ
    observability_min: float = DEFAULT_OBSERVABILITY_MIN

    def __post_init__(self) -> None:
        def bad(name: str, rng: str, *related: str) -> None:
            raise TrackerParamError(name, rng, getattr(self, name),
                                    {r: getattr(self, r) for r in related})

        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                bad(f.name, "a finite number")
        positive = (
            "window_s", "update_period_s", "band_lo_hz", "band_hi_hz", "amplitude_on_m",
            "amplitude_off_m", "gap_limit_s", "stale_timeout_s", "track_gate_hz",
            "track_timeout_s", "mode_match_rel_tol", "jitter_tolerance_s", "accel_rms_on_ms2",
            "accel_rms_off_ms2", "span_envelope_cv_max", "span_frequency_std_max",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                bad(name, "> 0")
        for name in ("onset_min_s", "lock_min_s", "release_min_s", "quiet_min_s", "reorder_s",
                     "freq_process_std_hz", "amp_process_rel", "persistence_slow_tau",
                     "guard_hi_hz", "span_min_tau"):
            if not getattr(self, name) >= 0:
                bad(name, ">= 0")
        for name in ("dominance_on", "dominance_off", "min_fill", "shape_mac_warn",
                     "shape_mac_error", "shape_search_rel_tol", "span_coherence_min",
                     "span_coherence_off", "observability_min"):
            if not 0 <= getattr(self, name) <= 1:
                bad(name, "in [0, 1]")
        # Bounds on work and memory: each sensor's ring holds (window_s + reorder_s) of samples.
        for name, limit in (("window_s", MAX_WINDOW_S), ("reorder_s", MAX_REORDER_S),
                            ("max_tracks", MAX_TRACKS), ("min_sensors", MAX_SENSORS)):
            if getattr(self, name) > limit:
                bad(name, f"<= {limit:g} (limit on memory and work per update)")
        if not self.band_hi_hz > self.band_lo_hz:
            bad("band_hi_hz", "> {band_lo_hz}", "band_lo_hz")
        if self.band_hi_hz >= 10.0:
            bad("band_hi_hz", "< 10 Hz (the decimated Nyquist rate)")
        if self.guard_hi_hz > 20.0:
            bad("guard_hi_hz", "<= 20 Hz (the highest decimated Nyquist rate)")
        if self.window_s * self.band_lo_hz < MIN_CYCLES:
            bad("window_s", f">= {MIN_CYCLES:g} / {{band_lo_hz}} = {MIN_CYCLES / self.band_lo_hz:g} s",
                "band_lo_hz")
        if self.update_period_s > self.window_s:
            bad("update_period_s", "<= {window_s}", "window_s")
        for low, high in ORDERED_PAIRS:
            if getattr(self, low) > getattr(self, high):
                bad(low, f"<= {{{high}}}", high)
        if not self.evidence_amplitude_multiple >= 1:
            bad("evidence_amplitude_multiple", ">= 1")
        if not 0 < self.damping_ratio_min <= 0.2:
            bad("damping_ratio_min", "in (0, 0.2]")
        # the slowest declaration (at band_lo_hz) must fit in the bounded track history
        tau_lo = correlation_time_s(self.band_lo_hz, self.damping_ratio_min)
        room = MAX_HISTORY_S - self.onset_min_s - self.window_s
        for name in ("persistence_slow_tau", "span_min_tau"):
            if getattr(self, name) * tau_lo > room:
                bad(name,
                    f"<= {max(room, 0.0) / tau_lo:.3g} (the track history holds "
                    f"{MAX_HISTORY_S:g} s less {{onset_min_s}} and {{window_s}}; tau_min at "
                    f"{{band_lo_hz}} with "
                    f"{{damping_ratio_min}} is {tau_lo:.0f} s)",
                    "onset_min_s", "window_s", "band_lo_hz", "damping_ratio_min")
        if self.envelope_cv_max <= 0:
            bad("envelope_cv_max", "> 0")
        if self.min_peak_ratio < 1:
            bad("min_peak_ratio", ">= 1")
        if self.jitter_tolerance_s >= self.gap_limit_s:
            bad("jitter_tolerance_s", "< {gap_limit_s}", "gap_limit_s")
        for name in ("min_sensors", "max_tracks"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                bad(name, "an integer >= 1")

    @property
    def overlap(self) -> float:
        """Fraction of overlap between successive windows at the nominal update period."""
        return 1.0 - self.update_period_s / self.window_s

    def slow_span_s(self, frequency_hz: float) -> float:
        """The persistence, s, the slowest declaration at ``frequency_hz`` needs (the persistence
        curve's low end, at least the span evidence's floor: ``onset_min_s`` + the larger of
        ``persistence_slow_tau`` and ``span_min_tau`` times the correlation time at
        ``damping_ratio_min``), before any prior's scale: how far back the decisions read a
        track's history."""
        return self.onset_min_s + max(self.persistence_slow_tau, self.span_min_tau) \
            * correlation_time_s(frequency_hz, self.damping_ratio_min)

    def history_keep_s(self, frequency_hz: float, time_scale: float = 1.0) -> float:
        """How long a track's history at ``frequency_hz`` is kept, s, and so how far back the
        decisions of an update may read it: one window beyond the slowest span
        (:meth:`slow_span_s`) lengthened by the update's prior (``time_scale``, a
        :class:`~vivride_ros.estimation.evidence.PersistenceScale`'s ``time_scale``; a shorter
        one keeps the span of none), at most ``MAX_HISTORY_S`` (the span is measured from an
        entry's time). The one formula of the tracker's history and the catalogue's look-back
        (``catalog.steps.EventTracks.history_span_s``)."""
        return min(max(time_scale, 1.0) * self.slow_span_s(frequency_hz) + self.window_s,
                   MAX_HISTORY_S)
