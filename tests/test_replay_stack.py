"""Replay of a driver-style sensor stack recorded by the independent rosbags library, in both
rosbag2 storages: one topic per sensor (Imu and AccelStamped), frame_ids unlike the ids.

Oracle: the truth sidecar of the synthetic recording (f = 0.328 Hz, A = 0.3 m while it holds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _sensor_stack import SENSORS_YAML, STACK, write_stack
from conftest import run, vivride_cmd
from vivride_ros.replay import NoAccelerometerData, NoSensorData, replay
from vivride_ros.scenarios.library import make_scenario
from vivride_ros.settings import load_node_yaml

T0 = 1_767_225_600.0


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("stack")
    res = make_scenario("imu_single_mode")  # 7 min, 20 Hz, gravity included; 0.3 m held 150-270 s
    bags = {s: d / f"stack_{s}" for s in ("mcap", "sqlite3")}
    for storage, path in bags.items():
        write_stack(path, res.t_s + T0, res.accel_ms2, storage)
    one = d / "one_topic"
    write_stack(one, res.t_s + T0, res.accel_ms2, "mcap", one_topic="/vivride/imu")
    sensors = d / "sensors.yaml"
    sensors.write_text(SENSORS_YAML)
    return {"bags": bags, "one_topic": one, "sensors": sensors, "truth": res.truth, "dir": d}


def _locked_errors(result, truth: dict, window_s: float) -> list[tuple[float, float]]:
    """(f error, A error), relative, at every step whose whole window saw the true 0.3 m hold."""
    tl = truth["viv"]["timeline"]
    tt = np.array([p["t_s"] for p in tl])
    aa = np.array([p["amplitude_m"] for p in tl])
    errs = []
    for out in result.outputs:
        t = out.time_s - T0
        held = aa[(tt > t - window_s) & (tt <= t)]
        if held.size == 0 or held.min() < 0.299 or out.dominant_index < 0:
            continue
        tr = out.tracks[out.dominant_index]
        errs.append((tr.frequency_hz / 0.328 - 1, tr.amplitude_m / 0.3 - 1))
    return errs


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_one_topic_per_sensor_replays_within_the_truth(stack: dict, storage: str) -> None:
    settings = load_node_yaml(None, {"sensors_file": str(stack["sensors"])})
    res = replay(stack["bags"][storage], settings)
    assert sorted(res.input_topics) == sorted(t for _s, t, *_ in STACK)
    assert res.messages == 4 * 8400
    errs = _locked_errors(res, stack["truth"], settings.tracker.window_s)
    assert len(errs) >= 5
    assert max(abs(f) for f, _ in errs) < 0.005  # f within 0.5 %
    assert max(abs(a) for _, a in errs) < 0.05   # A within 5 %
    assert "CLOSURE" in [c.level for c in res.changes]  # 0.3 m > 0.04 / 0.328 = 0.122 m
    values = res.outputs[-1].estimator_values
    assert values["input_messages"] == res.messages and values["unmatched_messages"] == 0


def test_an_upside_down_sensor_without_its_sign_is_named_and_left_out(stack: dict) -> None:
    """Without `vertical_sign: -1` deck_3 contradicts the mode shape: the shape check (issue 15)
    names it as sign-inverted on its diagnostic and leaves it out of the fit, so the amplitude
    stays right; with the sign given, nothing is reported."""
    wrong = stack["dir"] / "wrong_sign.yaml"
    wrong.write_text(SENSORS_YAML.replace(", vertical_sign: -1", ""))
    res = replay(stack["bags"]["mcap"], load_node_yaml(None, {"sensors_file": str(wrong)}))
    health = {h.sensor_id: h for h in res.outputs[-1].sensor_health}
    assert "sign inverted" in health["deck_3"].message and health["deck_3"].level == "ERROR"
    assert "'vertical_sign'" in health["deck_3"].message  # the key that is missing here
    assert all("sign inverted" not in h.message for sid, h in health.items() if sid != "deck_3")
    errs = _locked_errors(res, stack["truth"], 90.0)
    assert errs and max(abs(a) for _, a in errs) < 0.05
    right = replay(stack["bags"]["mcap"], load_node_yaml(None, {"sensors_file": str(stack["sensors"])}))
    assert all("sign inverted" not in h.message for h in right.outputs[-1].sensor_health)


def test_driver_frame_ids_on_the_default_topic_are_an_error_naming_them(stack: dict) -> None:
    """Regression: replay exited 0 with an empty --json while a 0.3 m VIV was in the data."""
    with pytest.raises(NoSensorData) as info:
        replay(stack["one_topic"], load_node_yaml())
    text = str(info.value)
    for word in ("no configured sensor got data", "/vivride/imu", "deck_1_imu_link", "d2_link",
                 "deck_1, deck_2, deck_3, deck_4", "`topic` and `frame_id`", "33600 message(s)"):
        assert word in text, text
    cli = run(vivride_cmd("replay", str(stack["one_topic"]), "--json"), timeout=120)
    assert cli.returncode == 2 and cli.stdout == "" and "Traceback" not in cli.stderr
    assert "deck_1_imu_link" in cli.stderr and "frame_id" in cli.stderr
    # Mapped with frame_id keys, the same recording gives the event.
    mapped = stack["dir"] / "frames.yaml"
    mapped.write_text("sensors:\n" + "".join(
        f"  - {{id: {sid}, x_m: {x}, axes: [z], frame_id: {frame}}}\n"
        for (sid, _t, frame, *_), x in zip(STACK, (330.0, 825.0, 1155.0, 1361.25))))
    ok = replay(stack["one_topic"], load_node_yaml(None, {"sensors_file": str(mapped)}))
    assert "CLOSURE" in [c.level for c in ok.changes]


def test_replay_reads_the_topics_the_node_subscribes_to_not_every_imu_topic(stack: dict) -> None:
    """Regression: replay read every Imu channel, so a bag that passed offline left the node deaf."""
    plain = stack["dir"] / "ids.yaml"
    plain.write_text("sensors:\n" + "".join(f"  - {{id: {f}, x_m: {x}, axes: [x, y, z]}}\n" for f, x in
                                            zip(("deck_1_imu_link", "d2_link", "deck_3_imu_link"),
                                                (330.0, 825.0, 1155.0))))
    settings = load_node_yaml(None, {"sensors_file": str(plain)})
    with pytest.raises(NoAccelerometerData, match="none of the sensors' input topics") as info:
        replay(stack["bags"]["sqlite3"], settings)
    assert "/deck_1/imu (sensor_msgs/msg/Imu)" in str(info.value)
    # --topics stands for remapping the node's default input topics.
    res = replay(stack["bags"]["sqlite3"], settings, topics=["/deck_1/imu", "/deck_2/imu"])
    assert sorted(res.input_topics) == ["/deck_1/imu", "/deck_2/imu"] and res.changes
