"""Deterministic expected comfort vs simulation, closed forms and the paper's trends."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from vivride_ros.comfort import weighting_response
from vivride_ros.comfort.bridge import load_bridge, sinusoidal_mode, tabulated_mode
from vivride_ros.comfort.conventions import PAPER, axis_mean_squares_from_timeseries, combine
from vivride_ros.comfort.deterministic import (
    expected_comfort,
    road_mean_squares,
    viv_unit_mean_squares,
)
from vivride_ros.comfort.excitation import road_input, viv_input
from vivride_ros.comfort.solvers import fft_response
from vivride_ros.comfort.vehicles import OUTPUT_AXES, acceleration_transfer, get_vehicle

DT = 0.005
FS = 1 / DT


def _bridge(length_m):
    return dataclasses.replace(load_bridge(), length_m=length_m)


def _sim(v, b, inp):
    return axis_mean_squares_from_timeseries(fft_response(v, inp), FS, inp.window, PAPER)


@pytest.mark.parametrize("name", ["sedan", "bus"])
def test_viv_part_equals_phase_average_of_simulations(name):
    """Mean over theta = 0 and pi/2 of sin-input simulations = |c|^2/2 exactly (any shape)."""
    v = get_vehicle(name)
    b = _bridge(600.0)
    mode = sinusoidal_mode("M", 0.4, 2, b.length_m)
    det = viv_unit_mean_squares(v, b, 50, mode, 0.4, PAPER)
    sims = [_sim(v, b, viv_input(v, b, mode, 50, 0.4, 1.0, DT, phase_rad=th)) for th in (0, np.pi / 2)]
    # pitch axes: the deterministic path keeps content below 8 Hz only, so the (small) wheel-hop
    # content the span-entry kink of psi excites is missing there
    for ax, tol in (("seat_z", 0.01), ("backrest_z", 0.01), ("seat_x", 0.03), ("seat_ry", 0.03)):
        s = 0.5 * (sims[0].ms_weighted[ax] + sims[1].ms_weighted[ax])
        assert det.ms_weighted[ax] == pytest.approx(s, rel=tol), ax
    for ax in PAPER.msi_axes:
        s = 0.5 * (sims[0].msdv2[ax] + sims[1].msdv2[ax])
        assert det.msdv2[ax] == pytest.approx(s, rel=0.01, abs=1e-9), ax


@pytest.mark.parametrize("name", ["sedan", "bus"])
@pytest.mark.parametrize("speed", [40, 80])
def test_viv_part_equals_phase_averaged_fast_simulation_for_small_outputs_of_slow_modes(name, speed):
    """The shipped bridge's slowest mode (0.082 Hz): its seat_z, floor_z and backrest_x are tiny
    (Wk/Wd attenuate 0.08 Hz ~25x) and carried by the span entry/exit transients, so an
    artefact at the end of the exposure shows there first. The deterministic part must equal the
    mean over four VIV phases of the fast path's simulation of the crossing -- the rear axle is
    still on the span when the exposure ends, and its input must not be cut there (the cut
    overstated sedan seat_z by +47 % and bus seat_z by +160 % at 40 km/h)."""
    from vivride_ros.comfort.solvers import fast_axis_mean_squares

    v = get_vehicle(name)
    b = load_bridge()
    mode = b.modes[0]
    f = mode.frequency_hz
    assert f == pytest.approx(0.082)
    det = viv_unit_mean_squares(v, b, speed, mode, f, PAPER)
    sims = [fast_axis_mean_squares(v, viv_input(v, b, mode, speed, f, 1.0, DT, phase_rad=th), PAPER)
            for th in np.arange(4) * np.pi / 2]
    for ax in PAPER.ovtv_axes:  # roll axes: both wheels of an axle see the same deck, exactly 0
        s = np.mean([x.ms_weighted[ax] for x in sims])
        assert det.ms_weighted[ax] == pytest.approx(s, rel=0.03, abs=1e-20), ax
    for ax in PAPER.msi_axes:
        s = np.mean([x.msdv2[ax] for x in sims])
        assert det.msdv2[ax] == pytest.approx(s, rel=0.01, abs=1e-20), ax


def test_viv_on_uniform_deck_matches_stationary_closed_form():
    """Slowly varying psi (1 km ramps, then flat on a 20 km deck): quasi-steady sinusoid,
    E[a_w^2] = mean(psi^2) A^2 |W(f) sum_i H_i(f)|^2 / 2 with mean(psi^2) = (2000/3 + 18000)/20000."""
    v = get_vehicle("van")
    b = _bridge(20000.0)
    mode = tabulated_mode("flat", 0.3, [0.0, 1000.0, 19000.0, 20000.0], [0.0, 1.0, 1.0, 0.0], b.length_m)
    det = viv_unit_mean_squares(v, b, 60, mode, 0.3, PAPER)
    f = np.array([0.3])
    z = OUTPUT_AXES.index("seat_z")
    H = acceleration_transfer(v, f)[0, z].sum()
    closed = (2000 / 3 + 18000) / 20000 * 0.5 * abs(weighting_response("Wk", f)[0] * H) ** 2
    assert det.ms_weighted["seat_z"] == pytest.approx(closed, rel=0.01)


@pytest.mark.parametrize("name", ["sedan", "truck"])
def test_road_part_equals_mean_of_simulated_realisations(name):
    v = get_vehicle(name)
    b = _bridge(800.0)
    det = road_mean_squares(v, b, 60, "B", PAPER)
    sims = [_sim(v, b, road_input(v, b, 60, "B", DT, seed=s)) for s in range(12)]
    for ax in ("seat_z", "seat_rx", "seat_ry", "backrest_z"):
        vals = np.array([s.ms_weighted[ax] for s in sims])
        sem = vals.std(ddof=1) / np.sqrt(vals.size)
        assert abs(vals.mean() - det.ms_weighted[ax]) < max(3 * sem, 0.02 * det.ms_weighted[ax]), ax


def test_cross_term_road_viv_negligible_in_one_realisation():
    v = get_vehicle("sedan")
    b = load_bridge()
    mode = b.modes[7]
    r = road_input(v, b, 60, "A", DT, seed=9)
    w = viv_input(v, b, mode, 60, mode.frequency_hz, 0.1, DT)
    both, road, viv = _sim(v, b, r + w), _sim(v, b, r), _sim(v, b, w)
    o_both, m_both, _ = combine(both, PAPER)
    o_road, m_road, _ = combine(road, PAPER)
    o_viv, m_viv, _ = combine(viv, PAPER)
    assert abs(o_both**2 - o_road**2 - o_viv**2) < 0.01 * o_both**2
    assert abs(m_both**2 - m_road**2 - m_viv**2) < 0.03 * m_both**2  # expectation is 0
    for ax in PAPER.ovtv_axes:  # per axis too (loosest on the small rotational parts)
        total = both.ms_weighted[ax]
        assert abs(total - road.ms_weighted[ax] - viv.ms_weighted[ax]) < 0.1 * total, ax


# ----------------------------------------------------------------------------- paper trends
@pytest.fixture(scope="module")
def bridge():
    return load_bridge()


def _ec(name, speed, road, f, amp, bridge):
    return expected_comfort(get_vehicle(name), bridge, speed, road,
                            bridge.nearest_mode(f) if amp > 0 else None, f, amp, PAPER)


@pytest.mark.parametrize("name", ["sedan", "truck", "van", "bus"])
def test_ovtv_rises_with_speed_and_road_class(bridge, name):
    o_speed = [_ec(name, s, "B", 0.3, 0.0, bridge).ovtv for s in (40, 60, 80)]
    if name == "van":
        # wheelbase filtering: 5.6 m wheelbase puts the heave input peak f = v / L on the
        # van's 1.5 Hz heave mode near 30 km/h, so its OVTV dips between 40 and 60 km/h
        assert o_speed[0] < o_speed[2] and o_speed[1] < o_speed[2]
    else:
        assert o_speed[0] < o_speed[1] < o_speed[2]
    o_class = [_ec(name, 60, c, 0.3, 0.0, bridge).ovtv for c in "ABC"]
    assert o_class[0] < o_class[1] < o_class[2]
    # road part scales with sqrt(Gd(n0)): x2 per class (ISO 8608 classes are x4 in Gd)
    assert o_class[1] / o_class[0] == pytest.approx(2.0, rel=1e-9)


@pytest.mark.parametrize("f", [0.082, 0.121, 0.197])
def test_ovtv_barely_changes_with_viv_below_025_hz(bridge, f):
    for name in ("sedan", "bus"):
        no = _ec(name, 60, "A", f, 0.0, bridge).ovtv
        yes = _ec(name, 60, "A", f, 0.1, bridge).ovtv
        assert yes / no < 1.05


def test_msi_falls_as_speed_rises(bridge):
    m = [_ec("sedan", s, "A", 0.328, 0.1, bridge).msi_percent for s in (40, 60, 80)]
    assert m[0] > m[1] > m[2]


def test_msi_proportional_to_amplitude_where_viv_dominates(bridge):
    m1 = _ec("van", 40, "A", 0.276, 0.2, bridge).msi_percent
    m2 = _ec("van", 40, "A", 0.276, 0.4, bridge).msi_percent
    assert m2 / m1 == pytest.approx(2.0, rel=0.01)


def test_msi_largest_for_viv_between_015_and_05_hz(bridge):
    """Over the range of deck VIV frequencies (0.05-0.6 Hz) MSI per unit amplitude peaks above
    0.15 Hz; the slow modes are far milder. (Above ~0.8 Hz the light truck's weakly damped body
    bounce at 1.16 Hz takes over -- outside any VIV range of this bridge.)"""
    freqs = np.array([0.05, 0.082, 0.121, 0.15, 0.25, 0.381, 0.5, 0.557])
    for name in ("sedan", "truck", "van", "bus"):
        m = np.array([_ec(name, 40, None, f, 0.1, bridge).msi_percent for f in freqs])
        assert 0.15 <= freqs[int(np.argmax(m))] <= 0.6, name
        assert m[1] < 0.1 * m.max() and m[2] < 0.25 * m.max(), name


def test_expected_comfort_parts_combine_in_mean_square(bridge):
    e = _ec("truck", 60, "B", 0.381, 0.15, bridge)
    assert e.ovtv == pytest.approx(np.hypot(e.ovtv_road, e.ovtv_viv), rel=1e-12)
    assert e.msdv == pytest.approx(np.hypot(e.msdv_road, e.msdv_viv), rel=1e-12)
    assert e.msi_percent == pytest.approx(e.msdv / 3, rel=1e-12)
    assert e.exposure_s == pytest.approx(1650 / (60 / 3.6))


# ------------------------------------------------------------ oracles for the fast internals
@pytest.mark.parametrize("kin", ["paper", "seat_point"])
def test_road_part_equals_direct_transfer_evaluation(kin):
    """road_mean_squares (distinct outputs, modal, cached transfers) = the module docstring's
    integral with the direct-solve transfer H (acceleration_transfer) on every axis."""
    from vivride_ros.comfort.conventions import Conventions
    from vivride_ros.comfort.deterministic import N_ROAD_FREQ, ROAD_F_MIN_HZ, clear_caches
    from vivride_ros.comfort.iso2631 import axis_weighting, weighting_gain
    from vivride_ros.comfort.road import N_MAX_CYC_PER_M, road_psd_temporal, track_coherence_sq

    conv = Conventions(kinematics=kin)
    b = _bridge(1000.0)
    clear_caches()
    for name, speed, cls in (("truck", 45, "B"), ("bus", 75, "A")):
        v = get_vehicle(name)
        vs = speed / 3.6
        f = np.geomspace(ROAD_F_MIN_HZ, N_MAX_CYC_PER_M * vs, N_ROAD_FREQ)
        G = road_psd_temporal(f, cls, vs)
        g = np.sqrt(track_coherence_sq(f, vs))
        e = np.exp(-2j * np.pi * f * v.wheelbase_m / vs)
        T = np.zeros((f.size, 4, 2), dtype=complex)
        T[:, 0, 0], T[:, 1, 0], T[:, 1, 1] = 1.0, g, np.sqrt(1 - g**2)
        T[:, 2, 0], T[:, 3, 0], T[:, 3, 1] = e, g * e, np.sqrt(1 - g**2) * e
        power = np.sum(np.abs(acceleration_transfer(v, f, kin) @ T) ** 2, axis=2) * G[:, None]
        for _ in range(2):  # cold, then from the per-speed cache
            got = road_mean_squares(v, b, speed, cls, conv)
            for ax in conv.ovtv_axes:
                ref = np.trapezoid(weighting_gain(axis_weighting(ax), f) ** 2 * power[:, OUTPUT_AXES.index(ax)], f)
                assert got.ms_weighted[ax] == pytest.approx(ref, rel=1e-9, abs=1e-30), ax
            for ax in conv.msi_axes:
                ref = np.trapezoid(weighting_gain("Wf", f) ** 2 * power[:, OUTPUT_AXES.index(ax)], f)
                assert got.msdv2[ax] == pytest.approx(ref * got.exposure_s, rel=1e-9, abs=1e-30), ax


def test_viv_evaluator_equals_four_wheel_direct_evaluation():
    """The two-axle, distinct-output VIV evaluation (rear input as the front one delayed in the
    frequency domain) = the plain one: four wheel inputs, each sampled over the whole time its
    wheel is on the span (the rear ones past the end of the exposure), direct transfer H per
    axis, the weighting's analog response (same grid and oversampling), measured over the
    exposure. The speeds make the rear delay a whole number of the 4x oversampled steps
    (wheelbase / v = 12 and 24 steps of 1/64 s), so sampling the rear inputs on their own and
    delaying the front one are the same; at other delays the two differ by how the span-end
    kinks alias (<= 0.2 % on the sedan's pitch axes)."""
    from scipy import fft as sfft

    from vivride_ros.comfort.deterministic import VIV_OVERSAMPLE, VivEvaluator, viv_evaluator
    from vivride_ros.comfort.iso2631 import axis_weighting

    b = _bridge(700.0)
    fs = 16.0
    for name, steps, mode, f0 in (("sedan", 12, sinusoidal_mode("M", 0.3, 3, 700.0), 0.3),
                                  ("bus", 24, tabulated_mode("T", 0.5, [0, 200, 600, 700], [0, 1, -0.3, 0], 700.0), 0.5)):
        v = get_vehicle(name)
        speed = 3.6 * v.wheelbase_m * fs * VIV_OVERSAMPLE / steps  # 59.52 and 49.92 km/h
        ev = VivEvaluator(v, b, speed, PAPER, fs)
        got = ev.unit_mean_squares(mode, f0)
        vs = speed / 3.6
        n = int(np.ceil(b.crossing_time_s(speed) * fs))
        n_on = int(np.ceil((b.length_m + v.wheelbase_m) / vs * fs))  # until the rear axle is off
        nfft = ev.nfft
        assert nfft >= n_on + 14 / 0.36 * fs  # room for the decay after the rear axle leaves
        q = VIV_OVERSAMPLE
        t = np.arange(n_on * q) / (fs * q)
        x = vs * t[None, :] - np.array([0, 0, v.wheelbase_m, v.wheelbase_m])[:, None]
        C = sfft.fft(mode.psi(x) * np.exp(2j * np.pi * f0 * t), n=nfft * q, axis=1)
        X = np.concatenate([C[:, : nfft // 2], C[:, -(nfft - nfft // 2):]], axis=1) / q  # (4, F)
        f = np.fft.fftfreq(nfft, 1 / fs)
        H = acceleration_transfer(v, f)  # (F, 12, 4), exact for negative f too
        for ax in PAPER.ovtv_axes:
            y = sfft.ifft(weighting_response(axis_weighting(ax), f) * np.einsum("fi,if->f", H[:, OUTPUT_AXES.index(ax)], X))[:n]
            assert got.ms_weighted[ax] == pytest.approx(0.5 * np.mean(np.abs(y) ** 2), rel=1e-6, abs=1e-25), ax
        for ax in PAPER.msi_axes:
            y = sfft.ifft(weighting_response("Wf", f) * np.einsum("fi,if->f", H[:, OUTPUT_AXES.index(ax)], X))[:n]
            assert got.msdv2[ax] == pytest.approx(0.5 * np.mean(np.abs(y) ** 2) * got.exposure_s, rel=1e-6, abs=1e-25), ax
        assert viv_evaluator(v, b, speed, PAPER, fs) is viv_evaluator(v, b, speed, PAPER, fs)


def test_sinusoidal_deck_spectrum_closed_form_equals_fft_of_oversampled_record():
    """The closed-form band spectrum of a sinusoidal mode's input (geometric sums) = the FFT of
    the 4x oversampled record, also where e^{i (w - kappa) t} hits a bin exactly (w = kappa)."""
    from scipy import fft as sfft

    from vivride_ros.comfort.deterministic import VIV_OVERSAMPLE, VivEvaluator

    b = load_bridge()
    v = get_vehicle("sedan")
    q = VIV_OVERSAMPLE
    for speed in (40.0, 60.0, 80.0):
        ev = VivEvaluator(v, b, speed, PAPER, 16.0)
        for mode in (b.modes[0], b.modes[3], sinusoidal_mode("short", 0.3, 3, 900.0)):
            kappa = mode.half_waves * np.pi * ev.v / mode.length_m
            for w in (2 * np.pi * mode.frequency_hz, kappa):
                dt = 1 / (16.0 * q)
                t = np.arange(ev.n * q) * dt
                C = sfft.fft(mode.psi(ev.v * t) * np.exp(1j * w * t), n=ev.nfft * q)
                half = ev.nfft // 2
                ref = np.concatenate([C[:half], C[-(ev.nfft - half):]]) / q
                got = ev._front_spectrum(mode, w)
                assert np.all(np.isfinite(got))
                assert np.max(np.abs(got - ref)) < 1e-10 * np.max(np.abs(ref)), (speed, mode.name, w)
