"""The live node with anemometers over DDS (issue 25): player -> node -> subscriber of vivride/wind.

A 3-minute `vivride synth wind_lockin` recording (wind 7.6 -> 8.2 m/s from 278 deg: inside V8's
window of config/lockin.yaml throughout) is played at 40x with /clock into a sim-time node (its
180 s take the node about 0.6 s of work offline: it keeps up with 40x); one
anemometer's type is configured (Vector3Stamped), the other's (TwistStamped) comes from the graph.
Oracles: the truth sidecar's wind, and the offline replay of what the node received (its input
log), which must give the wind the node published, update for update.
"""

from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from conftest import ROOT, run, stop, vivride_cmd


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from vivride_msgs.msg import WindState

    from vivride_ros.ros.node import OUTPUT_QOS
    from vivride_ros.scenarios.library import make_scenario
    from vivride_ros.scenarios.writer import write_scenario, write_sensors_file

    d = tmp_path_factory.mktemp("wind_live")
    res = make_scenario("wind_lockin", quiet_s=0.0, speed_start_mps=7.6, speed_end_mps=8.2,
                        ramp_s=150.0, end_s=30.0, peak_amplitude_m=0.02, fs_hz=5.0,
                        wind_fs_hz=5.0, extra={"traffic": None})
    bag = d / "wind.mcap"
    write_scenario(res, bag, block_s=1.0)
    sensors = write_sensors_file(res, d / "sensors.yaml")
    text = sensors.read_text().replace("type: geometry_msgs/msg/TwistStamped, ", "")
    sensors.write_text(text)  # anemo_east: its type from the graph
    node_input = d / "node_input.mcap"
    node = subprocess.Popen(vivride_cmd(
        "node", "--ros-args", "-p", "use_sim_time:=true", "-p", f"sensors_file:={sensors}",
        "-p", f"lockin_file:={ROOT / 'config' / 'lockin.yaml'}",
        "-p", f"input_record_file:={node_input}",
        # at 40x a callback 0.125 s late makes stamps 5 s (the default tolerance) ahead of the
        # node's sim clock: a wide tolerance keeps them (the lag is not what is judged here;
        # the oracle is what the node received anyway), as tests/ros/test_clock_jump_e2e.py does
        "-p", "stamp_future_tolerance_s:=30.0"), stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    got: list[Any] = []
    sub_node = rclpy.create_node("wind_listener", context=ctx)
    sub_node.create_subscription(WindState, "/vivride/wind", got.append, OUTPUT_QOS)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(sub_node)
    spin = threading.Thread(target=lambda: ex.spin(), daemon=True)
    spin.start()
    try:
        time.sleep(2.0)
        play = run(vivride_cmd("play", str(bag), "--clock", "--rate", "40",
                               "--wait-subscribers", "20", "--quiet"), timeout=120)
        time.sleep(2.0)
    finally:
        log = stop(node)
        ex.shutdown()
        sub_node.destroy_node()
        rclpy.shutdown(context=ctx)
    return {"play": play, "got": got, "node_rc": node.returncode, "node_log": log,
            "truth": res.truth, "sensors": sensors, "input": node_input}


def test_the_node_publishes_the_wind_and_the_watch(live: dict[str, Any]) -> None:
    assert live["play"].returncode == 0, live["play"].stderr
    assert live["node_rc"] == 0, live["node_log"][-2000:]
    assert "anemometer /deck/anemo_east/wind: subscribed as geometry_msgs/msg/TwistStamped" \
        in live["node_log"]
    valid = [m for m in live["got"] if m.deck.valid]
    assert len(valid) >= 10, (len(live["got"]), live["node_log"][-2000:])
    for m in valid:
        assert [a.id for a in m.anemometers] == ["anemo_mid", "anemo_east"]
        assert 7.2 < m.deck.speed_mps < 8.6 and abs(m.deck.direction_deg - 278.0) < 5.0
        assert [w.bridge_mode_name for w in m.watches] == ["V8"]
        assert m.watches[0].text.startswith("V8 lock-in wind: ")
        assert m.watches[0].persistence_scale == pytest.approx(0.25)
    assert all(a.level == "OK" for a in valid[-1].anemometers)


def test_live_wind_is_what_the_replay_of_its_input_gives(live: dict[str, Any]) -> None:
    from vivride_ros.replay import replay
    from vivride_ros.ros.convert import time_s
    from vivride_ros.settings import load_node_yaml

    res = replay(live["input"], load_node_yaml(None, {
        "sensors_file": str(live["sensors"]), "lockin_file": str(ROOT / "config" / "lockin.yaml")}))
    offline = {round(o.wind.time_s, 6): o.wind for o in res.outputs if o.full_update and o.wind}
    matched = 0
    for m in live["got"]:
        w = offline.get(round(time_s(m.header.stamp), 6))
        if w is None:
            continue
        matched += 1
        assert m.deck.speed_mps == w.deck.speed_mps or (not m.deck.valid and not w.deck.valid)
        assert [x.bridge_mode_name for x in m.watches] == [x.window.mode for x in w.watches]
    assert matched >= 0.8 * len(live["got"]) > 0
