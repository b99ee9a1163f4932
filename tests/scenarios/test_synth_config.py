"""Data-driven scenarios: YAML in, SynthResult out, errors that name the key."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from vivride_ros.scenarios.library import load_scenario_file, make_scenario, scenario_from_mapping
from vivride_ros.scenarios.synth import IMU, STANDARD_GRAVITY_MS2
from vivride_ros.config import CONFIG_DIR, ConfigError


def test_shipped_example_loads_with_its_viv_and_fault():
    r = load_scenario_file(CONFIG_DIR / "scenarios" / "example_event.yaml")
    assert r.truth["scenario"] == "example_event" and r.accel_ms2.shape == (30000, 3)
    assert r.sensor_ids == ["deck_1", "deck_2", "deck_3"]
    gap = (r.t_s >= 300) & (r.t_s < 330)
    assert np.all(np.isnan(r.accel_ms2[gap, 2])) and not np.isnan(r.accel_ms2[~gap]).any()
    peak = max(e["amplitude_m"] for e in r.truth["viv"]["timeline"])
    assert peak == pytest.approx(0.08)
    # at 825 m the 9-half-wave shape is sin(4.5 pi) = 1: acceleration amplitude A (2 pi f)^2
    hold = (r.t_s >= 250) & (r.t_s < 410)
    y = r.accel_ms2[hold, 1]
    assert np.sqrt(2) * np.std(y) == pytest.approx(0.08 * (2 * np.pi * 0.381) ** 2, rel=0.02)


def test_named_scenario_with_overrides_equals_make_scenario():
    a = scenario_from_mapping({"scenario": "buffeting_traffic", "parameters": {"duration_s": 60, "seed": 4}})
    b = make_scenario("buffeting_traffic", duration_s=60, seed=4)
    assert np.array_equal(a.accel_ms2, b.accel_ms2)


def test_custom_imu_scenario_with_all_fault_types():
    text = """
name: custom
duration_s: 60
fs_hz: 20
include_gravity: true
message_type: Imu
buffeting: null
traffic: null
sensors: [{id: s1, x_m: 100}, {id: s2, x_m: 200}, {id: s3, x_m: 300}, {id: s4, x_m: 400}]
faults:
  - {type: dropout, sensor_id: s1, t_start_s: 10, t_end_s: 20}
  - {type: spikes, sensor_id: s2, count: 2}
  - {type: saturation, sensor_id: s3, limit_ms2: 9.0}
  - {type: dead, sensor_id: s4}
"""
    r = scenario_from_mapping(yaml.safe_load(text))
    assert r.message_type == IMU and r.gravity_included
    assert [f["type"] for f in r.truth["faults"]] == ["Spikes", "Saturation", "Dropout", "DeadSensor"]
    assert np.nanmax(r.accel_ms2[:, 2]) == 9.0 and np.all(np.isnan(r.accel_ms2[:, 3]))


def test_stuck_and_sideways_faults_from_yaml() -> None:
    """A stuck sensor repeats its last reading from its time on; a sideways one carries the
    vertical reading (gravity included) on its up axis and lateral noise on z (AccelStamped)."""
    text = """
name: mounts
duration_s: 30
fs_hz: 20
include_gravity: true
message_type: AccelStamped
noise_rms_ms2: 0.001
sensors: [{id: s1, x_m: 100}, {id: s2, x_m: 200}]
faults:
  - {type: stuck, sensor_id: s1, t_start_s: 10}
  - {type: sideways, sensor_id: s2, axis: y, sign: -1}
