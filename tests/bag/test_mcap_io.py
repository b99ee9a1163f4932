"""MCAP reading and writing: rosbag2-written fixtures, round trips checked by independent decoders
(mcap's own reader + mcap_ros2's DecoderFactory for what we write, rclpy for what we read), and
salvage of cut, unfinished and damaged files."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag.qos import StoredQos, adapt_offers, dump_profiles, parse_profiles

FIXTURES = (
    "rosbag2_py_test_resources_mcap_talker_talker.mcap",
    "rosbag2_tests_resources_mcap_cdr_test_cdr_test_0.mcap",
    "rosbag2_cpp_test_rosbag2_cpp_bags_only_topics.mcap",
    "rosbag2_cpp_test_rosbag2_cpp_bags_topics_and_services.mcap",
    "rosbag2_transport_test_resources_mcap_test_bag_for_seek_test_bag_for_seek_0.mcap",
)


def _mcap_reference(path: Path) -> tuple[object, list[tuple[str, int, int, bytes]]]:
    """Summary and (topic, log, publish, data) of every message per mcap's own reader."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        msgs = [(ch.topic, m.log_time, m.publish_time, bytes(m.data))
                for _, ch, m in reader.iter_messages(log_time_order=True)]
    return summary, msgs


# ------------------------------------------------------------------------------------------
# rosbag2-written files


@pytest.mark.parametrize("name", FIXTURES)
def test_rosbag2_files_open_and_match_mcaps_reader(shared_data: Path, name: str) -> None:
    path = shared_data / "rosbag2" / name
    summary, ref = _mcap_reference(path)
    channels = mi.list_channels(path)
    assert {c.topic for c in channels} == {ch.topic for ch in summary.channels.values()}
    counts = summary.statistics.channel_message_counts
    for c in channels:
        cid = next(i for i, ch in summary.channels.items() if ch.topic == c.topic)
        assert c.message_count == counts.get(cid, 0), c.topic
        assert c.encoding == "cdr" and c.supported and "/msg/" in c.type_name or "/srv/" in c.type_name
    report = mi.ReadReport()
    got = list(mi.read_messages(path, report=report))
    assert report.messages == len(got) == summary.statistics.message_count
    assert not report.truncated and report.error is None and report.skipped_channels == {}
    assert [(m.topic, m.log_time_ns, m.publish_time_ns, m.data) for m in got] == ref
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)


def test_legacy_type_name_is_normalised(shared_data: Path) -> None:
    path = shared_data / "rosbag2" / FIXTURES[4]
    (ch,) = mi.list_channels(path)
    assert ch.type_name == "test_msgs/msg/BasicTypes"  # stored as test_msgs/BasicTypes
    assert {m.type_name for m in mi.read_messages(path)} == {"test_msgs/msg/BasicTypes"}
    assert mi.normalize_type_name("sensor_msgs/Imu") == "sensor_msgs/msg/Imu"
    assert mi.normalize_type_name("sensor_msgs/msg/Imu") == "sensor_msgs/msg/Imu"
    assert mi.normalize_type_name("a/srv/B_Event") == "a/srv/B_Event"


def test_service_event_channels_are_listed_and_read(shared_data: Path) -> None:
    path = shared_data / "rosbag2" / FIXTURES[3]
    chans = {c.topic: c for c in mi.list_channels(path)}
    assert chans["/add_two_ints/_service_event"].type_name == "example_interfaces/srv/AddTwoInts_Event"
    assert chans["/add_two_ints/_service_event"].message_count == 6
    events = list(mi.read_messages(path, topics=["/add_two_ints/_service_event"]))
    assert len(events) == 6 and all(m.data[:2] == b"\x00\x01" for m in events)


def test_fixture_messages_decode_with_rclpy_and_mcap_ros2_alike(ros_env: None, shared_data: Path
                                                               ) -> None:
    from mcap_ros2.decoder import DecoderFactory
    from mcap.records import Schema

    path = shared_data / "rosbag2" / FIXTURES[0]
    summary, _ = _mcap_reference(path)
    schemas = {s.name: s for s in summary.schemas.values()}
    factory = DecoderFactory()
    texts = []
    for m in mi.read_messages(path, topics=["/topic", "/rosout"]):
        ours = mi.deserialize(m)
        schema: Schema = schemas[m.type_name]
        other = factory.decoder_for("cdr", schema)(m.data)
        if m.topic == "/topic":
            assert ours.data == other.data
            texts.append(ours.data)
        else:
            assert (ours.msg, ours.name, ours.level) == (other.msg, other.name, other.level)
            assert ours.stamp.sec == other.stamp.sec
    assert len(texts) == 10 and texts[0] == "Hello, world! 0"


