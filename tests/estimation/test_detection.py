"""VIV detection as sensitive as published practice (issue 14).

Oracles from outside the tracker: the published rule's threshold (3 cm/s^2 RMS of vertical
acceleration) turned into a displacement amplitude in closed form, ``sqrt(2) 0.03 / (2 pi f)^2``;
the real Bergsoysund ambient recording (../shared/data) as the noise; injected VIV of known
frequency, amplitude and shape; the documented persistence curve written out here from its
formula; and the benchmark's buffeting model with and without the span evidence.
"""

from __future__ import annotations

import math
import numpy as np
import pytest

from vivride_ros.estimation import SensorConfig, TrackerParams, VivTracker, estimate_viv
from vivride_ros.estimation.simulate import deck_ambient, lockin_envelope, sine_modes, viv_accel

FS = 10.0
L_M = 1700.0
#: Test deck: one sinusoidal mode at each injected frequency (1..4 half-waves).
TEST_FREQS = [0.10, 0.197, 0.33, 0.52]
TEST_MODES = sine_modes(TEST_FREQS, L_M)
#: Three real sensors (three deck sections) placed on the test deck off every mode's nodes.
USE = ("2S", "4N", "5S")
XS = (0.2 * L_M, 0.45 * L_M, 0.7 * L_M)
T_ON = 120.0  # the VIV starts after a full window of the real ambient alone


def published_amplitude_m(f_hz: float, rms_ms2: float = 0.03) -> float:
    """Displacement amplitude of a harmonic whose acceleration RMS is ``rms_ms2``."""
    return math.sqrt(2.0) * rms_ms2 / (2.0 * math.pi * f_hz) ** 2


def documented_persistence_s(amp_m: float, f_hz: float) -> float:
    """README: onset_min_s + persistence_slow_tau tau (1 - min(A/3 cm, 1)^2), at least
    onset_min_s + span_min_tau tau below 2.5 x 3 cm (tau = 1 / (2 pi f zeta_min))."""
    p = TrackerParams()
    u = min(amp_m / p.amplitude_on_m, 1.0)
    tau = 1.0 / (2 * math.pi * f_hz * p.damping_ratio_min)
    curve = p.onset_min_s + p.persistence_slow_tau * tau * (1 - u * u)
    if amp_m < p.evidence_amplitude_multiple * p.amplitude_on_m:
        curve = max(curve, p.onset_min_s + p.span_min_tau * tau)
    return curve


@pytest.fixture(scope="module")
def ambient(bergsoysund):
    names, _, acc = bergsoysund
    return [acc[:, names.index(u)] for u in USE]


def _inject(noise, f_hz, amp_m, wander=0.0, seed=1, phase=0.7):
    t = np.arange(len(noise[0])) / FS
    mi = TEST_FREQS.index(f_hz)
    env = lockin_envelope(t, amp_m, start_s=T_ON, wander=wander, seed=seed)
    return t, [x + viv_accel(t, f_hz, env * math.sin((mi + 1) * math.pi * xs / L_M), phase)
               for x, xs in zip(noise, XS)]


def _first_declaration(t, signals, settle_s=0.0, **params):
    """Stream the record (1 s blocks, update every 5 s): ``(first VIV result, result
    settle_s later)``, or ``(None, None)``."""
    sensors = [SensorConfig(u, x, ("z",), FS) for u, x in zip(USE, XS)]
    tr = VivTracker(sensors, TEST_MODES, **params)
    nb = int(FS)
    first = None
    for i in range(0, len(t), nb):
        for s, a in zip(sensors, signals):
            tr.add_block(s.id, float(t[i]), FS, a[i:i + nb])
        if (i + nb) % int(5 * FS) == 0:
            r = tr.update((i + nb) / FS)
            if r.is_viv and first is None:
                first = r
            if first is not None and r.time_s >= first.time_s + settle_s:
                return first, r
    return first, None


@pytest.mark.parametrize(("f_hz", "wander"), [(0.10, 0.0), (0.197, 0.0), (0.33, 0.0), (0.52, 0.0),
                                              (0.33, 0.1), (0.52, 0.1)])
