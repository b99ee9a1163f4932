"""The generated vivride_msgs import, round-trip through CDR, and cross DDS between processes."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, run, vivride_cmd

PEER = Path(__file__).with_name("_dds_peer.py")


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_every_message_round_trips_through_cdr(ros_env: None) -> None:
    from rclpy.serialization import deserialize_message, serialize_message
    from vivride_msgs import msg as vm

    block = vm.AccelerationBlock()
    block.header.frame_id = "S3"
    block.header.stamp.sec = 1_700_000_000
    block.header.stamp.nanosec = 500_000_000
    block.sample_rate_hz = 100.0
    block.sequence = 42
    block.axis_names = ["x", "y", "z"]
    block.samples = [0.1 * i for i in range(300)]
    out = deserialize_message(serialize_message(block), vm.AccelerationBlock)
    assert out.header.frame_id == "S3" and out.header.stamp.nanosec == 500_000_000
    assert out.sequence == 42 and list(out.axis_names) == ["x", "y", "z"]
    assert list(out.samples) == [0.1 * i for i in range(300)]

    adv = vm.Advisory(level=vm.Advisory.CLOSURE, level_name="CLOSURE", reason="A > 0.04/f",
                      min_speed_kmh=math.nan, max_speed_kmh=math.nan, amplitude_m=0.3)
    adv.vehicle_limits = [vm.VehicleLimit(vehicle="sedan", allowed=False)]
    out = deserialize_message(serialize_message(adv), vm.Advisory)
    assert out.level == vm.Advisory.CLOSURE and math.isnan(out.min_speed_kmh)
    assert out.vehicle_limits[0].vehicle == "sedan" and out.amplitude_m == 0.3

    state = vm.VivState(bridge="b", is_viv=True, dominant_index=0)
    state.modes = [vm.VivMode(track_id=1, state=vm.VivMode.LOCKED, frequency_hz=0.328,
                              sensor_ids=["a", "b"], sensor_amplitude_m=[0.1, 0.2])]
    out = deserialize_message(serialize_message(state), vm.VivState)
    assert out.modes[0].state == 2 and list(out.modes[0].sensor_amplitude_m) == [0.1, 0.2]

    est = vm.ComfortEstimate(method="table", road_class="A")
    est.entries = [vm.VehicleComfort(vehicle="sedan", speed_kmh=80.0, ovtv=0.31, msi_percent=1.5)]
    out = deserialize_message(serialize_message(est), vm.ComfortEstimate)
    assert out.entries[0].speed_kmh == 80.0 and out.entries[0].msi_percent == 1.5


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_state_and_level_constants_are_distinct(ros_env: None) -> None:
    from vivride_msgs import msg as vm

    assert [vm.VivMode.QUIET, vm.VivMode.ONSET, vm.VivMode.LOCKED, vm.VivMode.DECAYING] == [0, 1, 2, 3]
    assert [vm.Advisory.NORMAL, vm.Advisory.SPEED_LIMIT, vm.Advisory.CLOSURE] == [0, 1, 2]


def test_publisher_and_subscriber_processes_exchange_every_message(ros_env: None) -> None:
    sub = subprocess.Popen([sys.executable, str(PEER), "sub", "30"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        pub = run([sys.executable, str(PEER), "pub", "30"], timeout=60)
        assert pub.returncode == 0, pub.stderr
        out, err = sub.communicate(timeout=40)
    finally:
        if sub.poll() is None:
            sub.kill()
    assert sub.returncode == 0, err
    lines = dict(line.split(" ", 1) for line in out.splitlines())
    assert set(lines) == {"AccelerationBlock", "VivMode", "VivState", "VehicleComfort",
                          "ComfortEstimate", "VehicleLimit", "Advisory"}
    assert "samples=[0.125, -0.25, 0.5]" in lines["AccelerationBlock"]
    assert "reason='test'" in lines["Advisory"] and "level=1" in lines["Advisory"]
    assert "frequency_hz=0.381" in lines["VivState"]


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_console_script_runs_from_a_fresh_shell_without_sourcing(tmp_path: Path) -> None:
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    res = run(vivride_cmd("--version"), env=env, cwd=tmp_path, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("vivride ")
    # The generated messages must import through the same console-script interpreter.
    probe = run([str(ROOT / ".venv" / "bin" / "python"), "-c",
                 "from vivride_ros.ros.env import ensure_ros_environment as e; e();"
                 "import rclpy; from vivride_msgs.msg import Advisory;"
                 "from rclpy.serialization import serialize_message as s; print(len(s(Advisory())))"],
                env=env, cwd=tmp_path, timeout=60)
    assert probe.returncode == 0, probe.stderr
    assert int(probe.stdout.strip()) > 0
