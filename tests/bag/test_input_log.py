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


def test_a_log_reads_in_arrival_order_and_keeps_where_the_node_had_no_receive_time(
        tmp_path: Path) -> None:
    """Issue 20: the node's clock going back (a re-play with --clock) makes the log times go
    back; a replay reads the log as written, not by log time (its channels say so), and a
    message the node received before its clock ran (receive time None: not judged) is read
    back with none, not with the wall clock the log time holds: replay restarts where the node
    did and nowhere else. Oracle: the receive times the test writes."""
    from vivride_ros.bag.mcap_io import list_channels
    from vivride_ros.bag.storage import read_batches
    from vivride_ros.replay import replay
    from vivride_ros.settings import load_node_yaml

    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu

    def imu(t_s: float) -> bytes:  # deck_1 at 20 Hz, stamped at its sample time
        m = Imu()
        m.header.frame_id = "deck_1"
        m.header.stamp.sec, m.header.stamp.nanosec = int(t_s), int(round((t_s % 1) * 1e9))
        m.linear_acceleration.z = 9.81
        return serialize_message(m)

    path = tmp_path / "in.mcap"
    log = InputLog(path)
    log.add_topic("/vivride/imu", "sensor_msgs/msg/Imu", BEST_EFFORT)
    t = [1_700_000_000.0 + 0.05 * k for k in range(400)]
    received = [None, None, *t[2:], *t]  # no sim time for the first two; then the re-play
    for k, r in enumerate(received):
        log.write("/vivride/imu", imu(t[k % 400]), r)
    log.close()
    assert all(c.arrival_order for c in list_channels(path))
    got = [m for b in read_batches(path, file_order=True)
           for m in (b.messages() if hasattr(b, "messages") else [b])]
    assert [m.publish_time_ns == 0 for m in got] == [r is None for r in received]
    assert [m.log_time_ns for m in got][2:] == [int(round(r * 1e9)) for r in received[2:]]
    assert sorted(m.log_time_ns for m in read_messages(path)) == [m.log_time_ns for m in
                                                                   read_messages(path)]
    res = replay(path, load_node_yaml())
    assert res.outputs[-1].estimator_values["clock_jumps"] == 1  # at the re-play, not before
    assert res.rejected == {}  # the first two are not judged (stamps of 2023, the wall clock now)