"""
    r = scenario_from_mapping(yaml.safe_load(text))
    assert r.message_type == "geometry_msgs/msg/AccelStamped"
    on = r.t_s >= 10
    assert np.all(r.accel_ms2[on, 0] == r.accel_ms2[np.flatnonzero(~on)[-1], 0])
    assert np.std(r.accel_ms2[~on, 0]) > 0
    a = r.axes_ms2["s2"]
    assert np.array_equal(a[:, 1], -r.accel_ms2[:, 1]) and np.mean(a[:, 1]) == pytest.approx(-9.80665, abs=0.01)
    assert np.std(a[:, 2]) == pytest.approx(0.001, rel=0.2) and abs(np.mean(a[:, 2])) < 1e-3
    with pytest.raises(ConfigError, match="sideways.*Imu or AccelStamped|needs sensor_msgs/Imu"):
        scenario_from_mapping(yaml.safe_load(text.replace("AccelStamped", "AccelerationBlock")))


@pytest.mark.parametrize(
    "data, message",
    [
        ({"name": "x", "duration_s": 10, "fs_hzz": 50}, r"unknown key\(s\) fs_hzz"),
        ({"name": "x"}, r"scenario.duration_s: required key is missing"),
        ({"name": "x", "duration_s": 10, "viv": [{"frequency_hz": 0.9, "amplitude_breakpoints": [[0, 0.1]]}]},
         r"scenario.viv\[0\].frequency_hz: frequency_hz=0.9: no mode within 0.02 Hz"),
        ({"name": "x", "duration_s": 10, "viv": [{"frequency_hz": 0.328, "amplitude_breakpoints": [[0]]}]},
         r"scenario.viv\[0\].amplitude_breakpoints\[0\]: must be a \[t_s, value\] pair"),
        ({"name": "x", "duration_s": 10, "faults": [{"type": "melt", "sensor_id": "deck_1"}]},
         r"scenario.faults\[0\].type: must be one of dropout, spikes, saturation, dead"),
        ({"name": "x", "duration_s": 10, "traffic": {"trucks_per_min": -1}},
         r"scenario: traffic.trucks_per_min must be >= 0"),
        ({"name": "x", "duration_s": 10, "sensors": [{"id": "a", "x_m": 5000}]},
         r"scenario.sensors\[0\].x_m: must be <= 1650"),
        ({"scenario": "nope"}, r"scenario.scenario: must be one of buffeting_traffic"),
        ({"scenario": "mode_switch", "parameters": {"switch_time": 3}}, r"unknown parameter\(s\) switch_time"),
    ],
)
def test_bad_config_names_the_key(data, message):
    with pytest.raises(ConfigError, match=message):
        scenario_from_mapping(data)


def test_file_errors_name_the_file(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: x\nduration_s: -3\n")
    with pytest.raises(ConfigError, match=r"bad.yaml: duration_s: must be > 0"):
        load_scenario_file(p)


def test_a_scenario_file_clips_about_gravity():
    """Saturation about gravity (issue 20): an Imu whose range about its rest reading is
    +-0.4 m/s^2 reports g +- 0.4 at most; without gravity there is nothing to clip about."""
    base = {"name": "clip", "duration_s": 20, "fs_hz": 20, "include_gravity": True,
            "message_type": "Imu", "buffeting": None, "traffic": None,
            "viv": [{"frequency_hz": 0.328, "amplitude_breakpoints": [[0, 0.2], [20, 0.2]]}],
            "faults": [{"type": "saturation", "sensor_id": "deck_1", "limit_ms2": 0.4,
                        "about": "gravity"}]}
    r = scenario_from_mapping(base)
    col = r.accel_ms2[:, 0]
    assert col.max() == pytest.approx(STANDARD_GRAVITY_MS2 + 0.4)
    assert col.min() == pytest.approx(STANDARD_GRAVITY_MS2 - 0.4)
    assert r.truth["faults"][0]["about"] == "gravity"
    with pytest.raises(ConfigError, match="needs include_gravity"):
        scenario_from_mapping({**base, "include_gravity": False, "message_type": "AccelerationBlock"})
    with pytest.raises(ConfigError, match="about"):
        scenario_from_mapping({**base, "faults": [{**base["faults"][0], "about": "sky"}]})
