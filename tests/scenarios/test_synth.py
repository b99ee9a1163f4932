"""The scenario generator's parts, checked against computations made outside it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import cumulative_trapezoid
from scipy.optimize import least_squares

from vivride_ros.scenarios.synth import (
    IMU,
    STANDARD_GRAVITY_MS2,
    BuffetingSpec,
    DeadSensor,
    Dropout,
    LevelRule,
    PiecewiseCurve,
    Saturation,
    SinusoidalMode,
    Spikes,
    TrafficSpec,
    VivComponent,
    expected_levels,
    synthesize,
    viv_acceleration_ms2,
    viv_displacement_m,
    viv_phase_rad,
)

SPAN_M = 1650.0
IDS = ["a", "b", "c"]
X_M = np.array([330.0, 700.0, 1155.0])


def fit_sinusoid(t_s: np.ndarray, y: np.ndarray, f0_hz: float) -> tuple[float, float]:
    """Least-squares fit of ``a cos(2 pi f t) + b sin(2 pi f t) + c`` with ``f`` free: (amplitude, f)."""

    def resid(p: np.ndarray) -> np.ndarray:
        a, b, c, f = p
        w = 2 * np.pi * f * t_s
        return a * np.cos(w) + b * np.sin(w) + c - y

    sol = least_squares(resid, [0.0, np.std(y) * np.sqrt(2), 0.0, f0_hz], x_scale="jac")
    a, b, _, f = sol.x
    return float(np.hypot(a, b)), float(f)


def quiet(**kw):
    """Only what the test switches on: no buffeting, traffic or noise by default."""
    args = dict(name="t", duration_s=120.0, sensor_ids=IDS, x_m=X_M, span_m=SPAN_M,
                buffeting=None, traffic=None, noise_rms_ms2=0.0, seed=7)
    args.update(kw)
    return synthesize(**args)


# ---------------------------------------------------------------- VIV kinematics


@pytest.mark.parametrize("envelope", ["smoothstep", "linear"])
def test_viv_acceleration_is_second_derivative_of_displacement(envelope):
    comp = VivComponent(
        SinusoidalMode(0.328, 8, SPAN_M),
        [(10.0, 0.0), (50.0, 0.3), (80.0, 0.3), (110.0, 0.05)],
        [(0.0, 0.30), (60.0, 0.30), (64.0, 0.36)],
        phase_rad=0.4,
        envelope=envelope,
    )
    h = 1e-3
    t = np.linspace(0.0, 130.0, 4001)
    if envelope == "linear":  # the exact u'' has Dirac terms at the kinks: stay away from them
        kinks = np.array([10.0, 50.0, 60.0, 64.0, 80.0, 110.0])
        t = t[np.min(np.abs(t[:, None] - kinks[None, :]), axis=1) > 2 * h]
    numeric = (viv_displacement_m(comp, t + h) - 2 * viv_displacement_m(comp, t)
               + viv_displacement_m(comp, t - h)) / h**2
    exact = viv_acceleration_ms2(comp, t)
    assert np.max(np.abs(exact - numeric)) < 1e-5 * np.max(np.abs(exact))


def test_phase_is_continuous_through_a_frequency_change():
    comp = VivComponent(SinusoidalMode(0.3, 8, SPAN_M), [(0.0, 0.1)],
                        [(0.0, 0.276), (100.0, 0.276), (101.0, 0.381)], phase_rad=1.0)
    t = np.linspace(0.0, 200.0, 200001)
    f = np.interp(t, [0, 100, 101, 200], [0.276, 0.276, 0.381, 0.381])  # linear-ramp oracle...
    # ... differs from the default smoothstep ramp only inside [100, 101] s, by a known amount:
    # int_100^101 (smoothstep - linear) = 0, so the phases agree everywhere outside the ramp.
    phi_oracle = 1.0 + 2 * np.pi * cumulative_trapezoid(f, t, initial=0.0)
    phi = viv_phase_rad(comp, t)
    outside = (t < 100.0) | (t > 101.0)
    assert np.max(np.abs(phi[outside] - phi_oracle[outside])) < 1e-6
    assert np.max(np.abs(np.diff(phi))) < 2 * np.pi * 0.381 * (t[1] - t[0]) * 1.001


def test_hold_amplitude_recovered_by_double_integration_and_sinusoid_fit():
    f_hz, a_m, x_sensor = 0.328, 0.3, X_M[0]
    r = synthesize(
        name="t", duration_s=300.0, sensor_ids=IDS, x_m=X_M, span_m=SPAN_M, seed=3,
        viv=[VivComponent(SinusoidalMode(f_hz, 8, SPAN_M), [(20.0, 0.0), (60.0, a_m)])],
    )
    sel = (r.t_s >= 100.0) & (r.t_s < 290.0)
    t, acc = r.t_s[sel], r.accel_ms2[sel, 0]
    vel = cumulative_trapezoid(acc, t, initial=0.0)
    vel -= np.polyval(np.polyfit(t, vel, 1), t)
    disp = cumulative_trapezoid(vel, t, initial=0.0)
    disp -= np.polyval(np.polyfit(t, disp, 2), t)
    amp, f_fit = fit_sinusoid(t, disp, 0.33)
    psi = abs(np.sin(8 * np.pi * x_sensor / SPAN_M))
    assert f_fit == pytest.approx(f_hz, abs=2e-4)
    assert amp == pytest.approx(a_m * psi, rel=0.01)
    # the same amplitude from the acceleration directly: A psi (2 pi f)^2
    amp_acc, _ = fit_sinusoid(t, acc, 0.33)
    assert amp_acc / (2 * np.pi * f_hz) ** 2 == pytest.approx(a_m * psi, rel=0.01)


def test_truth_timeline_follows_the_envelope_fitted_in_windows():
    r = quiet(duration_s=200.0, noise_rms_ms2=1e-3,
              viv=[VivComponent(SinusoidalMode(0.381, 9, SPAN_M), [(20.0, 0.0), (120.0, 0.2)])])
    psi = abs(np.sin(9 * np.pi * X_M[2] / SPAN_M))
    tl = {e["t_s"]: e for e in r.truth["viv"]["timeline"]}
    for t_mid in (60.0, 100.0, 160.0):
        sel = np.abs(r.t_s - t_mid) <= 5.0
        amp, _ = fit_sinusoid(r.t_s[sel], r.accel_ms2[sel, 2], 0.38)
        disp_amp = amp / (2 * np.pi * 0.381) ** 2 / psi
        assert disp_amp == pytest.approx(tl[t_mid]["amplitude_m"], rel=0.03, abs=2e-3)
        assert tl[t_mid]["frequency_hz"] == pytest.approx(0.381)
    assert tl[0.0] == {"t_s": 0.0, "frequency_hz": None, "amplitude_m": 0.0}


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(0.1, 50.0), min_size=1, max_size=6),
    st.lists(st.floats(0.0, 2.0), min_size=6, max_size=6),
    st.sampled_from(["smoothstep", "linear"]),
)
def test_curve_integral_matches_trapezoid(gaps, values, kind):
    times = np.cumsum(gaps) - 5.0
    curve = PiecewiseCurve.from_breakpoints(list(zip(times, values[: times.size])), kind)
    t = np.linspace(0.0, times[-1] + 10.0, 20001)
    oracle = cumulative_trapezoid(curve.value(t), t, initial=0.0)
    assert np.allclose(curve.integral(t), oracle, atol=1e-4 * (1 + t[-1]))


# ---------------------------------------------------------------- buffeting, traffic, noise


def test_buffeting_is_a_lightly_damped_peak_with_the_given_rms():
    zeta, f_n = 0.01, 0.328
    modes = [SinusoidalMode(0.178, 4, SPAN_M), SinusoidalMode(f_n, 8, SPAN_M)]
    r = quiet(duration_s=7200.0, fs_hz=5.0, modes=modes,
              buffeting=BuffetingSpec(rms_ms2=0.02, damping_ratio=zeta, mode_weights=[0.0, 1.0]))
    y = r.accel_ms2[:, 0]
    psi = abs(np.sin(8 * np.pi * X_M[0] / SPAN_M))
    assert np.std(y) == pytest.approx(0.02 * psi, rel=1e-6)
    p = np.abs(np.fft.rfft(y)) ** 2
    f = np.fft.rfftfreq(y.size, 1 / 5.0)
    assert abs(f[np.argmax(p)] - f_n) < 3 * zeta * f_n
    # a resonance's power within +-10 half-power half-widths: (2/pi) arctan(10) = 0.937
    frac = p[np.abs(f - f_n) < 10 * zeta * f_n].sum() / p.sum()
    assert 0.90 < frac < 0.97


def test_traffic_energy_is_in_the_1_to_5_hz_band():
    r = quiet(duration_s=600.0, traffic=TrafficSpec(broadband_rms_ms2=0.01, trucks_per_min=2.0))
    for j in range(len(IDS)):
        y = r.accel_ms2[:, j]
        p = np.abs(np.fft.rfft(y - y.mean())) ** 2
        f = np.fft.rfftfreq(y.size, 1 / r.fs_hz)
        assert p[(f >= 1.0) & (f <= 5.0)].sum() / p.sum() > 0.98
    noise_only = quiet(duration_s=600.0, traffic=TrafficSpec(broadband_rms_ms2=0.01, trucks_per_min=0.0))
    assert np.std(noise_only.accel_ms2, axis=0) == pytest.approx([0.01] * 3, rel=1e-6)


def test_heavy_vehicle_bursts_travel_along_the_deck_at_road_speed():
    speed_kmh = 72.0
    r = quiet(duration_s=600.0, fs_hz=100.0,
              traffic=TrafficSpec(broadband_rms_ms2=0.0, trucks_per_min=0.3, truck_speed_kmh=speed_kmh))
    trucks = [tr for tr in r.truth["traffic"]["trucks"]
              if min(tr["t_pass_s"]) > 1.0 and max(tr["t_pass_s"]) < 590.0]
    assert trucks
    all_pass = np.array([tp for tr in r.truth["traffic"]["trucks"] for tp in tr["t_pass_s"]])
    checked = 0
    for tr in trucks:
        onsets = []
        for j, tp in enumerate(tr["t_pass_s"]):
            if np.sum(np.abs(all_pass - tp) < 12.0) > 1:  # another burst nearby: skip this truck
                break
            win = (r.t_s > tp - 3.0) & (r.t_s < tp + 3.0)
            env = np.abs(r.accel_ms2[win, j])
            onsets.append(r.t_s[win][np.argmax(env > 0.02 * env.max())])
        else:
            expected = (X_M - X_M[0]) / (speed_kmh / 3.6)
            if tr["direction"] == "decreasing_x":
                expected = -expected
            assert np.allclose(np.array(onsets) - onsets[0], expected, atol=0.1)
            assert np.max(np.abs(r.accel_ms2[(r.t_s > tr["t_pass_s"][0] - 3) & (r.t_s < tr["t_pass_s"][0]), 0])) == 0
            checked += 1
    assert checked >= 1


def test_noise_offsets_and_gravity():
    r = quiet(duration_s=200.0, noise_rms_ms2=0.01, offsets_ms2=[0.0, 0.1, -0.2], include_gravity=True,
              message_type=IMU)
    assert np.mean(r.accel_ms2, axis=0) == pytest.approx(
        STANDARD_GRAVITY_MS2 + np.array([0.0, 0.1, -0.2]), abs=5e-4)
    assert np.std(r.accel_ms2, axis=0) == pytest.approx([0.01] * 3, rel=0.03)
    assert r.gravity_included and r.message_type == IMU and r.truth["gravity_included"] is True


# ---------------------------------------------------------------- faults, timestamps, seeds


def test_faults_dropout_dead_spikes_saturation():
    r = quiet(
        duration_s=100.0, noise_rms_ms2=0.01,
        viv=[VivComponent(SinusoidalMode(0.5, 1, SPAN_M), [(0.0, 0.1)])],
        faults=[Dropout("a", 20.0, 30.0), DeadSensor("b"), Spikes("c", 4, 50.0),
                Saturation("a", 0.5)],
    )
    a, b, c = r.accel_ms2.T
    gap = (r.t_s >= 20.0) & (r.t_s < 30.0)
    assert np.all(np.isnan(a[gap])) and not np.any(np.isnan(a[~gap]))
    assert np.all(np.isnan(b))
    assert not np.any(np.isnan(c))
    assert np.nanmax(np.abs(a)) <= 0.5 and np.mean(np.abs(a[~gap]) == 0.5) > 0.1
    smooth = np.convolve(c, np.ones(5) / 5, mode="same")
    assert np.sum(np.abs(c - smooth) > 20.0) == 4
    recs = {f["type"]: f for f in r.truth["faults"]}
    assert len(recs["Spikes"]["t_s"]) == 4
    assert np.all(np.abs(c[np.isin(r.t_s, recs["Spikes"]["t_s"])]) > 40.0)
    assert recs["Dropout"] == {"type": "Dropout", "sensor_id": "a", "t_start_s": 20.0, "t_end_s": 30.0}
    assert np.array_equal(r.valid_mask, ~np.isnan(r.accel_ms2))


def test_timestamp_jitter_keeps_stamps_increasing_and_near_nominal():
    r = quiet(duration_s=100.0, fs_hz=50.0, jitter_rms_s=0.002)
    dev = r.t_s - np.arange(r.t_s.size) / 50.0
    assert np.all(np.diff(r.t_s) > 0)
    assert np.max(np.abs(dev)) <= 0.45 / 50.0
    assert np.std(dev) == pytest.approx(0.002, rel=0.1)
    assert np.array_equal(quiet(duration_s=10.0).t_s, np.arange(500) / 50.0)


def test_same_seed_same_output_and_parts_have_independent_streams():
    kw = dict(name="s", duration_s=60.0, sensor_ids=IDS, x_m=X_M, span_m=SPAN_M,
              faults=[Spikes("a", 2)], jitter_rms_s=0.001)
    r1, r2 = synthesize(seed=11, **kw), synthesize(seed=11, **kw)
    assert np.array_equal(r1.accel_ms2, r2.accel_ms2) and np.array_equal(r1.t_s, r2.t_s)
    assert json.dumps(r1.truth) == json.dumps(r2.truth)
    assert not np.allclose(synthesize(seed=12, **kw).accel_ms2, r1.accel_ms2)
    only_buff = quiet(buffeting=BuffetingSpec(), seed=11)
    with_traffic = quiet(buffeting=BuffetingSpec(), traffic=TrafficSpec(), seed=11)
    traffic_only = quiet(traffic=TrafficSpec(), seed=11)
    assert np.allclose(with_traffic.accel_ms2 - traffic_only.accel_ms2, only_buff.accel_ms2, atol=1e-12)


# ---------------------------------------------------------------- expected levels


def levels(segments):
    return [(s["t_start_s"], s["t_end_s"], s["level"]) for s in segments]


def comfort(frequency_hz: float, amplitude_m: float) -> str:
    """A stand-in comfort model: SPEED_LIMIT above 0.05 m."""
    return "SPEED_LIMIT" if amplitude_m > 0.05 else "NORMAL"


@pytest.mark.parametrize(
    "amps, rule, expected",
    [
        # closure at 0.04 / 0.4 = 0.1 m; steps at t = 10 and 30 s, 100 s grid at 1 s
        ([0.0] * 10 + [0.2] * 20 + [0.0] * 70, LevelRule(window_s=5.0),
         [(0, 10, "NORMAL"), (10, 15, "ANY"), (15, 30, "CLOSURE"), (30, 35, "ANY"), (35, 100, "NORMAL")]),
        # the hold keeps CLOSURE for 20 s after the last certain CLOSURE (29 s), then ANY for the
        # 5 s lag: the node's last CLOSURE decision may reflect the truth of up to 5 s before
        ([0.0] * 10 + [0.2] * 20 + [0.0] * 70, LevelRule(window_s=5.0, deescalation_hold_s=20.0),
         [(0, 10, "NORMAL"), (10, 15, "ANY"), (15, 50, "CLOSURE"), (50, 55, "ANY"), (55, 100, "NORMAL")]),
        ([0.0] * 10 + [0.07] * 20 + [0.2] * 70, LevelRule(window_s=5.0, comfort_level_fn=comfort),
         [(0, 10, "NORMAL"), (10, 15, "ANY"), (15, 30, "SPEED_LIMIT"), (30, 35, "ANY"), (35, 100, "CLOSURE")]),
        # 0.07 m without a comfort model: not CLOSURE, not NORMAL: ANY
        ([0.07] * 100, LevelRule(window_s=5.0), [(0, 100, "ANY")]),
        # within +-10 % of the closure amplitude: ANY
        ([0.095] * 50 + [0.2] * 50, LevelRule(window_s=0.0, comfort_level_fn=comfort),
         [(0, 50, "ANY"), (50, 100, "CLOSURE")]),
        ([0.0] * 100, LevelRule(initial_any_s=30.0), [(0, 30, "ANY"), (30, 100, "NORMAL")]),
    ],
)
def test_expected_levels_table(amps, rule, expected):
    t = np.arange(100.0)
    got = expected_levels(t, np.full((100, 1), 0.4), np.array(amps)[:, None], rule)
    assert levels(got) == expected


def test_expected_levels_with_two_components_and_without_viv():
    t = np.arange(10.0)
    f = np.column_stack([np.full(10, 0.276), np.full(10, 0.381)])
    a = np.column_stack([np.full(10, 0.2), np.full(10, 0.07)])  # first above closure 0.145 m
    assert levels(expected_levels(t, f, a, LevelRule())) == [(0, 10, "CLOSURE")]
    assert levels(expected_levels(t, np.zeros((10, 0)), np.zeros((10, 0)), LevelRule())) == [(0, 10, "NORMAL")]


def test_forecast_makes_closure_possible_never_required_and_the_hold_keeps_a_restriction():
    """A linear ramp at 0.4 Hz (closure 0.1 m), 1 mm/s from t = 0: the node's forecast may close
    once A >= 0.05 m and A + g 100 s > 0.1 m (the truth's own growth); CLOSURE is certain only
    above the closure amplitude (+-10 %) after the 5 s lag, and the 20 s hold keeps it after."""
    t = np.arange(200.0)
    amps = np.clip(t * 0.001, 0.0, 0.13)  # reaches 0.13 m at 130 s, holds
    amps[170:] = 0.0  # and stops at 170 s
    rule = LevelRule(window_s=5.0, deescalation_hold_s=20.0, comfort_level_fn=comfort,
                     clearance_time_s=100.0)
    got = levels(expected_levels(t, np.full((200, 1), 0.4), amps[:, None], rule))
    # 0.05 m (SPEED_LIMIT) x 1.1 from 46 s; the forecast possible from 0.05 m / 1.1 = 45 s;
    # certain CLOSURE from 0.1 m / 0.9 = 111.1 s (+5 s lag), held to 169 + 20 s
    assert got[0] == (0, 46, "NORMAL") and got[1][2] == "ANY"
    closure = next(g for g in got if g[2] == "CLOSURE")
    assert closure[0] == 117 and closure[1] == 190, got
    without = levels(expected_levels(t, np.full((200, 1), 0.4), amps[:, None],
                                     LevelRule(window_s=5.0, deescalation_hold_s=20.0,
                                               comfort_level_fn=comfort)))
    assert next(g for g in without if g[2] == "SPEED_LIMIT")[0] < 111  # certain before the forecast's reach


def test_comfort_callable_must_return_a_level():
    with pytest.raises(ValueError, match="comfort_level_fn returned 'AMBER'"):
        expected_levels(np.arange(3.0), np.full((3, 1), 0.3), np.full((3, 1), 0.05),
                        LevelRule(comfort_level_fn=lambda f, a: "AMBER"))


# ---------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "overrides, message",
    [
        (dict(fs_hz=0.0), r"fs_hz must be >= 1"),
        (dict(duration_s=-5.0), r"duration_s must be > 0"),
        (dict(x_m=[0.0, 100.0, 2000.0]), r"x_m must be >= 0 and <= 1650"),
        (dict(x_m=[0.0, 100.0]), r"sensor_ids \(3\) and x_m \(2\)"),
        (dict(noise_rms_ms2=-1.0), r"noise_rms_ms2 must be >= 0"),
        (dict(jitter_rms_s=0.1), r"jitter_rms_s must be >= 0 and <= 0.004"),
        (dict(seed=-1), r"seed must be an integer >= 0"),
        (dict(message_type="std_msgs/msg/String"), r"message_type must be one of"),
        (dict(faults=[Dropout("zz", 1.0, 2.0)]), r"unknown sensor_id 'zz'; allowed: a, b, c"),
        (dict(faults=[Dropout("a", 5.0, 2.0)]), r"Dropout.t_end_s must be > 5"),
        (dict(faults=[Saturation("a", 0.0)]), r"limit_ms2 must be > 0"),
        (dict(viv=[VivComponent(SinusoidalMode(0.3, 8), [(0.0, -0.1)])]), r"amplitude_m must be >= 0"),
        (dict(viv=[VivComponent(SinusoidalMode(0.3, 8), [(5.0, 0.1), (5.0, 0.2)])]), r"strictly increasing"),
        (dict(viv=[VivComponent(SinusoidalMode(0.3, 8), [(0.0, 0.1)], [(0.0, 30.0)])], fs_hz=50.0),
         r"frequency_hz must be > 0 and <= 20"),
        (dict(viv=[VivComponent(SinusoidalMode(0.3, 8), [(0.0, 0.1)], [(0.0, 6.0)])], fs_hz=10.0),
         r"viv frequency_hz must be > 0 and < 5"),
        (dict(buffeting=BuffetingSpec(damping_ratio=0.5)), r"damping_ratio must be > 0 and <= 0.2"),
        (dict(traffic=TrafficSpec(band_hz=(1.0, 30.0))), r"band_hz high must be > 1 and <= 25"),
        (dict(level_rule=LevelRule(tolerance=1.5)), r"tolerance must be >= 0 and < 1"),
    ],
)
def test_bad_input_names_the_value_and_range(overrides, message):
    with pytest.raises(ValueError, match=message):
        quiet(**overrides)


def test_truth_is_strict_json():
    r = synthesize(name="j", duration_s=30.0, sensor_ids=IDS, x_m=X_M, span_m=SPAN_M,
                   viv=[VivComponent(SinusoidalMode(0.328, 8, SPAN_M), [(0.0, 0.0), (20.0, 0.2)])],
                   faults=[DeadSensor("b"), Spikes("a", 1)])
    text = json.dumps(r.truth, allow_nan=False)
    back = json.loads(text)
    assert back["fs_hz"] == 50.0 and len(back["viv"]["timeline"]) == 30
    assert back["expected_levels"][-1]["t_end_s"] == 30.0


def test_the_whole_motion_of_a_mode_is_its_viv_and_its_buffeting_drawn_again():
    """scenarios.truth.mode_envelope_m (the oracle of the fallback's bound, issue 20) redraws
    the buffeting from the sidecar: against the recording itself (one mode, no traffic, no
    noise: each sensor reads the mode's shape times its VIV plus its buffeting), the Hilbert
    envelope of a sensor's displacement over its shape value is that envelope (the same
    draws: an independent redraw would differ by its whole size, ~3 mm here)."""
    from scipy.signal import hilbert

    from vivride_ros.scenarios.truth import mode_envelope_m

    mode = SinusoidalMode(0.328, 8, SPAN_M)
    # (smooth and back to 0: the check's band filter holds it, its record is periodic)
    comp = VivComponent(mode, [(60.0, 0.0), (150.0, 0.01), (240.0, 0.0)], [(0.0, 0.328)])
    res = synthesize(name="w", duration_s=300.0, sensor_ids=IDS, x_m=X_M, fs_hz=5.0,
                     modes=[mode], viv=[comp],
                     buffeting=BuffetingSpec(rms_ms2=0.005, damping_ratio=0.005), traffic=None,
                     noise_rms_ms2=0.0, seed=4)
    env = mode_envelope_m(res.truth, 0.328)
    n = res.accel_ms2.shape[0]
    w = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / res.fs_hz)
    w[0] = np.inf
    band = (np.abs(w / (2 * np.pi) - 0.328) <= 0.0328).astype(float)  # (as MODE_BAND_REL)
    psi = np.sin(8 * np.pi * X_M[0] / SPAN_M)
    disp = np.fft.irfft(np.fft.rfft(res.accel_ms2[:, 0]) * band / -(w**2), n) / psi
    assert np.abs(hilbert(disp)) == pytest.approx(env, rel=0.01, abs=1e-4)
    assert env[: n // 5].max() > 1e-3  # the buffeting is in it, not only the VIV
