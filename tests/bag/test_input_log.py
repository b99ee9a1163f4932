"""The node's input log: what it writes is read back by the independent rosbags reader, a write
fault stops the log (named) without raising, and a log not finished (node killed) is readable."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from vivride_ros.bag.input_log import InputLog, InputLogError
from vivride_ros.bag.qos import StoredQos
from vivride_ros.bag.mcap_io import read_messages

BEST_EFFORT = StoredQos(history=1, depth=100, reliability=2, durability=2)


def _imu_bytes(k: int) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.frame_id = "deck_1"
    m.header.stamp.sec = 1_700_000_000 + k
    m.linear_acceleration.z = 9.81 + 0.001 * k
    return serialize_message(m)


def test_written_messages_read_back_by_rosbags_in_arrival_order(tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    path = tmp_path / "in.mcap"
    log = InputLog(path)
    log.add_topic("/deck_1/imu", "sensor_msgs/msg/Imu", BEST_EFFORT)
    datas = [_imu_bytes(k) for k in range(50)]
    for k, d in enumerate(datas):
        log.write("/deck_1/imu", d, 1_700_000_000.0 + 0.5 * (k // 2))  # equal receive times too
    log.close()
    log.close()  # idempotent
    with AnyReader([path]) as r:
        got = [(conn.topic, t, raw) for conn, t, raw in r.messages()]
    assert [g[2] for g in got] == datas
    assert [g[1] for g in got] == [int(round((1_700_000_000.0 + 0.5 * (k // 2)) * 1e9)) for k in range(50)]
    assert log.messages == 50 and log.fault == ""


def test_a_write_fault_stops_the_log_and_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    log = InputLog(tmp_path / "in.mcap")
    log.add_topic("/deck_1/imu", "sensor_msgs/msg/Imu", BEST_EFFORT)
    log.write("/deck_1/imu", _imu_bytes(0), 1.0e9)

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(log._writer, "write", full)
    log.write("/deck_1/imu", _imu_bytes(1), 1.0e9 + 1)  # must not raise
    assert not log.running and "No space left on device" in log.fault and "stopped" in log.fault
    log.write("/deck_1/imu", _imu_bytes(2), 1.0e9 + 2)  # ignored after the fault
    log.close()


def test_a_log_not_finished_keeps_what_was_flushed(tmp_path: Path) -> None:
    path = tmp_path / "in.mcap"
    log = InputLog(path, flush_period_s=0.0)  # flush after every message
    log.add_topic("/deck_1/imu", "sensor_msgs/msg/Imu", BEST_EFFORT)
    for k in range(10):
        log.write("/deck_1/imu", _imu_bytes(k), 1.0e9 + k)
    # the process dies here: no close (the file has no summary or footer)
    got = list(read_messages(path))
    assert len(got) == 10


@pytest.mark.parametrize("name, why", [("in.bag", "must be an .mcap file"),
                                       ("missing/in.mcap", "cannot be created")])
def test_a_log_that_cannot_be_made_names_the_file(tmp_path: Path, name: str, why: str) -> None:
    with pytest.raises(InputLogError, match=why) as info:
        InputLog(tmp_path / name)
    assert name in str(info.value)


def test_a_topic_whose_type_has_no_schema_stops_the_log_not_the_caller(tmp_path: Path) -> None:
    log = InputLog(tmp_path / "in.mcap")
    log.add_topic("/x", "no_such_pkg/msg/Nothing", BEST_EFFORT)  # must not raise
    assert not log.running and "no_such_pkg/msg/Nothing" in log.fault
    log.close()
