"""The one sensor combination (modeshape.modal_fit): floor, MAC, noise honesty, explanations of a
misfit, sensor gains and their accumulation. Oracles: constructed deflection shapes with a known
answer, the closed-form noise bias of the MAC, and Monte Carlo over independent noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vivride_ros.comfort.bridge import sinusoidal_mode, tabulated_mode
from vivride_ros.estimation.modeshape import (
    NOISE_DEFICIT_MAX,
    Mode,
    SensorFaultEvidence,
    ShapeCandidate,
    antinode_amplitude,
    as_mode,
    count_half_waves,
    describe_fit,
    mac,
    modal_fit,
    over_reads,
    wave_family,
)

# The shipped layout on the default bridge: 0.2, 0.5, 0.7, 0.825 of 1650 m; V7, V8, V9 there.
X = np.array([0.2, 0.5, 0.7, 0.825]) * 1650.0
PSI = {k: np.sin(k * np.pi * X / 1650.0) for k in (7, 8, 9)}
CANDS = [ShapeCandidate(6, PSI[7]), ShapeCandidate(7, PSI[8]), ShapeCandidate(8, PSI[9])]
MODES = [Mode(0.1 * (i + 1), lambda x: 0.0, name=f"V{i + 1}") for i in range(11)]
IDS = ["deck_1", "deck_2", "deck_3", "deck_4"]
SIG = np.full(4, 5e-5)  # displacement noise per real component, m (as measured on the scenarios)
#: The standing waves of an 8-half-wave mode over 1650 m at the shipped sensors.
WAVE8 = wave_family(Mode(0.328, lambda x: 0.0, length_m=1650.0, half_waves=8), X)


def _ods(psi: np.ndarray, amplitude_m: float, phase_rad: float = 0.7) -> np.ndarray:
    return amplitude_m * psi * np.exp(1j * phase_rad)


def test_mac_closed_forms():
    assert mac(PSI[8], _ods(PSI[8], 0.3)) == pytest.approx(1.0)
    assert mac(PSI[8], -2.0 * _ods(PSI[8], 0.3)) == pytest.approx(1.0)  # sign and scale free
    assert mac(np.array([1.0, 0.0]), np.array([1.0, 1.0])) == pytest.approx(0.5)
    assert mac(np.array([1.0, 1.0]), np.array([1.0, -1.0])) == pytest.approx(0.0)
    assert math.isnan(mac(np.zeros(3), np.ones(3)))


def test_right_shape_gives_the_least_squares_amplitude_and_a_perfect_mac():
    c = _ods(PSI[8], 0.3)
    fit = modal_fit(c, SIG, CANDS, 7)
    ref = antinode_amplitude(c, SIG, PSI[8], 1.0)
    assert fit.shape_ok and fit.checkable and fit.basis == "shape"
    assert fit.amplitude_m == pytest.approx(ref.amplitude) == pytest.approx(0.3)
    assert fit.mac == pytest.approx(1.0) and fit.best_mode_index == 7
    assert fit.floor_m == pytest.approx(0.3 * np.max(np.abs(PSI[8])))
    assert fit.residual == pytest.approx(0.0, abs=1e-9)
    assert all(g == pytest.approx(1.0) for g, p in zip(fit.gains, PSI[8]) if abs(p) > 0.3)


def test_a_wrong_shape_never_lowers_the_amplitude_below_what_a_sensor_measures():
    # the case: the configured shape puts the sensors near its nodes -> LS far too small
    wrong = np.array([0.05, 0.9, -0.1, 0.0])
    c = _ods(PSI[8], 0.3)
    fit = modal_fit(c, SIG, [ShapeCandidate(4, wrong)], 4)
    assert fit.shape_amplitude_m < 0.1  # the old answer
    assert not fit.shape_ok and fit.basis == "floor"
    assert fit.amplitude_m == pytest.approx(np.max(np.abs(c)))
    assert fit.amplitude_std_m >= SIG[0]
    note = describe_fit(fit, 0.328, 4, MODES, IDS)
    assert "fits V5 with MAC 0.0" in note and "floor" in note


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4),
       st.lists(st.floats(-1, 1), min_size=4, max_size=4),
       st.floats(1e-6, 1e-2))
def test_floor_and_its_uncertainty_hold_for_any_input(re, im, psi, sigma):
    c = np.array(re) + 1j * np.array(im)
    s = np.full(4, sigma)
    fit = modal_fit(c, s, [ShapeCandidate(0, np.array(psi))], 0, wave=WAVE8)
    # never below what a sensor measures, except one the other sensors show to over-read
    trusted = [k for k in range(4) if not (k in fit.excluded and over_reads(fit.gains[k]))]
    assert len(trusted) >= 3
    assert fit.amplitude_m >= float(np.max(np.abs(c[trusted]))) - 1e-12
    # conservative value never below the floor's own: A + k sd >= floor + k sigma for all k
    assert fit.amplitude_std_m >= sigma * (1 - 1e-12)
    assert math.isfinite(fit.amplitude_m) and math.isfinite(fit.amplitude_std_m)


def test_the_noise_bias_of_the_mac_matches_its_closed_form_and_stays_clear_of_the_warning():
    """At the check's noise limit (D = 0.01) a right shape keeps MAC > 0.9 in every one of 4000
    noisy realisations, and the mean deficit is E|P_perp n|^2 / E|c|^2."""
    rng = np.random.default_rng(1)
    psi = PSI[8]
    # choose the amplitude so that D = 2 sum sigma^2 / E sum |c|^2 sits just inside the limit
    sigma = 1e-3
    power = 2 * 4 * sigma**2 / (0.95 * NOISE_DEFICIT_MAX)
    q = math.sqrt((power - 2 * 4 * sigma**2) / np.sum(psi**2))
    expected = 2 * sigma**2 * np.sum(1 - psi**2 / np.sum(psi**2)) / power
    deficits, checked = [], 0
    for _ in range(4000):
        n = sigma * (rng.standard_normal(4) + 1j * rng.standard_normal(4))
        fit = modal_fit(q * psi + n, np.full(4, sigma), CANDS, 7)
        if fit.checkable:
            checked += 1
            deficits.append(1 - fit.mac)
            assert fit.mac > 0.9 and fit.shape_ok
    assert checked > 1500
    # Monte Carlo error of the mean of a scaled chi2_6: sd/mean = 1/sqrt(3 n) < 3 %
    assert np.mean(deficits) == pytest.approx(expected, rel=0.12)


def test_below_20_db_the_shape_is_not_checked_and_nothing_is_claimed():
    c = _ods(PSI[8], 0.003)
    s = np.full(4, 2e-4)  # D = 2*4*4e-8 / (2.7 * 9e-6) = 0.013
    fit = modal_fit(c, s, [ShapeCandidate(7, -PSI[9])], 7)
    assert not fit.checkable and math.isnan(fit.mac) and fit.shape_ok
    assert fit.amplitude_m >= np.max(np.abs(c))
    assert "not checked" in describe_fit(fit, 0.328, 7, MODES, IDS)


def test_swapped_modes_the_best_alternative_carries_the_amplitude_with_its_model_uncertainty():
    # configured V8 with 9 half-waves, V9 with 8 (the real 0.328 Hz shape)
    cands = [ShapeCandidate(7, PSI[9]), ShapeCandidate(8, PSI[8])]
    fit = modal_fit(_ods(PSI[8], 0.3), SIG, cands, 7)
    assert not fit.shape_ok and fit.mac < 0.5
    assert fit.best_mode_index == 8 and fit.best_mode_mac == pytest.approx(1.0)
    assert fit.basis == "mode" and fit.basis_mode_index == 8
    assert fit.amplitude_m == pytest.approx(0.3, rel=1e-3)
    # what no sensor measured (0.3 - 0.285) is counted as model uncertainty
    assert fit.amplitude_std_m == pytest.approx(0.3 * (1 - 0.951), rel=0.02)
    note = describe_fit(fit, 0.328, 7, MODES, IDS)
    assert "fits V8 with MAC" in note and "best alternative V9 with MAC 1.00" in note


@pytest.mark.parametrize(("sensor", "gain"), [(2, -1.0), (0, 2.0), (3, -2.0), (0, 0.3)])
def test_one_faulty_sensor_is_explained_and_left_out(sensor, gain):
    c = _ods(PSI[8], 0.3)
    c[sensor] *= gain
    fit = modal_fit(c, SIG, CANDS, 7)
    assert not fit.shape_ok
    assert fit.explained_sensor == sensor and fit.basis == "shape without sensor"
    assert fit.gains[sensor] == pytest.approx(gain, rel=1e-3)
    assert fit.amplitude_m == pytest.approx(0.3, rel=1e-3)
    if abs(gain) <= 1.0:  # a sign fault or an under-reading sensor still bounds the floor
        assert fit.floor_m == pytest.approx(np.max(np.abs(c)))
    else:  # an over-reading sensor must not set the floor
        assert fit.floor_m == pytest.approx(0.3 * 0.951, rel=1e-3)
    assert f"without {IDS[sensor]} MAC 1.00" in describe_fit(fit, 0.328, 7, MODES, IDS)


def test_diagnosed_sensors_are_left_out_of_the_shape_and_scaled_ones_out_of_the_floor():
    c = _ods(PSI[8], 0.3)
    c[0] *= 2.0
    out = np.array([True, False, False, False])
    fit = modal_fit(c, SIG, CANDS, 7, shape_untrusted=out, floor_untrusted=out)
    assert fit.excluded == (0,) and fit.amplitude_m == pytest.approx(0.3, rel=1e-3)
    assert fit.floor_m == pytest.approx(0.3 * 0.951, rel=1e-3)
    assert fit.mac == pytest.approx(0.889, abs=0.001)  # the published MAC is of the raw ODS


def test_three_sensors_are_too_few_to_blame_one_of_them():
    c = _ods(PSI[8][:3], 0.3)
    c[2] *= -1.0
    fit = modal_fit(c, SIG[:3], [ShapeCandidate(7, PSI[8][:3])], 7)
    assert not fit.shape_ok and fit.explained_sensor == -1 and fit.basis == "floor"
    assert all(math.isnan(g.real) for g in fit.gains)


def test_no_model_no_check_and_the_largest_sensor_amplitude():
    c = _ods(PSI[8], 0.3)
    fit = modal_fit(c, SIG, [], -1, have_model=False)
    assert fit.shape_ok and not fit.checkable
    assert fit.amplitude_m == pytest.approx(0.3 * 0.951, rel=1e-3)
    assert describe_fit(fit, 0.328, -1, [], IDS) == ""


def test_unmatched_frequency_is_a_misfit_when_checkable():
    fit = modal_fit(_ods(PSI[8], 0.3), SIG, [ShapeCandidate(6, PSI[7])], -1)
    assert not fit.shape_ok and math.isnan(fit.mac)
    assert "no configured mode at this frequency" in describe_fit(fit, 0.3, -1, MODES, IDS)


def test_non_finite_input_is_not_used_and_never_raises():
    c = _ods(PSI[8], 0.3)
    c[1] = complex(math.nan, 0.0)
    s = SIG.copy()
    s[3] = math.inf
    fit = modal_fit(c, s, CANDS, 7)
    assert math.isfinite(fit.amplitude_m) and fit.amplitude_m == pytest.approx(0.3, rel=1e-3)
    empty = modal_fit(np.full(4, math.nan + 0j), SIG, CANDS, 7)
    assert empty.amplitude_m == 0.0 and not empty.checkable
    zero_noise = modal_fit(_ods(PSI[8], 0.3), np.zeros(4), CANDS, 7)
    assert zero_noise.amplitude_m == pytest.approx(0.3)


def test_fault_evidence_names_a_consistent_sensor_only():
    ev = SensorFaultEvidence(history=10, min_count=4, agree=0.8)
    rng = np.random.default_rng(0)
    for _ in range(3):
        ev.add("inv", -1.0 + 0.01j)
    assert ev.diagnosis("inv") is None  # too few
    ev.add("inv", -0.98)
    d = ev.diagnosis("inv")
    assert d is not None and d.kind == "sign" and d.factor == pytest.approx(1.0, abs=0.03)
    assert "sign inverted" in d.describe()
    for _ in range(10):
        ev.add("x2", 2.0 + 0.02 * rng.standard_normal())
        ev.add("good", 1.0 + 0.02 * rng.standard_normal())
        ev.add("mixed", float(rng.choice([-1.0, 1.0])))
        ev.add("nan", complex(math.nan, 0.0))
    d = ev.diagnosis("x2")
    assert d is not None and d.kind == "scale" and d.factor == pytest.approx(2.0, rel=0.02)
    assert "scaled by 2.0" in d.describe()
    assert ev.diagnosis("good") is None and ev.diagnosis("mixed") is None
    assert ev.diagnosis("nan") is None
    assert set(ev.faults(["inv", "x2", "good", "mixed", "nan"])) == {"inv", "x2"}
    # bounded: only the last `history` gains count, so a repaired sensor is cleared
    for _ in range(10):
        ev.add("x2", 1.0)
    assert ev.diagnosis("x2") is None


def test_half_waves_are_counted_from_a_tabulated_shape_and_carried_by_as_mode():
    for k in range(1, 9):  # a finite-element table: 25 points over 1200 m, k half-waves
        x = np.linspace(0.0, 1200.0, 25)
        mode = as_mode(tabulated_mode(f"M{k}", 0.1 * k, x, np.sin(k * np.pi * x / 1200.0), 1200.0))
        assert (mode.half_waves, mode.length_m, mode.name) == (k, 1200.0, f"M{k}")
        assert count_half_waves(lambda v, k=k: float(np.sin(k * np.pi * v / 1200.0)), 1200.0) == k
    m = as_mode(sinusoidal_mode("V8", 0.328, 8, 1650.0))
    assert (m.half_waves, m.length_m) == (8, 1650.0)
    assert wave_family(Mode(0.3, lambda x: 0.0), X) is None  # no span: no wave bound


@pytest.mark.parametrize(("half_waves_true", "phase_rad"),
                         [(5.82, 0.0), (4.3, 0.0), (5.5, 1.1), (6.0, -0.4), (5.0, 2.0)])
def test_a_standing_wave_of_a_wrong_length_model_reaches_the_antinode(half_waves_true, phase_rad):
    """The finite-element case in closed form: the deck moves as sin(k x + phase) with a
    wavenumber the configured table (5 half-waves over 1200 m) gets wrong by up to one
    half-wave, the configured shape fails, no sensor is at an antinode; the amplitude is the
    true antinode amplitude (within the 241-point wavenumber grid), not the floor."""
    x = np.array([330.0, 825.0, 1155.0])
    k_true = half_waves_true * np.pi / 1200.0
    psi_true = np.sin(k_true * x + phase_rad)
    c = _ods(psi_true, 0.3)
    cfg = tabulated_mode("M5", 0.33, np.linspace(0, 1200, 25),
                         np.sin(5 * np.pi * np.linspace(0, 1200, 25) / 1200.0), 1200.0)
    psi_cfg = cfg.psi(x)
    if mac(psi_cfg, c) >= 0.9:
        pytest.skip("the configured shape happens to fit this wave")
    fit = modal_fit(c, SIG[:3], [ShapeCandidate(4, psi_cfg)], 4,
                    wave=wave_family(as_mode(cfg), x))
    assert not fit.shape_ok and fit.basis == "wave" and fit.wave_mac >= 0.98
    assert fit.amplitude_m == pytest.approx(0.3, rel=0.01)
    # the wavenumber's uncertainty (the waves as good as the best, and the grid's neighbours)
    # is the model 1-sigma: A + 2 sigma covers the antinode, within +20 % (issue 20; the whole
    # extrapolation from the floor as one sigma gave up to +30 % on other layouts)
    assert 0.3 <= fit.amplitude_m + 2 * fit.amplitude_std_m <= 1.2 * 0.3
    assert "standing wave within one half-wave of V5's" in describe_fit(fit, 0.33, 4, MODES, IDS)


@pytest.mark.parametrize("x_m", [(330.0, 825.0, 1155.0), (260.0, 671.0, 893.0),
                                 (200.0, 480.0, 760.0, 1040.0)])
def test_the_standing_wave_amplitude_used_stays_within_20_percent_above_the_truth(x_m):
    """Issue 20: the deck in the shipped bridge's 0.328 Hz mode (8 half-waves over 1650 m), the
    finite-element table of 5 half-waves over 1200 m configured, no sensor at an antinode (the
    best sees 0.95, 0.86, 0.86 of it). The whole extrapolation from the floor counted as one
    sigma put A + 2 sigma at +10 %, +28 % and +29 %; the wavenumber's own uncertainty keeps it
    in [truth, 1.2 truth] with the sensors' noise (5e-5 m per component, drawn)."""
    x = np.array(x_m)
    psi_true = np.sin(8 * np.pi * x / 1650.0)
    rng = np.random.default_rng(5)
    n = len(x)
    c = _ods(psi_true, 0.25) + 5e-5 * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    cfg = tabulated_mode("M5", 0.33, np.linspace(0, 1200, 25),
                         np.sin(5 * np.pi * np.linspace(0, 1200, 25) / 1200.0), 1200.0)
    fit = modal_fit(c, np.full(n, 5e-5), [ShapeCandidate(4, cfg.psi(x))], 4,
                    wave=wave_family(as_mode(cfg), x))
    assert fit.basis == "wave" and not fit.shape_ok
    assert fit.floor_m < 0.96 * 0.25  # the floor alone would be short
    assert 0.25 <= fit.amplitude_m + 2 * fit.amplitude_std_m <= 1.2 * 0.25