def test_the_published_threshold_is_declared_on_the_real_ambient(ambient, f_hz, wander):
    """A steady lock-in at 3 cm/s^2 RMS (1.0 cm at 0.33 Hz, 0.40 cm at 0.52 Hz), also with a
    +-10 % slow amplitude wander, in the real Bergsoysund noise of three sensors: declared
    within the 22-minute record, at the right mode, frequency and amplitude, after the
    persistence the documented curve requires (the fixed 3 cm gate never declared 0.33/0.52 Hz)."""
    amp = published_amplitude_m(f_hz)
    t, sig = _inject(ambient, f_hz, amp, wander)
    r, later = _first_declaration(t, sig, settle_s=100.0)
    assert r is not None, (f_hz, amp)
    assert r.dominant.evidence is not None and r.dominant.evidence.declared
    assert later is not None  # a window after the declaration, still within the record
    d = later.dominant
    assert later.is_viv and d.state.name == "LOCKED"
    assert d.bridge_mode_index == TEST_FREQS.index(f_hz)
    assert d.frequency_hz == pytest.approx(f_hz, abs=1e-3)
    assert d.amplitude_m == pytest.approx(amp, rel=0.05 + wander)
    assert d.shape_ok and d.shape_mac > 0.99
    delay = r.time_s - T_ON
    lo = documented_persistence_s(amp * (1 + wander) * 1.03, f_hz)
    hi = documented_persistence_s(amp * (1 - wander) * 0.97, f_hz) + TrackerParams().window_s + 25
    assert lo <= delay <= hi, (delay, lo, hi)


def test_the_new_users_2cm_lockin_at_052_hz_is_declared(ambient):
    """Issue 14's first case: a steady 2.1 cm lock-in at 0.52 Hz (0.22 m/s^2) was not flagged."""
    t, sig = _inject(ambient, 0.52, 0.021)
    r, _ = _first_declaration(t, sig)
    assert r is not None and r.dominant.amplitude_m == pytest.approx(0.021, rel=0.05)
    assert r.time_s - T_ON <= documented_persistence_s(0.021 * 0.97, 0.52) + 115


def test_a_lockin_below_the_gate_is_never_declared(ambient):
    """0.8x the acceleration gate (harmonic RMS 0.016 m/s^2) at 0.33 Hz over the whole record:
    the gate is a real threshold, not a formality."""
    p = TrackerParams()
    amp = 0.8 * published_amplitude_m(0.33, p.accel_rms_on_ms2)
    t, sig = _inject(ambient, 0.33, amp)
    assert _first_declaration(t, sig) == (None, None)


def test_estimate_viv_flags_a_2cm_wandering_lockin_at_033_hz(ambient):
    """Issue 14: one-window estimate_viv flagged 3.5 cm but not 2 cm at 0.33 Hz in this noise."""
    t, sig = _inject(ambient, 0.33, 0.02, wander=0.1)
    for a in range(int((T_ON + 60) * FS), len(t) - 900, 600):
        e = estimate_viv(sig[1][a:a + 900], FS)
        assert e.is_viv, e
        assert e.amplitude_m == pytest.approx(0.02 * abs(math.sin(3 * math.pi * XS[1] / L_M)),
                                              rel=0.12)


# ---------------------------------------------------------------------------------------------
# the guard: buffeting above the physical gate is not declared

FREQS = [0.082, 0.103, 0.121, 0.178, 0.197, 0.233, 0.276, 0.328, 0.381, 0.496, 0.557]
MODES = sine_modes(FREQS, L_M)
#: The physical gate with the old persistence: no persistence curve, no span evidence.
GATE_ONLY = dict(persistence_slow_tau=0.0, span_coherence_min=0.0, span_coherence_off=0.0,
                 span_envelope_cv_max=1e9, span_frequency_std_max=1e9, span_min_tau=0.0,
                 evidence_amplitude_multiple=1.0)


def _buffeting_events(sig, sensors, **params):
    tr = VivTracker(sensors, MODES, **params)
    nb = int(10 * FS)
    events, prev, candidates = [], False, 0
    for i in range(0, len(sig[0]), nb):
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, i / FS, FS, a[i:i + nb])
        r = tr.update(i / FS + 10.0)
        if r.is_viv and not prev:
            events.append(r)
        prev = r.is_viv
        candidates += any(tk.evidence is not None and tk.evidence.window_ok
                          and tk.amplitude_m < tr.params.amplitude_on_m for tk in r.tracks)
    return events, candidates


