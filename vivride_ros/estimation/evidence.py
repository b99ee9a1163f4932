"""The VIV decision in physical terms: the amplitude gate, persistence traded against amplitude,
and the evidence a small lock-in must show over that persistence (pure functions).

**Gate.** A track is a VIV candidate when its antinode displacement amplitude ``A`` reaches

    A_gate(f) = min(amplitude_m, sqrt(2) * accel_rms_ms2 / (2 pi f)^2),

i.e. when its harmonic's RMS acceleration at the antinode reaches ``accel_rms_ms2`` *or* its
displacement reaches ``amplitude_m``. The acceleration term is the published practice's quantity
(a 10-minute vertical acceleration RMS of 3 cm/s^2, see :mod:`~vivride_ros.estimation.baseline`)
and governs above the crossover ``f_c = sqrt(sqrt(2) accel_rms / amplitude_m) / (2 pi)``
(0.155 Hz with the defaults 0.02 m/s^2 and 0.03 m); below it the displacement term keeps the
low-frequency sensitivity (3 cm/s^2 RMS is 10.7 cm at 0.1 Hz).

**Persistence against amplitude.** Buffeting of a lightly damped mode has a Rayleigh envelope
whose correlation time is ``tau(f) = 1 / (2 pi f zeta)`` (about 100 s at 0.33 Hz for
``zeta = 0.5 %``): over one analysis window it can look as steady as a lock-in. What separates
the two is time measured in ``tau``. The persistence required of a track that has held at least
the amplitude ``A`` (with every one-window criterion) is

    T_req(A, f) = onset_min_s + slow_tau * tau_min(f) * (1 - min(A / amplitude_m, 1)^2),

``tau_min = 1 / (2 pi f damping_ratio_min)``, growing to ``onset_min_s + slow_tau tau_min``
as the amplitude falls. The quadratic comes from the Rayleigh tail: buffeting of rms ``sigma``
exceeds ``A`` with probability ``exp(-A^2 / 2 sigma^2)``, so the selectivity that the
persistence must add grows with ``amplitude_m^2 - A^2``.

**The fast path, and the span evidence up to it.** Only at and above the *evidence amplitude*
``A_ev = evidence_multiple * amplitude_m`` is one window enough (``T_req = onset_min_s``, no
span evidence: the fast path, a large lock-in is declared fast). Below it the span evidence is
asked for, over at least ``onset_min_s + span_min_tau tau_min``:

    T_req(A, f) = max(onset_min_s + slow_tau tau_min (1 - min(A / amplitude_m, 1)^2),
                      onset_min_s + span_min_tau tau_min)          for A < A_ev.

Why: a buffeting envelope of rms ``sigma`` passes ``amplitude_m`` with probability
``exp(-amplitude_m^2 / 2 sigma^2)``: 13.5 % of the time at 15 mm rms for 30 mm, and its peaks
hold the one-window criteria for ``onset_min_s`` a few times an hour (bench/bench_decision.py
``--buffeting``: 20-23 false VIV declarations per 2 h at 15 mm rms per mode, every one above
``amplitude_m`` with the fast path, none by the span). Over one correlation time its peak
frequency wanders by about its half-power half-width ``zeta f``, a lock-in's does not
(``span_min_tau = 1``).
``evidence_multiple = 2.5`` from the same tail: buffeting of rms ``amplitude_m / 2`` (15 mm for
30 mm, the issue's highest level) passes ``2.5 amplitude_m`` with probability ``exp(-12.5) =
3.7e-6`` per independent envelope value, i.e. about 0.06 times a day over 11 modes with
``86400 / tau_min`` values a day each (``tau_min`` = 57 s at 0.557 Hz); at 0.557 Hz ``A_ev``
(75 mm) is above the closure amplitude ``0.04 / f`` (72 mm), which the advisory posts on the
amplitude of now whatever the classification.

**Evidence over the span.** Below the evidence amplitude the track's history over that span (one
entry per update: a complex phasor of the measured deflection shape at a fixed reference frequency,
the amplitude, the peak frequency and the shape check) must also show a steady tone
(:func:`span_statistics`):

* *coherence* (narrowness against the damping-implied width): ``|sum z_k e^{-2 pi i df t_k}| /
  sum |z_k|`` at the best frequency offset ``df`` (pulse-pair estimate). A tone gives 1 whatever
  its amplitude wander; a random response with correlation time ``tau`` over a span ``T >> tau``
  gives about ``sqrt(2 tau / T)``: its spectral line is ``2 zeta f`` wide, a tone's ``1 / T``.
* *envelope*: the coefficient of variation of ``|z_k|`` after a straight line (growth, decay) is
  removed (a lock-in with +-10 % wander: <= 0.07; a Rayleigh envelope: 0.52).
* *frequency*: the std of the per-update peak frequencies, in units of the damping-implied
  half-power half-width ``zeta_min f``.
* *shape*: the measured deflection shape never contradicted the configured mode
  (:mod:`~vivride_ros.estimation.modeshape`) over the span.

**A prior from outside (the wind).** The required persistence may be scaled per bridge mode by
a :class:`PersistencePrior`, an input of the tracker's update that knows nothing of where it
comes from: the pipeline derives it from the wind (:mod:`vivride_ros.wind`): below 1 for a mode
whose lock-in window holds the present wind (a lock-in is likely: less persistence), above 1 for
every mode at high turbulence outside every window (buffeting is likely: more). The scale
multiplies ``T_req`` as a whole; the criteria themselves do not change, and the advisory never
waits for the classification (the safety path evaluates every component whatever its state).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vivride_ros.estimation.spectrum import FloatArray


def amplitude_gate_m(frequency_hz: float, accel_rms_ms2: float, amplitude_m: float) -> float:
    """Displacement amplitude, m, of the gate at ``frequency_hz``: the smaller of
    ``amplitude_m`` and the amplitude whose harmonic RMS acceleration is ``accel_rms_ms2``
    (``sqrt(2) a_rms / (2 pi f)^2``). Non-positive or non-finite frequencies give ``amplitude_m``."""
    if not (math.isfinite(frequency_hz) and frequency_hz > 0):
        return float(amplitude_m)
    return float(min(amplitude_m, math.sqrt(2.0) * accel_rms_ms2 / (2.0 * math.pi * frequency_hz) ** 2))


def correlation_time_s(frequency_hz: float, damping_ratio: float) -> float:
    """Envelope correlation time ``1 / (2 pi f zeta)``, s, of a mode of damping ratio ``zeta``
    under broadband forcing (the decay time of its free-vibration envelope)."""
    return 1.0 / (2.0 * math.pi * frequency_hz * damping_ratio)


#: Bounds of a :class:`PersistencePrior`'s scales (a prior may halve or treble the persistence
#: a few times over, never remove it or hold a declaration off for ever).
MIN_PERSISTENCE_SCALE = 0.05
MAX_PERSISTENCE_SCALE = 4.0


def _clipped(s: float) -> float:
    return float(min(max(s, MIN_PERSISTENCE_SCALE), MAX_PERSISTENCE_SCALE)) \
        if math.isfinite(s) else 1.0


@dataclass(frozen=True)
class PersistenceScale:
    """How a prior changes the persistence curve of one mode: ``time`` multiplies the required
    persistence ``T_req`` as a whole; ``amplitude`` (>= 1) multiplies the curve's amplitudes (the
    fast amplitude, where its quadratic falls to ``onset_min_s``, and the evidence amplitude,
    where the span evidence is no longer asked for), as a buffeting of that many times the rms
    would need by the curve's Rayleigh argument. Both are
    clipped to [:data:`MIN_PERSISTENCE_SCALE`, :data:`MAX_PERSISTENCE_SCALE`]."""

    time: float = 1.0
    amplitude: float = 1.0

    @property
    def time_scale(self) -> float:
        return _clipped(self.time)

    @property
    def amplitude_scale(self) -> float:
        return max(_clipped(self.amplitude), 1.0)

    @property
    def neutral(self) -> bool:
        return self.time_scale == 1.0 and self.amplitude_scale == 1.0


@dataclass(frozen=True)
class PersistencePrior:
    """The persistence curve's scales by bridge mode (an input from outside the tracker).

    ``by_mode``: bridge mode index -> :class:`PersistenceScale`; ``default``: the scale of every
    other track (an unmodelled one, index -1, included).
    """

    by_mode: Mapping[int, PersistenceScale] = field(default_factory=dict)
    default: PersistenceScale = PersistenceScale()

    def scale(self, mode_index: int) -> PersistenceScale:
        """The scale of a track matched to bridge mode ``mode_index``."""
        return self.by_mode.get(mode_index, self.default)


def required_persistence_s(
    amplitude_m: float | FloatArray,
    frequency_hz: float,
    *,
    fast_amplitude_m: float,
    onset_min_s: float,
    slow_tau: float,
    damping_ratio_min: float,
    scale: float = 1.0,
    evidence_amplitude_m: float | None = None,
    span_min_tau: float = 0.0,
) -> float | FloatArray:
    """Persistence, s, required of a track that has held at least ``amplitude_m`` (see the module
    docstring): ``scale (onset_min_s + slow_tau tau_min(f) (1 - min(A / fast_amplitude_m,
    1)^2))``, at least ``scale (onset_min_s + span_min_tau tau_min(f))`` below
    ``evidence_amplitude_m`` (the fast amplitude, where span evidence stops being asked for;
    None: ``fast_amplitude_m``) (scalar or array ``amplitude_m``; ``scale``: a
    :class:`PersistencePrior`'s)."""
    a = np.asarray(amplitude_m, dtype=float)
    u = np.clip(a / fast_amplitude_m, 0.0, 1.0) if fast_amplitude_m > 0 else np.ones_like(a)
    tau = correlation_time_s(frequency_hz, damping_ratio_min)
    out = onset_min_s + max(slow_tau, 0.0) * tau * (1.0 - u * u)
    if span_min_tau > 0:
        top = fast_amplitude_m if evidence_amplitude_m is None else evidence_amplitude_m
        out = np.where(a < top, np.maximum(out, onset_min_s + span_min_tau * tau), out)
    if scale != 1.0:
        out = out * scale
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class SpanStats:
    """Statistics of a track's history over one span (see :func:`span_statistics`).

    ``coherence`` (0..1), ``envelope_cv`` (detrended), ``frequency_offset_hz`` (best offset of
    the phasors from their reference frequency), ``frequency_std_hz`` (std of the per-update
    peak frequencies), ``n`` entries over ``span_s`` seconds.
    """

    coherence: float
    envelope_cv: float
    frequency_offset_hz: float
    frequency_std_hz: float
    n: int
    span_s: float


def span_statistics(t_s: FloatArray, phasor: np.ndarray, peak_frequency_hz: FloatArray) -> SpanStats:
    """Coherence, envelope steadiness and frequency spread of a sequence of phasors.

    Args:
        t_s: entry times, s (increasing).
        phasor: complex amplitudes at one fixed reference frequency, phases referenced to one
            absolute time (a tone at the reference frequency + ``df`` rotates as
            ``e^{2 pi i df t}``).
        peak_frequency_hz: the peak frequency measured at each entry, Hz.

    The frequency offset is the pulse-pair estimate ``angle(sum z_{k+1} conj(z_k)) / (2 pi dt)``
    (Kay 1989), consistent for phase increments below pi per step; the coherence is
    ``|sum z_k e^{-2 pi i df t_k}| / sum |z_k|``. With fewer than 3 entries every statistic is
    trivially satisfied (coherence 1, CV 0, spread 0).
    """
    t = np.asarray(t_s, dtype=float)
    z = np.asarray(phasor, dtype=complex)
    fk = np.asarray(peak_frequency_hz, dtype=float)
    n = int(z.size)
    span = float(t[-1] - t[0]) if n else 0.0
    if n < 3:
        return SpanStats(1.0, 0.0, 0.0, 0.0, n, span)
    mag = np.abs(z)
    total = float(mag.sum())
    if not total > 0:
        return SpanStats(0.0, math.inf, 0.0, 0.0, n, span)
    dt = float(np.mean(np.diff(t)))
    pp = complex(np.sum(z[1:] * np.conj(z[:-1])))
    df = math.atan2(pp.imag, pp.real) / (2.0 * math.pi * dt) if dt > 0 else 0.0
    coh = abs(complex(np.sum(z * np.exp(-2j * math.pi * df * (t - t[0]))))) / total
    tc = t - t.mean()
    den = float(np.dot(tc, tc))
    slope = float(np.dot(tc, mag) / den) if den > 0 else 0.0
    resid = mag - mag.mean() - slope * tc
    cv = float(np.std(resid) / mag.mean())
    return SpanStats(float(min(coh, 1.0)), cv, float(df), float(np.std(fk)), n, span)


class TrackHistory:
    """One track's recent observations (one entry per update), in growable numpy arrays.

    Columns: ``t`` (s), ``z`` (complex phasor), ``a`` (amplitude, m), ``f`` (peak frequency,
    Hz), ``shape_ok``, ``checked`` (the shape was checkable), ``on`` (the one-window criteria
    held), ``segment`` (phasor reference segment). Memory is bounded by :meth:`prune`.
    """

    _FIELDS = (("t", float), ("z", complex), ("a", float), ("f", float), ("shape_ok", bool),
               ("checked", bool), ("on", bool), ("segment", np.int64))

    def __init__(self, capacity: int = 64) -> None:
        self._cap = max(int(capacity), 4)
        self._cols = {name: np.zeros(self._cap, dtype=dt) for name, dt in self._FIELDS}
        self._lo = 0
        self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    def clear(self) -> None:
        self._lo = self._hi = 0

    def append(self, t: float, z: complex, a: float, f: float, shape_ok: bool, checked: bool,
               on: bool, segment: int) -> None:
        if self._hi == self._cap:
            n = len(self)
            if n > self._cap // 2:  # grow; else compact in place
                self._cap *= 2
            for name, dt in self._FIELDS:
                col = np.zeros(self._cap, dtype=dt)
                col[:n] = self._cols[name][self._lo:self._hi]
                self._cols[name] = col
            self._lo, self._hi = 0, n
        i = self._hi
        for name, v in zip(("t", "z", "a", "f", "shape_ok", "checked", "on", "segment"),
                           (t, z, a, f, shape_ok, checked, on, segment)):
            self._cols[name][i] = v
        self._hi += 1

    def merge_last(self, t: float, z: complex, a: float, f: float, shape_ok: bool,
                   checked: bool, on: bool, segment: int) -> None:
        """Replace the newest entry by this observation, keeping its flags only where both
        held (several updates within one history step count as one entry)."""
        i = self._hi - 1
        c = self._cols
        c["t"][i], c["z"][i], c["a"][i], c["f"][i] = t, z, a, f
        c["shape_ok"][i] &= shape_ok
        c["checked"][i] |= checked
        c["on"][i] &= on
        c["segment"][i] = segment

    def prune(self, now_s: float, keep_s: float, max_entries: int) -> None:
        """Drop entries older than ``keep_s`` before ``now_s`` and beyond ``max_entries``."""
        t = self.col("t")
        drop = int(np.searchsorted(t, now_s - keep_s, side="left"))
        drop = max(drop, len(self) - max_entries)
        self._lo += max(drop, 0)
        if len(self) == 0:
            self._lo = self._hi = 0

    def col(self, name: str) -> np.ndarray:
        """A column over the kept entries, oldest first (a view: do not keep it)."""
        return self._cols[name][self._lo:self._hi]


def held_span(
    hist: TrackHistory,
    now_s: float,
    frequency_hz: float,
    *,
    fast_amplitude_m: float,
    onset_min_s: float,
    slow_tau: float,
    damping_ratio_min: float,
    scale: float = 1.0,
    evidence_amplitude_m: float | None = None,
    span_min_tau: float = 0.0,
) -> tuple[int, float, float, float]:
    """The span the decision judges: ``(start, persistence_s, required_s, held_amplitude_m)``.

    Going back from the newest entry while the one-window criteria held, the running minimum of
    the amplitude is the amplitude held since each entry; the first (shortest) span whose length
    reaches :func:`required_persistence_s` of its held amplitude is returned. Without one, the
    longest span (all entries since the criteria last failed) with its persistence and
    requirement. ``start`` indexes the history's entries; -1 when the newest entry is not on.
    ``scale``: the requirement's prior scale (:class:`PersistencePrior`);
    ``evidence_amplitude_m``, ``span_min_tau``: :func:`required_persistence_s`'s.
    """
    on = hist.col("on")
    if not len(on) or not on[-1]:
        return -1, 0.0, math.nan, math.nan
    off = np.flatnonzero(~on)
    first = int(off[-1]) + 1 if off.size else 0
    t = hist.col("t")[first:][::-1]
    a_min = np.minimum.accumulate(hist.col("a")[first:][::-1])
    persistence = now_s - t
    required = np.asarray(required_persistence_s(
        a_min, frequency_hz, fast_amplitude_m=fast_amplitude_m, onset_min_s=onset_min_s,
        slow_tau=slow_tau, damping_ratio_min=damping_ratio_min, scale=scale,
        evidence_amplitude_m=evidence_amplitude_m, span_min_tau=span_min_tau))
    ok = np.flatnonzero(persistence >= required)
    k = int(ok[0]) if ok.size else len(t) - 1
    return (first + (len(t) - 1 - k), float(persistence[k]), float(required[k]),
            float(a_min[k]))


def history_statistics(hist: TrackHistory, start: int) -> SpanStats:
    """:func:`span_statistics` of the entries from ``start`` on, per phasor segment; the worst
    segment counts (lowest coherence, highest envelope CV and frequency spread)."""
    t, z, f, seg = (hist.col(n)[start:] for n in ("t", "z", "f", "segment"))
    worst: SpanStats | None = None
    for s in np.unique(seg):
        m = seg == s
        st = span_statistics(t[m], z[m], f[m])
        if worst is None:
            worst = st
        else:
            worst = SpanStats(min(worst.coherence, st.coherence),
                              max(worst.envelope_cv, st.envelope_cv), worst.frequency_offset_hz,
                              max(worst.frequency_std_hz, st.frequency_std_hz),
                              worst.n + st.n, max(worst.span_s, st.span_s))
    assert worst is not None
    return worst


#: Names of the decision criteria, in report order.
WINDOW_CRITERIA = ("gate", "dominance", "envelope", "snr")
SPAN_CRITERIA = ("coherence", "span_envelope", "frequency", "shape")


@dataclass(frozen=True)
class DecisionEvidence:
    """Which VIV criteria hold for a track at one update (reported on /diagnostics).

    One-window criteria (this update): ``gate`` (amplitude >= ``gate_m``), ``dominance``,
    ``envelope`` (window envelope CV), ``snr``. Persistence: the track has held at least
    ``held_amplitude_m`` with every one-window criterion for ``persistence_s`` of the
    ``required_s`` that amplitude needs. Span criteria over that persistence (None: not
    evaluated, i.e. at or above the evidence amplitude, or no span yet): ``coherence``,
    ``span_envelope``, ``frequency``, ``shape``; with their values.
    """

    gate_m: float
    window: tuple[bool, bool, bool, bool]
    persistence_s: float
    required_s: float
    held_amplitude_m: float
    span: tuple[bool, bool, bool, bool] | None = None
    coherence: float = math.nan
    span_envelope_cv: float = math.nan
    frequency_std_rel: float = math.nan
    shape_checked: bool = False
    #: the prior's scale of ``required_s`` (:class:`PersistencePrior`; 1: none)
    persistence_scale: float = 1.0

    @property
    def window_ok(self) -> bool:
        return all(self.window)

    @property
    def span_ok(self) -> bool:
        return self.span is None or all(self.span)

    @property
    def persistent(self) -> bool:
        return self.window_ok and self.persistence_s >= self.required_s

    @property
    def declared(self) -> bool:
        """Every criterion holds: the track may be declared VIV."""
        return self.persistent and self.span_ok

    def held(self) -> tuple[str, ...]:
        """Names of the criteria that hold."""
        names = [n for n, ok in zip(WINDOW_CRITERIA, self.window) if ok]
        if self.persistent:
            names.append("persistence")
        if self.span is not None:
            names.extend(n for n, ok in zip(SPAN_CRITERIA, self.span) if ok)
        return tuple(names)

    def failed(self) -> tuple[str, ...]:
        """Names of the criteria that do not hold."""
        names = [n for n, ok in zip(WINDOW_CRITERIA, self.window) if not ok]
        if not self.persistence_s >= self.required_s:
            names.append("persistence")
        if self.span is not None:
            names.extend(n for n, ok in zip(SPAN_CRITERIA, self.span) if not ok)
        return tuple(names)

    def describe(self) -> str:
        """One line, e.g. ``gate 0.0066 m; held >= 0.0101 m for 310 s (needs 725 s); failing:
        persistence`` or ``gate 0.0023 m; held >= 0.0072 m for 560 s (needs 555 s); coherence
        0.97, span envelope 0.12, frequency 0.41, shape ok; failing: frequency``."""
        parts = [f"gate {self.gate_m:.4f} m"]
        if self.window_ok:
            prior = (f", x{self.persistence_scale:.2g} wind prior"
                     if self.persistence_scale != 1.0 else "")
            parts.append(f"held >= {self.held_amplitude_m:.4f} m for {self.persistence_s:.0f} s "
                         f"(needs {self.required_s:.0f} s{prior})")
        if self.span is not None:
            shape = ("ok" if self.span[3] else "contradicted") if self.shape_checked else "n/a"
            parts.append(f"coherence {self.coherence:.2f}, span envelope "
                         f"{self.span_envelope_cv:.2f}, frequency {self.frequency_std_rel:.2f}, "
                         f"shape {shape}")
        bad = self.failed()
        parts.append("failing: " + ", ".join(bad) if bad else "all criteria hold")
        return "; ".join(parts)