def test_two_sensors_are_too_few_for_a_standing_wave():
    """Any two complex amplitudes fit some a sin(kx) + b cos(kx) exactly: no evidence, no wave."""
    x = np.array([330.0, 825.0])
    c = _ods(np.sin(8 * np.pi * x / 1650.0 + 0.3), 0.3)
    fit = modal_fit(c, SIG[:2], [ShapeCandidate(4, np.array([0.05, 0.9]))], 4,
                    wave=wave_family(Mode(0.3, lambda v: 0.0, length_m=1650.0, half_waves=8), x))
    assert not fit.shape_ok and fit.basis == "floor" and math.isnan(fit.wave_mac)


def test_quiet_peaks_of_ambient_buffeting_get_no_standing_wave():
    """A quiet peak's shape holds its neighbours' responses (not a model fault): the standing
    wave is an explanation only for tracks in an event. Buffeting of the shipped bridge's 11
    modes at the shipped sensors misfits the configured shapes at quiet peaks; the wave would
    have fitted most of those misfits and raised their amplitudes (up to 1.75x measured)."""
    from vivride_ros.comfort.bridge import load_bridge
    from vivride_ros.estimation import SensorConfig, VivTracker
    from vivride_ros.estimation.simulate import deck_ambient

    bridge = load_bridge()
    fs, xs = 10.0, [330.0, 825.0, 1155.0, 1361.25]
    sensors = [SensorConfig(f"deck_{i + 1}", x, ("z",), fs) for i, x in enumerate(xs)]
    sig = deck_ambient(np.random.default_rng(11), int(1200 * fs), fs, xs, bridge.length_m,
                       [m.frequency_hz for m in bridge.modes], 0.01)
    tracker = VivTracker(sensors, [as_mode(m) for m in bridge.modes])
    assert all(m.half_waves > 0 for m in tracker.modes)  # the wave is available
    misfits = 0
    for i in range(0, sig[0].size, int(10 * fs)):
        for s, a in zip(sensors, sig):
            tracker.add_block(s.id, i / fs, fs, a[i:i + int(10 * fs)])
        for tk in tracker.update(i / fs + 10.0).tracks:
            misfits += not tk.shape_ok
            assert "standing wave" not in tk.shape_note, (tk.state_name, tk.shape_note)
    assert misfits > 20