def test_buffeting_above_the_gate_needs_the_span_evidence_not_to_be_declared():
    """Lightly damped buffeting (6 mm rms per mode, 0.5 % damping) is far above the acceleration
    gate at the upper modes and passes the one-window criteria for minutes: with the old 25 s
    persistence the physical gate declares it many times an hour; with the persistence curve
    and the span evidence, never (the benchmark's setting: two sensors, traffic and faults)."""
    n = int(3600 * FS)
    xs = [425.0, 850.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(xs)]
    sig = deck_ambient(np.random.default_rng(5), n, FS, xs, L_M, FREQS, 0.006)
    naive, _ = _buffeting_events(sig, sensors, **GATE_ONLY)
    assert len(naive) >= 3
    assert all(e.dominant.amplitude_m < 0.03 for e in naive)  # small: the fixed gate was blind
    events, candidates = _buffeting_events(sig, sensors)
    assert events == []
    assert candidates > 50  # updates with a sub-3 cm track passing every one-window criterion


def test_buffeting_peaks_above_3cm_need_the_span_evidence_not_to_be_declared():
    """Buffeting of 15 mm rms per mode (no VIV in the stream: every declaration is false) passes
    3 cm 13.5 % of the time (exp(-2)): with the one-window fast path from 3 cm (issue 21's cause
    of false VIV) its peaks are declared within 30 minutes; with the span evidence asked up to
    7.5 cm over one correlation time, never."""
    n = int(1800 * FS)
    xs = [425.0, 850.0]
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(xs)]
    sig = deck_ambient(np.random.default_rng(7), n, FS, xs, L_M, FREQS, 0.015)
    fast_from_3cm, _ = _buffeting_events(sig, sensors, evidence_amplitude_multiple=1.0,
                                         span_min_tau=0.0)
    assert len(fast_from_3cm) >= 2
    assert all(0.03 <= e.dominant.amplitude_m < 0.075 for e in fast_from_3cm)
    events, _ = _buffeting_events(sig, sensors)
    assert events == []


# ---------------------------------------------------------------------------------------------
# persistence traded against amplitude, on white noise

@pytest.mark.parametrize("amp_m", [0.008, 0.016, 0.04])
def test_declaration_delay_follows_the_documented_curve(amp_m):
    """At 0.33 Hz in white noise: 0.8 cm waits ~11 minutes, 1.6 cm ~8, 4 cm (above the fast
    amplitude) is declared 25 s after the window shows it, as before."""
    f = 0.33
    xs = [0.2 * L_M, 0.45 * L_M, 0.7 * L_M]
    sensors = [SensorConfig(f"s{i}", x, ("z",), FS) for i, x in enumerate(xs)]
    req = documented_persistence_s(amp_m, f)
    t = np.arange(int((T_ON + req + 200) * FS)) / FS
    env = np.where(t >= T_ON, amp_m, 0.0)
    rng = np.random.default_rng(3)
    sig = [viv_accel(t, f, env * math.sin(3 * math.pi * x / L_M)) + rng.normal(0, 0.003, len(t))
           for x in xs]
    tr = VivTracker(sensors, TEST_MODES)
    first = None
    for i in range(0, len(t), int(5 * FS)):
        for s, a in zip(sensors, sig):
            tr.add_block(s.id, float(t[i]), FS, a[i:i + int(5 * FS)])
        r = tr.update(float(t[i]) + 5.0)
        if r.is_viv:
            first = r.time_s
            break
    assert first is not None
    # the persistence counts from when the window first reaches the gate (after T_ON, within
    # one window); the amplitude held over the span is amp_m within its noise
    delay = first - T_ON
    assert documented_persistence_s(amp_m * 1.03, f) <= delay
    assert delay <= documented_persistence_s(amp_m * 0.97, f) + tr.params.window_s + 10


def test_spike_clipping_of_many_windows_is_that_of_each() -> None:
    """The update clips all full windows in one call (``clip_spikes_many``: rows of one length
    stacked, medians per row); each result must be exactly what ``clip_spikes`` gives that
    window: spiky, clean, constant (no spread: untouched), NaN-holding, odd and even lengths."""
    from vivride_ros.estimation.detector import clip_spikes, clip_spikes_many

    rng = np.random.default_rng(8)
    xs = []
    for n in (9000, 9000, 9000, 9001, 9001, 450, 0):
        x = rng.standard_normal(n) * 1e-3
        if n and len(xs) % 2 == 0:
            x[rng.integers(0, n, 5)] = 0.5  # spikes
        xs.append(x)
    xs += [np.full(9000, 0.25), np.where(np.arange(9000) == 7, np.nan, xs[0])]
    got = clip_spikes_many(xs)
    assert sum(n for _, n in got) > 0
    for x, (xc, n) in zip(xs, got):
        ref, ref_n = clip_spikes(x)
        assert n == ref_n and np.array_equal(xc, ref, equal_nan=True)
