"""Named scenarios, the real Bergsøysund recording and VIV injection."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from vivride_ros.scenarios.library import (
    default_sensors,
    make_scenario,
    scenario_names,
    scenario_parameters,
)
from vivride_ros.scenarios.synth import (
    ACCELERATION_BLOCK,
    IMU,
    STANDARD_GRAVITY_MS2,
    LevelRule,
    SinusoidalMode,
    VivComponent,
    inject_viv,
    load_bergsoysund,
)

BERGSOYSUND = (
    Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
    / "bergsoysund_2014-11-16_ambient_10hz.npz"
)
needs_data = pytest.mark.skipif(not BERGSOYSUND.exists(), reason=f"{BERGSOYSUND} not present")


def tone_amplitude(t_s: np.ndarray, y: np.ndarray, f0_hz: float) -> tuple[float, float]:
    """Least-squares sinusoid (frequency free) on ``y``: (amplitude, frequency)."""

    def resid(p):
        w = 2 * np.pi * p[3] * t_s
        return p[0] * np.cos(w) + p[1] * np.sin(w) + p[2] - y

    a, b, _, f = least_squares(resid, [0.0, np.std(y) * 1.4, 0.0, f0_hz], x_scale="jac").x
    return float(np.hypot(a, b)), float(f)


def antinode_amplitude(r, t0: float, t1: float, f0: float, j: int) -> tuple[float, float]:
    sel = (r.t_s >= t0) & (r.t_s < t1) & ~np.isnan(r.accel_ms2[:, j])
    amp, f = tone_amplitude(r.t_s[sel], r.accel_ms2[sel, j], f0)
    # psi from the documented default: 8/7/9 half-waves over 1650 m (an oracle outside the code)
    k = {0.276: 7, 0.328: 8, 0.381: 9}[f0]
    psi = abs(np.sin(k * np.pi * r.x_m[j] / 1650.0))
    return amp / (2 * np.pi * f) ** 2 / psi, f


@pytest.fixture(scope="module")
def scenarios():
    return {name: make_scenario(name) for name in scenario_names()}


def test_scenario_names_and_default_sensors():
    assert scenario_names() == [
        "buffeting_traffic", "single_mode_lockin", "mode_switch", "sensor_faults", "imu_single_mode",
    ]
    ids, x = default_sensors()
    assert len(ids) == 4 and np.allclose(x, [330.0, 825.0, 1155.0, 1361.25])


def test_scenarios_are_small_and_truth_is_strict_json(scenarios):
    block_bytes = 0
    for name, r in scenarios.items():
        assert r.truth["scenario"] == name
        json.dumps(r.truth, allow_nan=False)
        segs = r.truth["expected_levels"]
        assert segs[0]["t_start_s"] == 0.0 and segs[-1]["t_end_s"] == pytest.approx(r.duration_s)
        assert all(a["t_end_s"] == b["t_start_s"] for a, b in zip(segs, segs[1:]))
        assert {s["level"] for s in segs} <= {"NORMAL", "SPEED_LIMIT", "CLOSURE", "ANY"}
        if r.message_type == ACCELERATION_BLOCK:
            block_bytes += r.accel_ms2.size * 8
    assert block_bytes < 6e6
    imu = scenarios["imu_single_mode"]
    assert imu.message_type == IMU and imu.fs_hz == 20.0 and imu.accel_ms2.size <= 40000


def test_buffeting_traffic_has_no_viv_and_is_normal_throughout(scenarios):
    r = scenarios["buffeting_traffic"]
    assert [s["level"] for s in r.truth["expected_levels"]] == ["NORMAL"]
    assert all(e["amplitude_m"] == 0.0 for e in r.truth["viv"]["timeline"])
    rms = np.std(r.accel_ms2, axis=0)
    assert np.all((rms > 0.005) & (rms < 0.05))


def test_single_mode_lockin_grows_holds_and_decays(scenarios):
    r = scenarios["single_mode_lockin"]
    assert r.duration_s == 1080.0
    for j in (0, 2, 3):  # mid-span (j = 1) is a node of the 8-half-wave mode
        a_hold, f = antinode_amplitude(r, 430.0, 650.0, 0.328, j)
        assert a_hold == pytest.approx(0.3, rel=0.01) and f == pytest.approx(0.328, abs=1e-4)
        assert antinode_amplitude(r, 0.0, 170.0, 0.328, j)[0] < 0.01
        assert antinode_amplitude(r, 910.0, 1080.0, 0.328, j)[0] < 0.01
    amps = [e["amplitude_m"] for e in r.truth["viv"]["timeline"]]
    assert max(amps) == pytest.approx(0.3) and amps[0] == 0.0 and amps[-1] == 0.0
    levels = [s["level"] for s in r.truth["expected_levels"]]
    assert levels == ["NORMAL", "ANY", "CLOSURE", "ANY", "NORMAL"]  # 0.3 m > 0.04/0.328 = 0.122 m


def test_mode_switch_changes_frequency(scenarios):
    r = scenarios["mode_switch"]
    a1, f1 = antinode_amplitude(r, 230.0, 400.0, 0.276, 1)
    a2, f2 = antinode_amplitude(r, 480.0, 640.0, 0.381, 1)
    assert f1 == pytest.approx(0.276, abs=1e-4) and a1 == pytest.approx(0.12, rel=0.02)
    assert f2 == pytest.approx(0.381, abs=1e-4) and a2 == pytest.approx(0.15, rel=0.02)
    freqs = {e["frequency_hz"] for e in r.truth["viv"]["timeline"] if e["amplitude_m"] > 0.01}
    assert freqs == {0.276, 0.381}
    assert "CLOSURE" in [s["level"] for s in r.truth["expected_levels"]]


def test_sensor_faults_drop_one_sensor_and_spike_another(scenarios):
    r = scenarios["sensor_faults"]
    j_drop, j_spike = r.sensor_ids.index("deck_3"), r.sensor_ids.index("deck_1")
    gap = (r.t_s >= 300.0) & (r.t_s < 480.0)
    assert np.all(np.isnan(r.accel_ms2[gap, j_drop])) and not np.isnan(r.accel_ms2[~gap]).any()
    assert np.sum(np.abs(r.accel_ms2[:, j_spike]) > 10.0) == 8
    assert antinode_amplitude(r, 310.0, 470.0, 0.328, 3)[0] == pytest.approx(0.3, rel=0.01)


def test_imu_scenario_has_gravity_and_the_same_viv(scenarios):
    r = scenarios["imu_single_mode"]
    assert r.gravity_included and r.duration_s == 420.0
    assert np.mean(r.accel_ms2[:3000, 1]) == pytest.approx(STANDARD_GRAVITY_MS2, abs=0.01)
    assert antinode_amplitude(r, 160.0, 260.0, 0.328, 0)[0] == pytest.approx(0.3, rel=0.01)


def test_make_scenario_overrides_and_bad_names():
    r = make_scenario("buffeting_traffic", duration_s=60.0, seed=9, level_rule=LevelRule(window_s=10.0))
    assert r.duration_s == 60.0 and r.truth["seed"] == 9
    assert "peak_amplitude_m" in scenario_parameters("single_mode_lockin")
    with pytest.raises(ValueError, match=r"unknown scenario 'nope'; allowed: buffeting_traffic"):
        make_scenario("nope")
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) amplitude; allowed: .*peak_amplitude_m"):
        make_scenario("single_mode_lockin", amplitude=0.2)
    with pytest.raises(ValueError, match=r"amplitude_m must be >= 0 and <= 10"):
        make_scenario("single_mode_lockin", peak_amplitude_m=20.0)


def test_comfort_callable_decides_between_normal_and_speed_limit():
    rule = LevelRule(window_s=30.0, comfort_level_fn=lambda f, a: "SPEED_LIMIT" if a > 0.03 else "NORMAL")
    r = make_scenario("single_mode_lockin", level_rule=rule)
    assert [s["level"] for s in r.truth["expected_levels"]] == [
        "NORMAL", "ANY", "SPEED_LIMIT", "ANY", "CLOSURE", "ANY", "SPEED_LIMIT", "ANY", "NORMAL",
    ]


@needs_data
def test_bergsoysund_loads_as_a_synth_result():
    r = load_bergsoysund(BERGSOYSUND)
    assert r.accel_ms2.shape == (13112, 10) and r.fs_hz == pytest.approx(10.0)
    assert r.sensor_ids[:2] == ["2S", "2N"] and r.x_m.min() == 0.0
    assert r.x_m[0] == pytest.approx(-216.1504 + 218.0344)
    assert r.truth["dead_sensors"] == ["6S", "6N"]
    assert np.all(np.isnan(r.accel_ms2[:, 8:])) and not np.isnan(r.accel_ms2[:, :8]).any()
    rms = np.std(r.accel_ms2[:, :8], axis=0)
    assert np.mean(rms) == pytest.approx(0.0034, rel=0.2)  # README: vertical rms about 0.0034
    assert [s["level"] for s in r.truth["expected_levels"]] == ["NORMAL"]
    json.dumps(r.truth, allow_nan=False)


@needs_data
def test_viv_injected_into_bergsoysund_is_recovered():
    base = load_bergsoysund(BERGSOYSUND)
    mode = SinusoidalMode(0.45, 1, span_m=500.0)
    comp = VivComponent(mode, [(200.0, 0.0), (400.0, 0.1), (900.0, 0.1), (1100.0, 0.0)])
    r = inject_viv(base, [comp], level_rule=LevelRule(window_s=60.0))
    j = 4  # 4S, near mid-length
    psi = np.sin(np.pi * r.x_m[j] / 500.0)
    sel = (r.t_s >= 450.0) & (r.t_s < 850.0)
    amp, f = tone_amplitude(r.t_s[sel], r.accel_ms2[sel, j], 0.45)
    assert f == pytest.approx(0.45, abs=2e-4)
    assert amp / (2 * np.pi * 0.45) ** 2 / psi == pytest.approx(0.1, rel=0.01)
    assert np.all(np.isnan(r.accel_ms2[:, 8:]))
    assert np.array_equal(r.accel_ms2[:1000], base.accel_ms2[:1000], equal_nan=True)
    assert r.truth["injected"] and r.truth["scenario"].endswith("+viv")
    assert "CLOSURE" in [s["level"] for s in r.truth["expected_levels"]]  # 0.1 m > 0.04/0.45
    json.dumps(r.truth, allow_nan=False)


def test_bad_bergsoysund_path_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="not a readable Bergsøysund npz"):
        load_bergsoysund(tmp_path / "missing.npz")