def test_a_fault_hint_names_the_sensors_yaml_key_that_corrects_it(tmp_path) -> None:
    """Issue 23: the sign hint named 'scale'. Oracle: the sensors.yaml loader, with the quoted
    key set as the hint suggests, reads the sensor with the sign (or gain) corrected."""
    import re

    from vivride_ros.estimation import load_sensors

    ev = SensorFaultEvidence(history=8, min_count=4, agree=0.8)
    for _ in range(8):
        ev.add("inv", -1.0)
        ev.add("x2", 2.0)
    # a sign fault is corrected by vertical_sign -1, a factor 2 by halving the scale
    fixes = {"inv": ("vertical_sign", -1, -1.0), "x2": ("scale", 0.5, 0.5)}
    for sid, (key, value, gain) in fixes.items():
        d = ev.diagnosis(sid)
        assert d is not None
        assert re.findall(r"'(\w+)'", d.describe()) == [key], d.describe()
        f = tmp_path / f"{sid}.yaml"
        f.write_text(f"sensors:\n  - {{id: {sid}, x_m: 100.0, axes: [z], {key}: {value}}}\n")
        (sensor,) = load_sensors(f)
        assert sensor.to_ms2(1.0) == gain


def test_the_standing_wave_amplitude_used_covers_the_truth_as_a_two_sigma_bound():
    """The -0 % side over noise draws (issue 20): the layout whose best sensor sees 0.86 of the
    antinode, the 0.328 Hz deck mode against the 5-half-wave table, 200 draws of sensor noise
    (5e-4 m per component, 0.2 % of the amplitude): A + 2 sigma falls below the truth in at most
    the one-sided 2-sigma share (2.3 %; with the noise's sigma alone, without the wavenumber's
    spread, 6.5 % did) and exceeds +20 % in none."""
    x = np.array([260.0, 671.0, 893.0])
    psi_true = np.sin(8 * np.pi * x / 1650.0)
    cfg = tabulated_mode("M5", 0.33, np.linspace(0, 1200, 25),
                         np.sin(5 * np.pi * np.linspace(0, 1200, 25) / 1200.0), 1200.0)
    wave = wave_family(as_mode(cfg), x)
    rng = np.random.default_rng(0)
    used = []
    for _ in range(200):
        c = _ods(psi_true, 0.25) + 5e-4 * (rng.standard_normal(3) + 1j * rng.standard_normal(3))
        fit = modal_fit(c, np.full(3, 5e-4), [ShapeCandidate(4, cfg.psi(x))], 4, wave=wave)
        used.append((fit.amplitude_m + 2 * fit.amplitude_std_m) / 0.25)
    used = np.array(used)
    assert np.mean(used < 1.0) <= 0.023 and np.all(used <= 1.2), (used.min(), used.max())
