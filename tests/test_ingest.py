"""The topic / frame_id -> sensor mapping of sensors.yaml, shared by node and replay (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from vivride_ros.config import ConfigError
from vivride_ros.estimation import parse_sensors
from vivride_ros.ingest import ACCEL_STAMPED, ACCELERATION_BLOCK, IMU, InputMap, resolve_topic
from vivride_ros.pipeline import ComfortArrays, Pipeline

DEFAULTS = {"vivride/acceleration": ACCELERATION_BLOCK, "vivride/imu": IMU}


def _sensors(*items: dict) -> list:
    return parse_sensors({"sensors": [{"x_m": 100.0 * (i + 1), "axes": ["x", "y", "z"], **it}
                                      for i, it in enumerate(items)]})


def test_without_the_new_keys_sensors_are_matched_by_frame_id_on_the_default_topics() -> None:
    m = InputMap(_sensors({"id": "a"}, {"id": "b"}), DEFAULTS)
    assert set(m.topics) == {"/vivride/acceleration", "/vivride/imu"}
    assert m.route("/vivride/imu", "a").id == "a" and m.route("/vivride/acceleration", "b").id == "b"
    assert m.route("/vivride/imu", "deck_a_imu_link") is None
    assert m.route("/other", "a") is None
    assert m.unmatched == {("/vivride/imu", "deck_a_imu_link"): 1, ("/other", "a"): 1}


def test_a_topic_of_its_own_takes_any_frame_id_unless_one_is_configured() -> None:
    m = InputMap(_sensors({"id": "a", "topic": "/deck_a/imu"},
                          {"id": "b", "topic": "deck_b/imu", "frame_id": "deck_b_link"},
                          {"id": "c"}), DEFAULTS, lambda t: resolve_topic(t, "/bridge_1"))
    assert m.route("/deck_a/imu", "deck_a_imu_link").id == "a"
    assert m.route("/bridge_1/deck_b/imu", "deck_b_link").id == "b"
    assert m.route("/bridge_1/deck_b/imu", "b") is None          # frame_id configured: must match
    assert m.route("/bridge_1/vivride/imu", "c").id == "c"
    assert m.route("/bridge_1/vivride/imu", "a") is None          # a reads its own topic only
    assert m.topics["/deck_a/imu"].type_name is None              # from the graph / recording


def test_shared_topics_need_distinct_frame_ids_and_one_type() -> None:
    with pytest.raises(ConfigError, match="both read topic /t with frame_id 'x'"):
        InputMap(_sensors({"id": "a", "topic": "/t", "frame_id": "x"},
                          {"id": "b", "topic": "/t", "frame_id": "x"}), DEFAULTS)
    with pytest.raises(ConfigError, match="two types"):
        InputMap(_sensors({"id": "a", "topic": "/t", "type": IMU},
                          {"id": "b", "topic": "/t", "type": ACCEL_STAMPED}), DEFAULTS)
    m = InputMap(_sensors({"id": "a", "topic": "/t"}, {"id": "b", "topic": "/t"}), DEFAULTS)
    assert m.route("/t", "a").id == "a" and m.route("/t", "zz") is None


@pytest.mark.parametrize(("item", "match"), [
    ({"type": "std_msgs/msg/String", "topic": "/t"}, "type: must be one of"),
    ({"type": ACCEL_STAMPED}, "needs the sensor's own `topic`"),
    ({"vertical_axis": "w"}, "vertical_axis: must be one of"),
    ({"vertical_sign": 2}, "vertical_sign: must be 1 or -1"),
    ({"topic": "/has space"}, "topic: must be a non-empty name"),
    ({"frame_id": ""}, "frame_id: must be a non-empty name"),
])
def test_bad_routing_keys_are_named(item: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        _sensors({"id": "a", **item})


def test_vertical_axis_must_be_delivered_and_legacy_type_names_are_accepted() -> None:
    with pytest.raises(ConfigError, match=r"vertical_axis: 'x' is not among the sensor's axes \['z'\]"):
        parse_sensors({"sensors": [{"id": "a", "x_m": 1, "axes": ["z"], "vertical_axis": "x"}]})
    (s,) = _sensors({"id": "a", "topic": "/t", "type": "sensor_msgs/Imu"})
    assert s.type == IMU


def _calm(vehicle: str, speeds: np.ndarray, f: float, amp: float) -> ComfortArrays:
    z = np.zeros_like(speeds)
    return ComfortArrays(z + 0.1, z, z, z + 100.0, tuple("not uncomfortable" for _ in speeds))


def test_vertical_axis_and_sign_pick_and_orient_the_upward_acceleration() -> None:
    """A sensor mounted on its side and upside down (up = -x) sees the same motion as an upright one."""
    sensors = _sensors({"id": "up", "topic": "/up"},
                       {"id": "side", "topic": "/side", "vertical_axis": "x", "vertical_sign": -1})
    p = Pipeline(sensors, _calm, inputs=InputMap(sensors, DEFAULTS))
    fs, f, amp = 20.0, 0.4, 0.1
    t = np.arange(0, 100, 1 / fs)
    up = -((2 * np.pi * f) ** 2) * amp * np.sin(2 * np.pi * f * t)
    for k in range(t.size):
        p.ingest_vector("/up", "imu_up_link", t[k], 0.01, 0.02, 9.80665 + up[k])
        p.ingest_vector("/side", "imu_side_link", t[k], -(9.80665 + up[k]), 0.03, 0.0)
    out = p.step(100.0)
    amps = {sid: a for tr in out.tracks for sid, a in zip(tr.sensor_ids, tr.sensor_amplitude_m)}
    assert amps["up"] == pytest.approx(amp, rel=0.03)
    assert amps["side"] == pytest.approx(amps["up"], rel=1e-6)  # same sign, same size
    assert out.estimator_values["input_messages"] == 2 * t.size
    assert out.estimator_values["samples"] == 2 * t.size


def test_data_that_matches_no_sensor_is_an_error_naming_what_was_seen() -> None:
    sensors = _sensors({"id": "deck_1"}, {"id": "deck_2"})
    p = Pipeline(sensors, _calm, inputs=InputMap(sensors, DEFAULTS))
    for k in range(300):
        p.ingest_vector("/vivride/imu", "deck_a_imu_link", 0.05 * k, 0.0, 0.0, 9.8)
    p.ingest_block("/vivride/acceleration", "deck_b_link", 0.0, 50.0, np.zeros(50), ["z"])
    out = p.step(15.0)
    assert out.estimator_level == "ERROR"
    msg = out.estimator_message
    for word in ("no configured sensor got data", "deck_a_imu_link", "deck_b_link", "/vivride/imu",
                 "deck_1, deck_2", "`topic` and `frame_id`"):
        assert word in msg, msg
    v = out.estimator_values
    assert (v["unmatched_messages"], v["unmatched_samples"], v["input_messages"]) == (301, 350, 0)
