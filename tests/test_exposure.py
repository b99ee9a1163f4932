"""The equivalent amplitude over a crossing (issue 21), against closed forms and a Monte Carlo of
its own error model, and the history that follows a component through key changes."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from vivride_ros.estimation.nowcast import ComponentNow
from vivride_ros.estimation.tracker import TrackState
from vivride_ros.exposure import ExposureHistory, equivalent_amplitude_m
from vivride_ros.scenarios.truth import equivalent_envelope_m

STEP_S, SUPPORT_S = 5.0, 20.0


def _samples(envelope, t_end: float = 600.0, sd: float = 0.0):  # noqa: ANN001, ANN202
    t = np.arange(STEP_S, t_end + 1e-9, STEP_S)
    a = envelope(t)
    return t, a, np.full(t.size, sd), np.full(t.size, SUPPORT_S)


def test_a_steady_tone_weighs_its_amplitude_and_its_sigma_shrinks_with_the_crossing() -> None:
    t, a, sd, sup = _samples(lambda t: np.full(t.size, 0.05), sd=0.004)
    eq, eq_sd, cover = equivalent_amplitude_m(t, a, sd, sup, t[-1], np.array([74.25, 148.5]))
    # mean square A^2 + (noise power, not debiased: conservative)
    assert eq == pytest.approx(0.05, rel=0.01)
    # independent errors beyond one support: sigma sqrt(support / T), to first order
    assert eq_sd == pytest.approx(0.004 * np.sqrt(SUPPORT_S / np.array([74.25, 148.5])), rel=0.05)
    assert np.all(cover == 1.0)
    # one support is the amplitude of now and its own sigma
    one, one_sd, _ = equivalent_amplitude_m(t, a, sd, sup, t[-1], np.array([SUPPORT_S]))
    assert one[0] == pytest.approx(0.05) and one_sd[0] == pytest.approx(0.004, rel=0.05)


@pytest.mark.parametrize("window_s", [74.25, 148.5])
def test_a_linear_ramp_against_its_closed_form(window_s: float) -> None:
    """A(t) = g t: mean A^2 over (t - T, t] = g^2 (t^3 - (t - T)^3) / (3 T)."""
    g, t_end = 2e-4, 400.0
    t, a, sd, sup = _samples(lambda t: g * t, t_end)
    eq, _, _ = equivalent_amplitude_m(t, a, sd, sup, t_end, np.array([window_s]))
    exact = g * math.sqrt((t_end**3 - (t_end - window_s) ** 3) / (3 * window_s))
    # each sample stands for the STEP_S before it (a right Riemann sum): O(STEP_S / T)
    assert eq[0] == pytest.approx(exact, rel=0.02)
    assert eq[0] < g * t_end  # below the amplitude of now


def test_a_beating_envelope_weighs_its_mean_square_not_its_peak() -> None:
    """A = a0 + a1 sin(2 pi t / P) over whole periods: mean A^2 = a0^2 + a1^2 / 2."""
    a0, a1, period = 0.125, 0.075, 74.25 / 2
    t = np.arange(0.25, 2000.0, 0.25)  # fine samples: the sum is the integral
    a = a0 + a1 * np.sin(2 * np.pi * t / period)
    eq, _, _ = equivalent_amplitude_m(t, a, np.zeros(t.size), np.full(t.size, 0.25), t[-1],
                                      np.array([2 * period]))
    assert eq[0] == pytest.approx(math.sqrt(a0**2 + a1**2 / 2), rel=1e-3)
    assert eq[0] < 0.7 * (a0 + a1)  # the peak is 0.2 m


def test_time_no_sample_covers_weighs_as_the_data_seen_unless_the_deck_was_observed() -> None:
    """Before the data (a start), the crossing that ended now is taken over what there is, as
    the truth's oracle takes it (equivalent_envelope_m over the samples there are); while the
    deck was observed the component was not there to be followed, no larger than when found."""
    t = np.array([90.0, 95.0, 100.0])
    a = np.array([0.01, 0.02, 0.04])
    sd = np.zeros(3)
    sup = np.full(3, 15.0)
    # after a start (nothing observed before the samples): the 25 s the samples stand for
    eq, _, cover = equivalent_amplitude_m(t, a, sd, sup, 100.0, np.array([148.5]))
    expect = math.sqrt((15 * 0.01**2 + 5 * 0.02**2 + 5 * 0.04**2) / 25)
    assert eq[0] == pytest.approx(expect) and cover[0] == pytest.approx(25 / 148.5)
    # the oracle's own rule on the same envelope, held piecewise at 0.1 s steps from 75 s
    env = np.concatenate([np.full(150, 0.01), np.full(50, 0.02), np.full(50, 0.04)])
    assert eq[0] == pytest.approx(equivalent_envelope_m(env, 0.1, 148.5)[-1], rel=1e-3)
    # observed since 0 s: the first amplitude from 0 s on, the 48.5 s before 0 s as those seen
    eq, _, cover = equivalent_amplitude_m(t, a, sd, sup, 100.0, np.array([148.5]), 0.0)
    expect = math.sqrt((90 * 0.01**2 + 5 * 0.02**2 + 5 * 0.04**2) / 100)
    assert eq[0] == pytest.approx(expect) and cover[0] == pytest.approx(100 / 148.5)
    # one sample: the amplitude of now, whatever the window
    eq, _, _ = equivalent_amplitude_m(t[-1:], a[-1:], sd[-1:], sup[-1:], 100.0, np.array([148.5]))
    assert eq[0] == pytest.approx(0.04)


def test_the_sigma_is_honest_for_overlapping_fits() -> None:
    """Monte Carlo of amplitudes of now whose errors are shared over one support (a moving
    average of white complex noise over SUPPORT_S / STEP_S samples): the error of the
    equivalent amplitude over its 1-sigma has a standard deviation near 1."""
    rng = np.random.default_rng(4)
    m = int(SUPPORT_S / STEP_S)
    n, trials, truth, sigma = 60, 400, 0.03, 0.004
    t = np.arange(1, n + 1) * STEP_S
    z = []
    for _ in range(trials):
        white = (rng.standard_normal(n + m) + 1j * rng.standard_normal(n + m)) * sigma  # per quadrature
        err = np.convolve(white, np.ones(m) / math.sqrt(m), mode="valid")[1:n + 1]
        a = np.abs(truth + err)
        eq, eq_sd, _ = equivalent_amplitude_m(t, a, np.full(n, sigma), np.full(n, SUPPORT_S),
                                              t[-1], np.array([148.5]))
        z.append((eq[0] - truth) / eq_sd[0])
    z = np.array(z)
    assert 0.7 < z.std() < 1.3
    assert z.mean() > -0.5  # not debiased: the noise power raises it (safe side)


def _now(key: int, f: float, t: float, a: float) -> ComponentNow:
    return ComponentNow(key, f, 1e-4, 7, key > 0, TrackState.QUIET, t, a, 0.001, 0.0, 1e-4, 20.0)


def test_the_history_follows_a_component_through_a_new_key_by_frequency() -> None:
    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    for k in range(20):  # an untracked peak at 0.328 Hz, 0.01 m
        t = 5.0 * (k + 1)
        h.add([_now(-1, 0.328, t, 0.01)], {-1: 0.328})
    # the tracker follows it now (track 7); the untracked key -1 names another peak
    t = 105.0
    h.add([_now(7, 0.3285, t, 0.05), _now(-1, 0.557, t, 0.002)], {7: 0.3285, -1: 0.557})
    assert len(h.samples(7)) == 21  # the old samples came along
    assert len(h.samples(-1)) == 1
    eq, _, _ = h.equivalent(_now(7, 0.3285, 110.0, 0.05), np.array([74.25]))
    assert eq[0] < 0.03  # the 0.05 m now weighs 1/15 of the crossing


def test_a_live_component_keeps_its_history_while_another_appears_beside_it() -> None:
    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    for k in range(10):
        h.add([_now(3, 0.381, 5.0 * (k + 1), 0.02)], {3: 0.381})
    # track 3 is minor (not estimated at this update, still live); a new peak 0.005 Hz away
    h.add([_now(-1, 0.386, 55.0, 0.03)], {3: 0.381, -1: 0.386})
    assert len(h.samples(3)) == 10 and len(h.samples(-1)) == 1
    # an untracked key reused for another motion (0.1 Hz away) starts afresh; a track's id
    # names its motion for good, wherever its frequency wanders
    h.add([_now(-1, 0.48, 60.0, 0.01), _now(3, 0.395, 60.0, 0.02)], {-1: 0.48, 3: 0.395})
    assert len(h.samples(-1)) == 1 and len(h.samples(3)) == 11


def test_the_history_is_bounded_by_the_span() -> None:
    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    for k in range(1000):
        h.add([_now(1, 0.2, 5.0 * k, 0.02)], {1: 0.2})
    s = h.samples(1)
    assert s[-1][0] - s[1][0] < 148.5 and len(s) <= 31


@pytest.mark.parametrize("classified", [True, False])
def test_an_unknown_sigma_is_taken_as_large_as_the_amplitude(classified: bool) -> None:
    """A fit that could not give its sigma (NaN) must not make the comfort input NaN (a NaN
    mean square compares as 'limits met'): the amplitude counts with a sigma as large as itself
    (sustained: (1 + k) A squared; else the equivalent's fallback A with sigma A)."""
    from vivride_ros.advisory import AdvisoryConfig
    from vivride_ros.exposure import crossing_motion
    from vivride_ros.safety import ComponentStatus

    cfg = AdvisoryConfig(vehicles=("car",), speed_min_kmh=40, speed_max_kmh=80, speed_step_kmh=20,
                         uncertainty_sigma=2.0)
    a = 0.03
    now = ComponentNow(5, 0.328, 1e-4, 7, True, TrackState.QUIET, 100.0, a, math.nan, 0.0, 1e-4,
                       20.0)
    st = ComponentStatus(now, classified, 0.04 / 0.328, 0.1, 0.1, a, math.nan, math.nan, math.nan)
    m = crossing_motion(st, ExposureHistory(148.5, 0.012), cfg)
    ms, ms_sd = np.array(m.mean_square_m2), np.array(m.mean_square_std_m2)
    assert np.all(np.isfinite(ms)) and np.all(np.isfinite(ms_sd))
    if classified:
        assert ms == pytest.approx(np.full(3, (3 * a) ** 2))
    else:  # (a + sigma)^2 - a^2 with sigma = a
        assert ms == pytest.approx(np.full(3, a * a)) and ms_sd == pytest.approx(np.full(3, 3 * a * a))


def _status(t: float, growing_for_s: float, rate: float = 0.0):  # noqa: ANN202
    from vivride_ros.safety import ComponentStatus

    now = ComponentNow(4, 0.557, 1e-4, 7, True, TrackState.QUIET, t, 0.03, 0.001, rate, 1e-4, 20.0)
    return ComponentStatus(now, False, 0.04 / 0.557, 0.0365, 0.0365, 0.032, math.nan, math.nan,
                           math.nan, growing_for_s)


def test_an_established_growth_stays_sustained_for_one_crossing_after_it_stops() -> None:
    """A component marked for its growth stays sustained while the longest crossing window
    (148.5 s) still holds its growth, and is judged on its mean square after that (a buffeting
    envelope that rose and then wanders, no decay significant); a significant decay ends it at
    once."""
    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    for t in np.arange(5.0, 105.0, 5.0):
        h.add([_now(4, 0.557, float(t), 0.03)], {4: 0.557})
    h.note_growth([_status(100.0, 30.0, rate=2e-3)], after_s=30.0, growth_sigma=3.0)
    assert h.grown(4)
    h.note_growth([_status(240.0, 0.0)], after_s=30.0, growth_sigma=3.0)
    assert h.grown(4)  # 140 s after: a 148.5 s crossing still saw it grow
    h.note_growth([_status(250.0, 0.0)], after_s=30.0, growth_sigma=3.0)
    assert not h.grown(4)
    for t in np.arange(270.0, 305.0, 5.0):  # (followed again: an amplitude at every update)
        h.add([_now(4, 0.557, float(t), 0.03)], {4: 0.557})
    h.note_growth([_status(300.0, 30.0, rate=2e-3)], after_s=30.0, growth_sigma=3.0)
    assert h.grown(4)
    h.note_growth([_status(305.0, 0.0, rate=-1e-3)], after_s=30.0, growth_sigma=3.0)
    assert not h.grown(4)  # decay at 10 sigma


def test_a_growth_is_established_only_where_it_was_followed() -> None:
    """'Significant for 30 s' must rest on the amplitudes of that time: a component estimated
    at two updates 30 s apart (carried between them: near no limit) with a significant trend
    at the second is not established (bench_decision's 12 mm starts, seed 24: three unfounded
    SPEED_LIMITs); with an amplitude at every update over those 30 s, the same trend is."""
    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    for t in (40.0, 70.0):
        h.add([_now(4, 0.557, t, 0.03)], {4: 0.557})
    assert not h.established(_status(70.0, 30.0, rate=2e-3), after_s=30.0, growth_sigma=3.0)
    for t in np.arange(45.0, 70.0, 5.0):
        h.add([_now(9, 0.557, float(t), 0.03)], {9: 0.557})  # (another key: not its own)
    assert not h.established(_status(70.0, 30.0, rate=2e-3), after_s=30.0, growth_sigma=3.0)
    g = ExposureHistory(span_s=148.5, match_hz=0.012)
    for t in np.arange(40.0, 75.0, 5.0):
        g.add([_now(4, 0.557, float(t), 0.03)], {4: 0.557})
    assert g.established(_status(70.0, 30.0, rate=2e-3), after_s=30.0, growth_sigma=3.0)


def test_a_released_lock_in_does_not_weigh_on_the_crossings_after_its_release() -> None:
    """A lock-in classified as VIV (judged on its amplitude of now while it was) and then
    released: its equivalent afterwards is the motion since the release, not the lock-in's past.
    Closed form: 0.2 m until 100 s (classified), then 0.01 m; after the release every window's
    sqrt(mean A^2) of the samples since is 0.01 m (the first of them stands for the time before
    it). Before the release was kept apart, a 148.5 s window at 130 s weighed the 0.2 m past:
    sqrt((0.2^2 * 118.5 + 0.01^2 * 30) / 148.5) = 0.18 m, a speed limit on a quiet deck."""
    from vivride_ros.safety import ComponentStatus

    def status(t: float, classified: bool):  # noqa: ANN202
        now = ComponentNow(4, 0.328, 1e-4, 7, True, TrackState.QUIET, t, 0.0, 0.001, 0.0, 1e-4, 20.0)
        return ComponentStatus(now, classified, 0.04 / 0.328, 0.1, 0.1, 0.0, math.nan, math.nan,
                               math.nan, 0.0)

    h = ExposureHistory(span_s=148.5, match_hz=0.012)
    h.observed(5.0, STEP_S, True)
    for t in np.arange(5.0, 130.0 + 1e-9, 5.0):
        a = 0.2 if t <= 100.0 else 0.01
        h.observed(float(t), STEP_S, True)
        h.add([_now(4, 0.328, float(t), a)], {4: 0.328})
        h.note_growth([status(float(t), t <= 100.0)], after_s=30.0, growth_sigma=3.0)
    eq, _, _ = h.equivalent(_now(4, 0.328, 135.0, 0.01), np.array([74.25, 148.5]))
    assert eq == pytest.approx(np.full(2, 0.01), rel=0.02)
    # a component never sustained keeps its whole history: the same envelope unclassified
    h2 = ExposureHistory(span_s=148.5, match_hz=0.012)
    for t in np.arange(5.0, 130.0 + 1e-9, 5.0):
        h2.observed(float(t), STEP_S, True)
        h2.add([_now(4, 0.328, float(t), 0.2 if t <= 100.0 else 0.01)], {4: 0.328})
        h2.note_growth([status(float(t), False)], after_s=30.0, growth_sigma=3.0)
    eq2, _, _ = h2.equivalent(_now(4, 0.328, 135.0, 0.01), np.array([148.5]))
    assert eq2[0] > 0.15


def test_a_growth_within_what_buffeting_does_by_chance_is_not_sustained() -> None:
    """The bench's unfounded speed limits at 10 mm r.m.s. per mode: 'growing 0.4 mm/s for 30 s'
    (significant by its own fit, 1-sigma 0.1 mm/s) on a 0.557 Hz envelope of r.m.s. 14 mm
    before the rise: within 3 sigma of what such an envelope does by chance (0.19 mm/s over
    the 50 s rate window: tests/test_buffeting.py), so judged over the crossing. The same rate
    on a deck observed quiet before the rise (nothing at 0.557 Hz: level 0), or 2 mm/s
    on the buffeting, is established."""
    h = ExposureHistory(span_s=148.5, match_hz=0.012, damping_ratio=0.005, rate_window_s=50.0)
    for t in np.arange(5.0, 300.0, 5.0):
        h.observed(float(t), STEP_S, True)
        h.add([_now(4, 0.557, float(t), 0.0141)], {4: 0.557})
    slow = _status(300.0, 30.0, rate=4e-4)
    assert not h.established(slow, after_s=30.0, growth_sigma=3.0)
    h.note_growth([slow], after_s=30.0, growth_sigma=3.0)
    assert not h.grown(4)
    assert h.established(_status(300.0, 30.0, rate=2e-3), after_s=30.0, growth_sigma=3.0)
    # the same mode's envelope under another key (lost and found again): the same level
    h.add([_now(9, 0.556, 305.0, 0.03)], {9: 0.556})
    assert h.level_before_m(0.556, 280.0) == pytest.approx(0.0141)
    quiet = ExposureHistory(span_s=148.5, match_hz=0.012, damping_ratio=0.005, rate_window_s=50.0)
    for t in np.arange(100.0, 300.0, 5.0):
        quiet.observed(float(t), STEP_S, True)
        if t >= 230.0:
            quiet.add([_now(4, 0.557, float(t), 0.03)], {4: 0.557})
    # the rate window before the growth began (220 s) saw nothing at 0.557 Hz: level 0
    assert quiet.established(slow, after_s=30.0, growth_sigma=3.0)
    assert not quiet.established(_status(300.0, 29.0, rate=4e-4), after_s=30.0, growth_sigma=3.0)


def test_before_the_full_window_comfort_waits_for_modes_the_support_cannot_resolve() -> None:
    """A start (the deck not yet observed by a full window): a 15 s fit at 0.549 Hz beside the
    configured 0.496 Hz (0.8 cycles over the support, under RESOLVE_CYCLES; its own mode 0.557
    Hz) reads their sum (bench_decision's 10 mm stream, seed 12: 39.0 mm for true 17.3 and
    22.8 mm): comfort waits (mean square 0, the reason names the mode), closure does not (the
    amplitude of now is unchanged), and the sample is not the component's envelope (no
    history). A mode 2 cycles away, a neighbour regressor near the mode, or an observed deck:
    judged as before. A joint fit of a mode that close (nearly collinear tones, a 1-sigma
    several times a lone tone's) waits too."""
    from vivride_ros.advisory import AdvisoryConfig
    from vivride_ros.estimation.nowcast import RESOLVE_CYCLES, unresolved_modes_hz
    from vivride_ros.exposure import crossing_motion
    from vivride_ros.safety import ComponentStatus

    modes = [0.381, 0.496, 0.557]
    assert unresolved_modes_hz(0.549, 2, modes, 15.0, []) == (0.496,)
    assert unresolved_modes_hz(0.549, 2, modes, RESOLVE_CYCLES / 0.053 + 0.1, []) == ()
    assert unresolved_modes_hz(0.549, 2, modes, 15.0, [0.500]) == ()  # fitted as a neighbour
    assert unresolved_modes_hz(0.549, -1, modes, 15.0, []) == (0.496, 0.557)  # (no own mode)
    cfg = AdvisoryConfig(vehicles=("car",), speed_min_kmh=40, speed_max_kmh=80, speed_step_kmh=20,
                         uncertainty_sigma=2.0)
    now = ComponentNow(-1, 0.549, 1e-3, 10, False, TrackState.QUIET, 21.9, 0.039, 0.0008, 0.0,
                       1e-4, 15.0, unresolved_modes_hz=(0.496,))
    st = ComponentStatus(now, False, 0.04 / 0.549, 0.0365, 0.0365, 0.0406, math.nan, math.nan,
                         math.nan)
    h = ExposureHistory(148.5, 0.012)
    h.add([now], {-1: 0.549})
    m = crossing_motion(st, h, cfg)
    assert h.samples(-1) == []
    assert m.mean_square_m2 == (0.0,) * 3 and m.viv.amplitude_m == 0.039
    assert "0.496 Hz not resolved over 15 s" in m.viv.note
    h.observed(21.9, 5.0, True)  # the full window: judged on its equivalent again
    assert crossing_motion(st, h, cfg).mean_square_m2 == pytest.approx((0.039**2,) * 3)
    resolved = replace(st, now=replace(now, unresolved_modes_hz=()))
    assert crossing_motion(resolved, ExposureHistory(148.5, 0.012), cfg).mean_square_m2 == \
        pytest.approx((0.039**2,) * 3)
    # fitted jointly with 0.496 Hz over 15 s (0.8 cycles): waits; over 30 s (1.6 cycles): not
    for support, waits in ((15.0, True), (30.0, False)):
        joint = replace(st, now=replace(now, unresolved_modes_hz=(), joint_hz=(0.496,),
                                        support_s=support))
        m = crossing_motion(joint, ExposureHistory(148.5, 0.012), cfg)
        assert (m.mean_square_m2 == (0.0,) * 3) == waits