# ------------------------------------------------------------------------------------------
# Writing: rosbag2-compatible, decoded by mcap_ros2


def _block(frame: str, seq: int, axes: list[str], n: int) -> object:
    from vivride_msgs.msg import AccelerationBlock

    b = AccelerationBlock()
    b.header.frame_id = frame
    b.header.stamp.sec = 1_700_000_000 + seq
    b.header.stamp.nanosec = 123_456_789
    b.sample_rate_hz = 100.0
    b.sequence = seq
    b.axis_names = axes
    b.samples = [0.001 * (seq + 1) * (i + 1) * (-1) ** i for i in range(n * len(axes))]
    return b


def _imu(frame: str, k: int) -> object:
    from sensor_msgs.msg import Imu

    m = Imu()
    m.header.frame_id = frame
    m.header.stamp.sec = 1_700_000_000
    m.header.stamp.nanosec = 10_000_000 * (k % 100)
    m.linear_acceleration.x = 0.01 * k
    m.linear_acceleration.y = -0.02 * k
    m.linear_acceleration.z = 9.80665 + 0.001 * k
    m.orientation_covariance = np.full(9, -1.0)
    m.linear_acceleration_covariance = np.arange(9, dtype=float)
    return m


def test_written_file_is_rosbag2_shaped_and_decodes_independently(ros_env: None, tmp_path: Path
                                                                 ) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from std_msgs.msg import String
    from vivride_msgs.msg import Advisory, VehicleLimit

    path = tmp_path / "out.mcap"
    adv = Advisory(level=Advisory.SPEED_LIMIT, level_name="SPEED_LIMIT", reason="MSI",
                   min_speed_kmh=40.0, max_speed_kmh=80.0, bridge="b")
    adv.vehicle_limits = [VehicleLimit(vehicle="sedan", allowed=True, min_speed_kmh=40.0,
                                       max_speed_kmh=math.nan)]
    qos = dump_profiles([StoredQos(history=1, depth=1, reliability=1, durability=1)])
    with mi.BagWriter(path) as w:
        w.add_topic("/vivride/advisory", "vivride_msgs/msg/Advisory", qos=qos)
        for k in range(5):
            w.write_message("/deck/accel", _block("S1", k, ["x", "y", "z"], 10), 1_000 + 10 * k)
            w.write_message("/deck/imu", _imu("IMU_7", k), 1_001 + 10 * k)
        w.write_message("/vivride/advisory", adv, 2_000)
        w.write_message("/chatter", String(data="hello"), 2_001)
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 12
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        for ch in summary.channels.values():
            assert ch.metadata["topic_type_hash"].startswith("RIHS01_")
            assert parse_profiles(ch.metadata["offered_qos_profiles"])
        by_topic = {c.topic: c for c in summary.channels.values()}
        assert parse_profiles(by_topic["/vivride/advisory"].metadata["offered_qos_profiles"])[0] \
            == StoredQos(history=1, depth=1, reliability=1, durability=1)
        schema = summary.schemas[by_topic["/deck/imu"].schema_id]
        text = schema.data.decode()
        assert text.startswith("# This is a message to hold data from an IMU")
        for dep in ("std_msgs/Header", "geometry_msgs/Quaternion", "geometry_msgs/Vector3",
                    "builtin_interfaces/Time"):
            assert f"{'=' * 80}\nMSG: {dep}\n" in text
        (meta,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        info = yaml.safe_load(meta.metadata["serialized_metadata"])
        assert info["message_count"] == 12 and info["storage_identifier"] == "mcap"
        assert {t["topic_metadata"]["name"]: t["message_count"]
                for t in info["topics_with_message_count"]} == {
            "/deck/accel": 5, "/deck/imu": 5, "/vivride/advisory": 1, "/chatter": 1}
        decoded = [(ch.topic, m.log_time, d) for _, ch, m, d in reader.iter_decoded_messages()]
    assert [t for t, _, _ in decoded][:2] == ["/deck/accel", "/deck/imu"]
    blocks = [d for t, _, d in decoded if t == "/deck/accel"]
    assert blocks[3].header.frame_id == "S1" and blocks[3].sequence == 3
    assert blocks[3].header.stamp.nanosec == 123_456_789 and blocks[3].axis_names == ["x", "y", "z"]
    assert list(blocks[3].samples) == list(_block("S1", 3, ["x", "y", "z"], 10).samples)
    imus = [d for t, _, d in decoded if t == "/deck/imu"]
    assert imus[4].linear_acceleration.z == 9.80665 + 0.004
    assert list(imus[4].linear_acceleration_covariance) == list(range(9))
    assert list(imus[4].orientation_covariance) == [-1.0] * 9
    (a,) = [d for t, _, d in decoded if t == "/vivride/advisory"]
    assert a.level == 1 and a.reason == "MSI" and a.vehicle_limits[0].vehicle == "sedan"
    assert math.isnan(a.vehicle_limits[0].max_speed_kmh)
    assert [d for t, _, d in decoded if t == "/chatter"][0].data == "hello"


def test_written_messages_read_back_equal_through_rclpy(ros_env: None, tmp_path: Path) -> None:
    path = tmp_path / "rt.mcap"
    sent = [_block(f"S{k % 3}", k, ["z"], 10) for k in range(30)]
    with mi.BagWriter(path, compression="lz4") as w:
        for k, b in enumerate(sent):
            w.write_message("/a", b, 5_000_000 + k, publish_time_ns=7 + k)
    got = list(mi.read_messages(path))
    assert [m.log_time_ns for m in got] == [5_000_000 + k for k in range(30)]
    assert [m.publish_time_ns for m in got] == [7 + k for k in range(30)]
    for m, b in zip(got, sent):
        out = mi.deserialize(m)
        assert out.header.frame_id == b.header.frame_id and out.sequence == b.sequence
        assert list(out.samples) == list(b.samples)
    (info,) = mi.list_channels(path)
    assert (info.topic, info.type_name, info.message_count) == ("/a", mi.ACCELERATION_BLOCK, 30)
    assert info.type_hash == mi.type_hash(mi.ACCELERATION_BLOCK)


def test_writer_refuses_bad_use(ros_env: None, tmp_path: Path) -> None:
    w = mi.BagWriter(tmp_path / "bad.mcap", compression="none")
    with pytest.raises(ValueError, match="not added"):
        w.write("/x", b"\x00\x01\x00\x00", 1)
    w.add_topic("/x", "std_msgs/String")
    w.add_topic("/x", "std_msgs/msg/String")  # same type again: fine
    with pytest.raises(ValueError, match="already added as std_msgs/msg/String"):
        w.add_topic("/x", "sensor_msgs/msg/Imu")
    with pytest.raises(ValueError, match="not CDR"):
        w.write("/x", b"hi", 1)
    with pytest.raises(mi.UnknownTypeError, match="no_such_pkg"):
        w.add_topic("/y", "no_such_pkg/msg/Thing")
    w.close()
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write("/x", b"\x00\x01\x00\x00", 1)
    with pytest.raises(ValueError, match="compression"):
        mi.BagWriter(tmp_path / "c.mcap", compression="gzip")
    assert len(list(mi.read_messages(tmp_path / "bad.mcap"))) == 0


def test_schema_text_matches_rosbag2s_for_the_same_definitions(shared_data: Path) -> None:
    summary, _ = _mcap_reference(shared_data / "rosbag2" / FIXTURES[2])
    stored = next(s for s in summary.schemas.values() if s.name == "rcl_interfaces/msg/Log")
    ours = mi.schema_text("rcl_interfaces/msg/Log")
    # Same layout; only builtin_interfaces/Time's comments changed between the two ROS releases.
    strip = [ln for ln in ours.splitlines() if not ln.startswith("#")]
    assert strip == [ln for ln in stored.data.decode().splitlines() if not ln.startswith("#")]


def test_qos_profiles_round_trip_in_rosbag2_form(shared_data: Path) -> None:
    summary, _ = _mcap_reference(shared_data / "rosbag2" / FIXTURES[2])
    text = next(c for c in summary.channels.values() if c.topic == "/rosout").metadata[
        "offered_qos_profiles"]
    (p,) = parse_profiles(text)
    assert (p.reliability, p.durability, p.lifespan_ns) == (1, 1, 10_000_000_000)
    assert dump_profiles([p]) == text
    assert parse_profiles("") == [] and parse_profiles("{not: [yaml") == []
    mixed = [StoredQos(reliability=1, durability=1), StoredQos(reliability=2, durability=1)]
    assert (adapt_offers(mixed).reliability, adapt_offers(mixed).durability) == (2, 1)
    assert adapt_offers([]).depth == 100


# ------------------------------------------------------------------------------------------
# Fast decoders against rclpy


def test_fast_block_decoder_equals_rclpy(ros_env: None) -> None:
    from rclpy.serialization import serialize_message

    for frame in ["A", "S1", "S12", "S123", "sensor_4567", "x" * 9]:
        for axes, n in ([["z"], 10], [["x", "y", "z"], 7], [["zz"], 0], [[], 0]):
            b = _block(frame, 3, axes, n)
            f = mi.decode_acceleration_block(serialize_message(b))
            assert f.frame_id == frame and f.sequence == 3 and f.sample_rate_hz == 100.0
            assert f.stamp_ns == 1_700_000_003_123_456_789 and f.axis_names == tuple(axes)
            assert f.samples.shape == (n, len(axes))
            assert f.samples.ravel().tolist() == list(b.samples)


def test_fast_imu_decoders_equal_rclpy(ros_env: None) -> None:
    from rclpy.serialization import serialize_message

    msgs = [_imu(name, k) for k, name in enumerate(["I", "IMU1", "IMU_12", "deck/imu_000"] * 3)]
    datas = [serialize_message(m) for m in msgs]
    batch = mi.decode_imu_batch(datas)
    for i, (m, d) in enumerate(zip(msgs, datas)):
        one = mi.decode_imu(d)
        want = (m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z)
        assert one.frame_id == m.header.frame_id == batch.frame_ids[i]
        assert one.stamp_ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == batch.stamp_ns[i]
        assert (one.ax, one.ay, one.az) == want == tuple(batch.accel[i])
    assert mi.decode_imu_batch([]).accel.shape == (0, 3)


def test_fast_decoders_name_malformed_bytes(ros_env: None) -> None:
    from rclpy.serialization import serialize_message

    block = serialize_message(_block("S1", 1, ["z"], 10))
    imu = serialize_message(_imu("S1", 1))
    with pytest.raises(mi.CdrError, match="overrun"):
        mi.decode_acceleration_block(block[:-8])
    with pytest.raises(mi.CdrError, match="encapsulation"):
        mi.decode_acceleration_block(b"{}")
    with pytest.raises(mi.CdrError, match="expected 316"):
        mi.decode_imu(imu + b"\x00" * 8)
    with pytest.raises(mi.CdrError, match="Imu message 1"):
        mi.decode_imu_batch([imu, imu[:-8], imu])
    with pytest.raises(mi.CdrError, match="not a multiple"):
        mi.decode_acceleration_block(serialize_message(_bad_block()))


def _bad_block() -> object:
    b = _block("S1", 1, ["x", "y"], 2)
    b.samples = [1.0, 2.0, 3.0]
    return b


# ------------------------------------------------------------------------------------------
# Cut, unfinished, damaged and foreign files


def _many_chunks(ros_env: None, path: Path, n: int = 600) -> list[mi.BagMessage]:
    from rclpy.serialization import serialize_message

    with mi.BagWriter(path, chunk_size=8 * 1024) as w:
        w.add_topic("/deck/accel", mi.ACCELERATION_BLOCK)
        w.add_topic("/deck/imu", mi.IMU)
        for k in range(n):
            w.write("/deck/accel", serialize_message(_block(f"S{k % 4}", k, ["z"], 10)), 10 * k)
            w.write("/deck/imu", serialize_message(_imu("I1", k)), 10 * k + 5)
    return list(mi.read_messages(path))


def test_a_truncated_file_yields_every_complete_message_before_the_cut(ros_env: None,
                                                                       tmp_path: Path) -> None:
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk

    full_path = tmp_path / "full.mcap"
    full = _many_chunks(ros_env, full_path)
    data = full_path.read_bytes()
    with open(full_path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
        per_chunk = []
        for c in chunks:  # messages per chunk, parsed by mcap's own code
            fh.seek(c.chunk_start_offset + 9)
            records = breakup_chunk(Chunk.read(ReadDataStream(fh)))
            per_chunk.append(sum(isinstance(r, Message) for r in records))
    assert len(chunks) > 10 and sum(per_chunk) == len(full)
    for frac in (0.999, 0.71, 0.5, 0.23, 0.02):
        cut = int(len(data) * frac)
        part = tmp_path / f"cut_{frac}.mcap"
        part.write_bytes(data[:cut])
        report = mi.ReadReport()
        got = list(mi.read_messages(part, report=report))
        complete_before = sum(n for c, n in zip(chunks, per_chunk)
                              if c.chunk_start_offset + c.chunk_length <= cut)
        assert len(got) >= complete_before, frac
        assert [(m.topic, m.log_time_ns, m.data) for m in got] == \
            [(m.topic, m.log_time_ns, m.data) for m in full[:len(got)]]
        assert report.truncated and report.messages == len(got)
        assert f"{part}: truncated after {len(got)} messages at byte" in report.error
        assert f"recovered {len(got)} messages" in report.error
        counts = {c.topic: c.message_count for c in mi.list_channels(part, mi.ReadReport())}
        assert sum(counts.values()) == len(got)
    # Without a report a cut file still reads, with a warning that says what happened.
    with pytest.warns(mi.BagReadWarning, match="truncated"):
        assert len(list(mi.read_messages(tmp_path / "cut_0.5.mcap"))) > 0


def test_an_unfinished_file_of_a_crashed_writer_is_recovered(ros_env: None, tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    w = mi.BagWriter(path, chunk_size=4096)
    for k in range(200):
        w.write_message("/b", _block("S1", k, ["z"], 10), k)
    w.flush()  # what a killed recorder leaves after its last flush: chunks, no summary
    flushed = path.read_bytes()
    for k in range(200, 230):
        w.write_message("/b", _block("S1", k, ["z"], 10), k)
    w.close()
    (tmp_path / "crashed.mcap").write_bytes(flushed)
    report = mi.ReadReport()
    got = list(mi.read_messages(tmp_path / "crashed.mcap", report=report))
    assert report.truncated and "no summary" in report.error
    assert [mi.deserialize(m).sequence for m in got] == list(range(200))
    assert [mi.deserialize(m).sequence for m in mi.read_messages(path)] == list(range(230))


def test_a_damaged_chunk_is_reported_and_the_rest_is_read(ros_env: None, tmp_path: Path) -> None:
    from mcap.reader import make_reader

    path = tmp_path / "d.mcap"
    full = _many_chunks(ros_env, path, n=300)
    with open(path, "rb") as fh:
        victim = make_reader(fh).get_summary().chunk_indexes[2]
    data = bytearray(path.read_bytes())
    # The second half of the chunk overwritten. (64 bytes were flaky: rclpy leaves the CDR
    # alignment padding uninitialised, so the compressed bytes differ from run to run, and damage
    # that happens to leave every record sound is kept and reported, by design: README,
    # "Damaged and crafted recordings"; tests/hostile/test_file_damage.py checks that case.)
    mid = victim.chunk_start_offset + victim.chunk_length // 2
    end = victim.chunk_start_offset + victim.chunk_length
    data[mid: end] = b"\xff" * (end - mid)
    path.write_bytes(bytes(data))
    report = mi.ReadReport()
    got = list(mi.read_messages(path, report=report))
    assert len(full) - 200 < len(got) < len(full)
    assert f"chunk at byte {victim.chunk_start_offset} is damaged" in report.error
    assert not report.truncated
    assert set(m.data for m in got) <= set(m.data for m in full)


def test_out_of_order_log_times_come_out_sorted(ros_env: None, tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from std_msgs.msg import String

    path = tmp_path / "ooo.mcap"
    rng = np.random.default_rng(3)
    times = rng.permutation(2000) * 1000
    with mi.BagWriter(path, chunk_size=2048) as w:
        for k, t in enumerate(times):
            w.write_message(f"/t{k % 3}", String(data=f"m{k}"), int(t))
    got = list(mi.read_messages(path))
    assert [m.log_time_ns for m in got] == sorted(int(t) for t in times)
    with open(path, "rb") as fh:
        ref = [m.log_time for _, _, m in make_reader(fh).iter_messages(log_time_order=True)]
    assert [m.log_time_ns for m in got] == ref
    only = list(mi.read_messages(path, topics=["/t1"]))
    assert len(only) == len([k for k in range(2000) if k % 3 == 1])


def test_unknown_encodings_are_skipped_and_named(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "mixed.mcap"
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        js = w.register_schema("Thing", "jsonschema", b"{}")
        cjs = w.register_channel("/json", "json", js)
        ros = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        cros = w.register_channel("/str", "cdr", ros)
        proto = w.register_schema("pkg.Msg", "protobuf", b"")
        cproto = w.register_channel("/proto", "cdr", proto)
        for k in range(3):
            w.add_message(cjs, k, b"{}", k)
            w.add_message(cros, k, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", k)
            w.add_message(cproto, k, b"\x00\x01\x00\x00", k)
        w.finish()
    report = mi.ReadReport()
    got = list(mi.read_messages(path, report=report))
    assert [m.topic for m in got] == ["/str"] * 3
    assert "not CDR" in report.skipped_channels["/json"]
    assert "unknown schema encoding 'protobuf'" in report.skipped_channels["/proto"]
    chans = {c.topic: c for c in mi.list_channels(path)}
    assert not chans["/json"].supported and chans["/str"].supported


def test_files_that_are_not_recordings_raise_bag_read_error(tmp_path: Path) -> None:
    with pytest.raises(mi.BagReadError, match="missing.mcap: no such file"):
        mi.list_channels(tmp_path / "missing.mcap")
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(mi.BagReadError, match="empty.mcap: empty file"):
        list(mi.read_messages(tmp_path / "empty.mcap"))
    (tmp_path / "text.mcap").write_text("hello, not MCAP at all\n")
    with pytest.raises(mi.BagReadError, match="text.mcap: not an MCAP file"):
        mi.read_messages(tmp_path / "text.mcap")
    (tmp_path / "dir").mkdir()
    with pytest.raises(mi.BagReadError, match="without any .mcap"):
        mi.list_channels(tmp_path / "dir")


def test_a_rosbag2_directory_with_one_file_opens(shared_data: Path, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes((shared_data / "rosbag2" / FIXTURES[0]).read_bytes())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(list(mi.read_messages(bag))) == 20


def test_a_split_rosbag2_directory_reads_in_its_listed_order(ros_env: None, tmp_path: Path
                                                             ) -> None:
    from std_msgs.msg import String

    bag = tmp_path / "split"
    bag.mkdir()
    for part in range(3):  # names that sort wrongly as text: _10 before _2
        with mi.BagWriter(bag / f"split_{[0, 2, 10][part]}.mcap") as w:
            for k in range(5):
                w.write_message("/s", String(data=f"{part}.{k}"), 100 * part + k)
    got = [mi.deserialize(m).data for m in mi.read_messages(bag)]
    assert got == [f"{p}.{k}" for p in range(3) for k in range(5)]
    assert [(c.topic, c.message_count) for c in mi.list_channels(bag)] == [("/s", 15)]
    (bag / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "relative_file_paths": ["split_10.mcap", "split_0.mcap"]}}))
    assert [mi.deserialize(m).data for m in mi.read_messages(bag)][:2] == ["2.0", "2.1"]
    assert mi.bag_files(bag) == [bag / "split_10.mcap", bag / "split_0.mcap"]
    (bag / "split_0.mcap").unlink()
    with pytest.raises(mi.BagReadError, match="split_0.mcap: no such file"):
        mi.read_messages(bag)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_damaged_bytes_anywhere_never_crash_a_read(ros_env: None, tmp_path: Path,
                                                   compression: str) -> None:
    import random

    from std_msgs.msg import String

    path = tmp_path / "src.mcap"
    with mi.BagWriter(path, chunk_size=1024, compression=compression) as w:
        for k in range(300):
            w.write_message(f"/t{k % 3}", String(data="x" * (k % 40)), 1000 * k)
    src = path.read_bytes()
    rng = random.Random(7)
    bad = tmp_path / "bad.mcap"
    for trial in range(150):
        data = bytearray(src)
        at = rng.randrange(8, len(data))
        if trial % 3 == 0:
            data[at] ^= 1 << rng.randrange(8)  # a bit flip
        elif trial % 3 == 1:
            data[at: at + 8] = rng.randbytes(8)  # a smashed length or offset
        else:
            del data[at: at + rng.randint(1, 40)]  # lost bytes
        bad.write_bytes(bytes(data))
        report = mi.ReadReport()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # with a report, faults go there, not to warnings
            got = list(mi.read_messages(bad, report=report))
            mi.list_channels(bad, mi.ReadReport())
        assert report.messages == len(got) <= 300


def test_read_batches_gives_the_messages_read_messages_gives(tmp_path: Path) -> None:
    """``read_batches`` (the replay's reader: a chunk of one channel's messages of one length in
    log-time order as arrays) yields the same messages in the same order, with the same report,
    as ``read_messages``: uniform chunks (as batches), chunks that overlap in log time (merged
    with their neighbours message by message), unsorted and mixed chunks, a topic filter, and a
    damaged chunk."""
    from mcap.writer import CompressionType, Writer

    def cdr(k: int, width: int) -> bytes:
        text = f"{k:0{width}d}".encode()
        return b"\x00\x01\x00\x00" + (len(text) + 1).to_bytes(4, "little") + text + b"\x00"

    def write(path: Path, rows: list[tuple[str, int, bytes]], chunk: int = 1500) -> None:
        with open(path, "wb") as fh:
            w = Writer(fh, chunk_size=chunk, compression=CompressionType.ZSTD)
            w.start(profile="ros2", library="test")
            sc = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
            chans = {t: w.register_channel(t, "cdr", sc) for t in dict.fromkeys(r[0] for r in rows)}
            for seq, (topic, t, data) in enumerate(rows):
                w.add_message(chans[topic], t, data, t, sequence=seq)
            w.finish()

    rng = np.random.default_rng(5)
    files = {
        "uniform": [("/a", 1000 * k, cdr(k, 6)) for k in range(600)],
        # each chunk of ~60 messages starts 20 messages before the previous one ends
        "overlapping": [("/a", 1000 * (k - 20 * (k // 60)) + 7 * (k // 60), cdr(k, 6))
                        for k in range(600)],
        "unsorted": [("/a", int(t), cdr(k, 6)) for k, t in enumerate(rng.permutation(600) * 1000)],
        "mixed": [("/a" if k % 3 else "/b", 1000 * k, cdr(k, 6 + (k % 5 == 0))) for k in range(600)],
    }
    for name, rows in files.items():
        write(tmp_path / f"{name}.mcap", rows)
    damaged = bytearray((tmp_path / "uniform.mcap").read_bytes())
    damaged[3000: 3040] = b"\xff" * 40  # inside the second chunk
    (tmp_path / "damaged.mcap").write_bytes(bytes(damaged))
    batched: dict[str, int] = {}
    for name in [*files, "damaged"]:
        for topics in (None, ["/a"]):
            path = tmp_path / f"{name}.mcap"
            ra, rb = mi.ReadReport(), mi.ReadReport()
            want = list(mi.read_messages(path, topics=topics, report=ra))
            got: list[mi.BagMessage] = []
            for item in mi.read_batches(path, topics=topics, report=rb):
                if isinstance(item, mi.MessageBatch):
                    batched[name] = batched.get(name, 0) + 1
                    assert item.data.shape == (len(item.log_time_ns), len(want[0].data))
                    got.extend(item.messages())
                else:
                    got.append(item)
            assert got == want, (name, topics)
            assert ra == rb and (name != "damaged" or "is damaged" in ra.error)
            assert len(want) == len([r for r in files.get(name, files["uniform"])
                                     if topics is None or r[0] in topics]) or name == "damaged"
    assert batched["uniform"] > 1 and batched["overlapping"] > 1 and batched["damaged"] > 1
    assert "unsorted" not in batched and "mixed" not in batched


def test_a_source_closed_while_a_view_into_its_map_lives_does_not_raise(shared_data: Path) -> None:
    """A reader stopped early (a catalogue slice ends) closes its file while the caller still
    holds the last message, which may be a view into the map: that close raised BufferError in a
    catalogue worker ("cannot close exported pointers exist") and failed the whole task."""
    path = next(iter(sorted(shared_data.glob("**/*.mcap"))))
    src = mi._Source(path)
    view = np.frombuffer(src.buf, dtype=np.uint8, count=8)  # what a zero-copy batch holds
    src.close()
    assert bytes(view[:len(mi.ms.MAGIC)]) == mi.ms.MAGIC  # the view still reads the file
    del view
    src.close()  # now it unmaps
    assert src.buf.closed
