"""The decision's pieces (vivride_ros.estimation.evidence) against closed forms: the gate's
displacement at the published numbers, the persistence curve's ends, the span statistics of a
tone, of an amplitude-modulated tone and of random phasors, the held span of a history."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vivride_ros.estimation import TrackerParams
from vivride_ros.estimation.evidence import (
    DecisionEvidence,
    TrackHistory,
    amplitude_gate_m,
    correlation_time_s,
    held_span,
    required_persistence_s,
    span_statistics,
)


@pytest.mark.parametrize(("f_hz", "amp_m"), [(0.10, 0.1075), (0.197, 0.0277), (0.33, 0.00987),
                                             (0.52, 0.00397)])
def test_gate_at_3cm_s2_is_the_issues_displacement_table(f_hz, amp_m):
    # issue 14: 3 cm/s^2 RMS is 10.7 cm at 0.10 Hz, 2.8 cm at 0.197, 0.99 cm at 0.33, 0.40 cm at
    # 0.52 (amplitude 0.0424 m/s^2 over (2 pi f)^2); with a 1 m displacement gate it governs
    assert amplitude_gate_m(f_hz, 0.03, 1.0) == pytest.approx(amp_m, rel=3e-3)
    assert amplitude_gate_m(f_hz, 0.03, 0.03) == pytest.approx(min(amp_m, 0.03), rel=3e-3)


def test_default_gate_crossover_is_at_0155_hz():
    p = TrackerParams()
    f_c = math.sqrt(math.sqrt(2) * p.accel_rms_on_ms2 / p.amplitude_on_m) / (2 * math.pi)
    assert f_c == pytest.approx(0.155, abs=5e-4)
    assert amplitude_gate_m(0.9 * f_c, p.accel_rms_on_ms2, p.amplitude_on_m) == p.amplitude_on_m
    assert amplitude_gate_m(1.1 * f_c, p.accel_rms_on_ms2, p.amplitude_on_m) < p.amplitude_on_m


def test_persistence_curve_ends_and_its_quadratic():
    kw = dict(fast_amplitude_m=0.03, onset_min_s=25.0, slow_tau=8.0, damping_ratio_min=0.005)
    tau = 1 / (2 * math.pi * 0.33 * 0.005)
    assert correlation_time_s(0.33, 0.005) == pytest.approx(tau)
    assert required_persistence_s(0.03, 0.33, **kw) == 25.0
    assert required_persistence_s(0.3, 0.33, **kw) == 25.0
    assert required_persistence_s(0.0, 0.33, **kw) == pytest.approx(25 + 8 * tau)
    assert required_persistence_s(0.015, 0.33, **kw) == pytest.approx(25 + 8 * tau * 0.75)
    arr = required_persistence_s(np.array([0.0, 0.015, 0.06]), 0.33, **kw)
    np.testing.assert_allclose(arr, [25 + 8 * tau, 25 + 6 * tau, 25])


def test_span_evidence_is_asked_up_to_the_evidence_amplitude_over_one_correlation_time():
    # the module docstring: below evidence_amplitude_m at least onset_min_s + span_min_tau tau;
    # at and above it onset_min_s (the fast path); the quadratic governs where it is longer
    kw = dict(fast_amplitude_m=0.03, onset_min_s=25.0, slow_tau=8.0, damping_ratio_min=0.005,
              evidence_amplitude_m=0.075, span_min_tau=1.0)
    tau = 1 / (2 * math.pi * 0.557 * 0.005)  # 57.1 s
    arr = required_persistence_s(np.array([0.0, 0.015, 0.029, 0.03, 0.05, 0.0749, 0.075, 0.3]),
                                 0.557, **kw)
    # (at 29 mm the quadratic asks 8 (1 - (29/30)^2) = 0.52 tau: the floor governs)
    np.testing.assert_allclose(arr, [25 + 8 * tau, 25 + 6 * tau, 25 + tau, 25 + tau, 25 + tau,
                                     25 + tau, 25, 25])
    assert required_persistence_s(0.05, 0.557, **kw, scale=0.5) == pytest.approx((25 + tau) / 2)
    p = TrackerParams()  # the defaults the docstring derives: 2.5 x 3 cm, one tau
    assert (p.evidence_amplitude_multiple, p.span_min_tau) == (2.5, 1.0)
    # 7.5 cm is 5 rms of 15 mm buffeting: exp(-12.5) of the time (Rayleigh tail)
    assert math.exp(-(p.evidence_amplitude_multiple * p.amplitude_on_m) ** 2 / (2 * 0.015**2)) \
        == pytest.approx(3.7e-6, rel=0.01)
    # a track held at 5 cm for 60 s (under 25 + tau) is not due; for 85 s it is, on its span
    _, pers, req, _ = held_span(_history([0.05] * 18, [True] * 18), 85.0, 0.557, **kw)
    assert req == pytest.approx(25 + tau) and pers >= req
    _, pers, req, _ = held_span(_history([0.05] * 13, [True] * 13), 60.0, 0.557, **kw)
    assert req == pytest.approx(25 + tau) and pers < req


def _tone(t, df=0.0, am=0.0, am_period=200.0):
    return (1 + am * np.sin(2 * np.pi * t / am_period)) * np.exp(2j * np.pi * df * t + 0.3j)


def test_span_statistics_of_a_tone_and_an_amplitude_modulated_tone():
    t = np.arange(0, 800, 5.0)
    st = span_statistics(t, 0.01 * _tone(t, df=3e-4), np.full(len(t), 0.33))
    assert st.coherence == pytest.approx(1.0, abs=1e-9)
    assert st.envelope_cv == pytest.approx(0.0, abs=1e-9)
    assert st.frequency_offset_hz == pytest.approx(3e-4, rel=1e-6)
    assert st.frequency_std_hz == 0.0 and st.n == len(t) and st.span_s == t[-1]
    # +-10 % sinusoidal wander over whole periods: CV = 0.1 / sqrt 2; the phase stays coherent
    st = span_statistics(t, _tone(t, am=0.1), np.full(len(t), 0.33))
    assert st.coherence == pytest.approx(1.0, abs=1e-9)
    assert st.envelope_cv == pytest.approx(0.1 / math.sqrt(2), rel=0.03)
    # a steady growth is not unsteadiness (the straight line is removed)
    st = span_statistics(t, (1 + t / 400) * _tone(t), np.full(len(t), 0.33))
    assert st.envelope_cv == pytest.approx(0.0, abs=1e-9)


def test_span_statistics_of_independent_random_phasors():
    # E|sum z| / sum|z| = 1/sqrt(n) for iid circular Gaussian z (Rayleigh means); over 200
    # draws of n = 100 the mean is 0.1 within a few percent (the offset search adds a little)
    rng = np.random.default_rng(7)
    t = np.arange(100) * 5.0
    coh = [span_statistics(t, rng.normal(size=100) + 1j * rng.normal(size=100),
                           rng.normal(0.33, 1e-3, 100)).coherence for _ in range(200)]
    assert np.mean(coh) == pytest.approx(0.1, rel=0.25)
    assert max(coh) < 0.35


def test_fewer_than_three_entries_claim_nothing_against_the_track():
    st = span_statistics(np.array([0.0, 5.0]), np.array([1.0, 1j]), np.array([0.3, 0.31]))
    assert (st.coherence, st.envelope_cv, st.frequency_std_hz) == (1.0, 0.0, 0.0)


def _history(amps, on, step=5.0):
    h = TrackHistory(capacity=4)
    for k, (a, o) in enumerate(zip(amps, on)):
        h.append(k * step, complex(a), a, 0.33, True, True, o, 1)
    return h


def test_held_span_is_the_shortest_span_that_meets_its_amplitudes_persistence():
    kw = dict(fast_amplitude_m=0.03, onset_min_s=25.0, slow_tau=8.0, damping_ratio_min=0.005)
    # 0.04 m for the last 40 s: the fast path, 25 s (the newest entry is at 195 s)
    amps = [0.01] * 32 + [0.04] * 8
    h = _history(amps, [True] * 40)
    start, pers, req, held = held_span(h, 195.0, 0.33, **kw)
    assert (pers, req, held) == (25.0, 25.0, 0.04) and start == 34
    # 0.01 m throughout: needs 25 + 8 tau (1 - 1/9) = 710 s; 195 s held is not enough
    h = _history([0.01] * 40, [True] * 40)
    start, pers, req, held = held_span(h, 195.0, 0.33, **kw)
    assert start == 0 and pers == 195.0 and held == 0.01
    assert req == pytest.approx(required_persistence_s(0.01, 0.33, **kw))
    # a failed update breaks the run; the newest failing: nothing is held
    h = _history([0.05] * 10, [True] * 3 + [False] + [True] * 6)
    start, pers, _, _ = held_span(h, 45.0, 0.33, **kw)
    assert start == 4 and pers == 25.0
    assert held_span(_history([0.05] * 3, [True, True, False]), 10.0, 0.33, **kw)[0] == -1


def test_history_is_bounded_and_keeps_order_through_growth_and_pruning():
    h = TrackHistory(capacity=4)
    for k in range(1000):
        h.append(float(k), complex(k), float(k), 0.3, True, False, True, 1)
        h.prune(float(k), 50.0, 40)
        assert len(h) <= 40
    assert h.col("t").tolist() == [float(k) for k in range(960, 1000)]
    h.merge_last(2000.0, 0j, 1.0, 0.3, False, True, False, 2)
    assert h.col("t")[-1] == 2000.0 and not h.col("on")[-1] and h.col("checked")[-1]
    h.clear()
    assert len(h) == 0


def test_evidence_names_what_holds_and_what_does_not():
    ev = DecisionEvidence(gate_m=0.0066, window=(True, True, True, True), persistence_s=310.0,
                          required_s=725.0, held_amplitude_m=0.0101)
    assert not ev.declared and ev.failed() == ("persistence",)
    assert ev.held() == ("gate", "dominance", "envelope", "snr")
    assert "310 s (needs 725 s)" in ev.describe() and "failing: persistence" in ev.describe()
    ev = DecisionEvidence(gate_m=0.0023, window=(True, True, True, True), persistence_s=560.0,
                          required_s=555.0, held_amplitude_m=0.0072,
                          span=(True, True, False, True), coherence=0.97, span_envelope_cv=0.12,
                          frequency_std_rel=0.41, shape_checked=True)
    assert not ev.declared and ev.failed() == ("frequency",)
    assert "frequency 0.41" in ev.describe() and "shape ok" in ev.describe()
    ev = DecisionEvidence(gate_m=0.03, window=(True, False, False, True), persistence_s=0.0,
                          required_s=math.nan, held_amplitude_m=math.nan)
    assert ev.failed() == ("dominance", "envelope", "persistence")
    assert "held" not in ev.describe()
