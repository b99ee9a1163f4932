"""Crafted and damaged recordings (issue 13, items 6, 9 and 10): bounded work and memory,
damage that costs only its neighbourhood, every fault reported, nothing imported by name.

Files are crafted record by record in craft.py from the MCAP specification; the independent
reader for the messages actually in them is the ``mcap`` package (or the crafting code)."""

from __future__ import annotations

import os
import random
import struct
import sys
import tracemalloc
import warnings
from pathlib import Path

import pytest
import yaml

import craft
from conftest import ROOT, run, vivride_cmd
from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag import mcap_scan as ms

BAG = ROOT / "bags" / "single_mode_lockin.mcap"


def _read(path: Path) -> tuple[list[mi.BagMessage], mi.ReadReport]:
    report = mi.ReadReport()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # faults go to the report
        got = list(mi.read_messages(path, report=report))
    return got, report


def test_crafted_cdr_decodes_with_rclpy(ros_env: None) -> None:
    """The corpus' hand-written CDR is what rclpy reads (so the crafted files mean what they say)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu
    from vivride_msgs.msg import AccelerationBlock

    b = deserialize_message(craft.block_cdr("deck_12", 1_767_225_600 * 10**9 + 5, 50.0,
                                            [1.0, 2.0, 3.0, 4.0], ("x", "z"), 7), AccelerationBlock)
    assert (b.header.frame_id, b.header.stamp.sec, b.header.stamp.nanosec) == ("deck_12", 1_767_225_600, 5)
    assert (b.sample_rate_hz, b.sequence, list(b.axis_names)) == (50.0, 7, ["x", "z"])
    assert list(b.samples) == [1.0, 2.0, 3.0, 4.0]
    m = deserialize_message(craft.imu_cdr("imu_3", 12 * 10**9 + 7, 9.81), Imu)
    assert (m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == ("imu_3", 12, 7)
    assert m.linear_acceleration.z == 9.81 and m.orientation_covariance[0] == -1.0


@pytest.mark.parametrize("cut", [False, True])
def test_a_zstd_bomb_costs_at_most_the_chunk_cap(tmp_path: Path, cut: bool) -> None:
    path = craft.zstd_bomb(tmp_path / "bomb.mcap", cut=cut)
    assert path.stat().st_size < 64 * 1024
    tracemalloc.start()
    try:
        got, report = _read(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert len(got) == 4  # the good chunk before the bomb
    assert report.error is not None and ("limit" in report.error or "declared" in report.error)
    assert peak < 3 * ms.MAX_CHUNK_BYTES  # was 1.1 GB (1 GiB of zeros, plus copies)
    assert report.truncated == cut


def test_repeated_chunk_index_entries_read_each_chunk_once(tmp_path: Path) -> None:
    path = craft.repeated_chunk_index(tmp_path / "dup.mcap", repeats=60, n_messages=200)
    got, report = _read(path)
    want = craft.block_stream(200)
    assert [(m.log_time_ns, m.data) for m in got] == want  # each message once, in order
    assert "more than once" in (report.error or "")


def test_a_file_cut_inside_its_trailing_magic_is_reported(tmp_path: Path) -> None:
    for cut in range(1, 9):
        path = craft.cut_magic(tmp_path / f"cut{cut}.mcap", cut)
        got, report = _read(path)
        assert len(got) == 8 and report.truncated, (cut, report)
        assert "trailing magic" in report.error or "footer" in report.error
    res = run(vivride_cmd("replay", str(tmp_path / "cut3.mcap"), "--quiet"), timeout=60)
    assert res.returncode == 1 and "trailing magic" in res.stderr, res.stderr


def test_a_fifo_or_device_is_refused_not_read(tmp_path: Path) -> None:
    fifo = tmp_path / "bag.mcap"
    os.mkfifo(fifo)
    res = run(vivride_cmd("replay", str(fifo)), timeout=60)  # used to block forever
    assert res.returncode == 2 and "FIFO, not a regular file" in res.stderr, res.stderr
    with pytest.raises(mi.BagReadError, match="a device"):
        mi.list_channels("/dev/zero")


def test_metadata_yaml_cannot_point_outside_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "real_0.mcap").write_bytes(BAG.read_bytes()[:100])
    for target in [str(BAG), "../outside.mcap", "sub/../../outside.mcap"]:
        (bag / "metadata.yaml").write_text(yaml.safe_dump(
            {"rosbag2_bagfile_information": {"relative_file_paths": [target]}}))
        with pytest.raises(mi.BagReadError, match="outside the bag directory"):
            mi.read_messages(bag)
    os.symlink(BAG, bag / "link.mcap")  # a symbolic link out of the directory is outside too
    (bag / "metadata.yaml").write_text(yaml.safe_dump(
        {"rosbag2_bagfile_information": {"relative_file_paths": ["link.mcap"]}}))
    with pytest.raises(mi.BagReadError, match="outside the bag directory"):
        mi.read_messages(bag)
    (bag / "metadata.yaml").write_text(f"rosbag2_bagfile_information: {craft.deep_list()}\n")
    with pytest.raises(mi.BagReadError, match="nesting deeper"):
        mi.read_messages(bag)


def test_a_schema_naming_a_python_module_imports_nothing(ros_env: None, tmp_path: Path) -> None:
    from vivride_ros.bag.player import playable_channels

    path = craft.weird_schema(tmp_path / "zen.mcap")
    sys.modules.pop("this", None)
    ok, skipped = playable_channels(path, None)
    assert ok == [] and "not a ROS interface registered" in skipped["/zen"]
    assert "this" not in sys.modules  # `this/x/Y` used to print the Zen of Python


def test_a_schema_name_that_is_no_type_name_is_refused_briefly(ros_env: None, tmp_path: Path
                                                                ) -> None:
    from vivride_ros.bag.player import playable_channels

    path = craft.weird_schema(tmp_path / "long.mcap", name="x" * 100_000 + " not a type")
    ok, skipped = playable_channels(path, None)  # was a ValueError traceback
    assert ok == [] and "not a ROS 2 message type name" in skipped["/zen"]
    assert len(skipped["/zen"]) < 200


def test_deep_qos_metadata_is_ignored_not_a_recursion_error(tmp_path: Path) -> None:
    from vivride_ros.bag.qos import parse_profiles

    path = craft.deep_qos(tmp_path / "q.mcap")
    (ch,) = mi.list_channels(path)
    assert parse_profiles(ch.qos) == []  # unreadable metadata is optional, as rosbag2 treats it


# -- bit flips ------------------------------------------------------------------------------
def _flip_bag(tmp_path: Path, compression: str, crc: bool) -> tuple[Path, list, list[tuple[int, int]]]:
    """A recording of 40 chunks of 50 blocks; returns the path, its messages and each chunk's
    (start offset of its records, records length) within the file."""
    msgs = craft.block_stream(500, sensors=("deck_1", "deck_2", "deck_3", "deck_4"))
    chunks = craft.chunked(msgs, 50, compression=compression, crc=crc)
    data = craft.mcap_file(chunks, craft.block_tables())
    path = tmp_path / f"flip_{compression or 'none'}_{crc}.mcap"
    path.write_bytes(data)
    spans = []
    for rec, _, _ in chunks:
        at = data.index(rec)
        comp_len = struct.unpack_from("<I", rec, 9 + 28)[0]
        payload_at = at + 9 + 28 + 4 + comp_len + 8
        spans.append((payload_at, struct.unpack_from("<Q", rec, payload_at - at - 8)[0]))
    return path, msgs, spans


def _flipped_reads(tmp_path: Path, compression: str, crc: bool, trials: int, seed: int):
    path, msgs, spans = _flip_bag(tmp_path, compression, crc)
    src = path.read_bytes()
    want = set(msgs)
    rng = random.Random(seed)
    for _ in range(trials):
        start, length = spans[rng.randrange(len(spans))]
        at = start + rng.randrange(length)
        data = bytearray(src)
        data[at] ^= 1 << rng.randrange(8)
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        got, report = _read(bad)
        got_set = {(m.log_time_ns, m.data) for m in got}
        # lost: records gone; garbage: messages that came out altered
        yield at, len(msgs) - len(got), len(got_set - want), report


def test_a_bit_flip_in_an_uncompressed_chunk_with_crc_costs_one_message(tmp_path: Path) -> None:
    for at, lost, garbage, report in _flipped_reads(tmp_path, "", True, 25, seed=1):
        # the CRC syndrome locates the flipped bit: its message (only) is dropped, none garbled
        assert lost <= 1 and garbage == 0, (at, lost, garbage, report.error)
        assert report.error and "one flipped bit" in report.error


def test_a_bit_flip_in_an_uncompressed_chunk_without_crc_costs_its_neighbourhood(tmp_path: Path
                                                                                ) -> None:
    reported = 0
    for at, lost, garbage, report in _flipped_reads(tmp_path, "", False, 40, seed=2):
        # parsing resumes at the next sound record: at most the damaged record and the one whose
        # header it overran; a flip inside sample values cannot be seen without a CRC
        assert lost <= 2 and garbage <= 1, (at, lost, garbage, report.error)
        if lost:
            assert report.error, (at, lost)
        reported += report.error is not None
    assert reported >= 3  # flips in record structure are now seen (they used to pass silently)


def test_record_structure_flips_without_crc_are_reported(tmp_path: Path) -> None:
    path, msgs, spans = _flip_bag(tmp_path, "", False)
    src = path.read_bytes()
    start = spans[3][0]
    # fields of the chunk's 5th message record: opcode, length, channel id, log time, CDR header
    rec = start
    for _ in range(4):
        rec += 9 + struct.unpack_from("<Q", src, rec + 1)[0]
    for field, offset, bit in [("opcode", 0, 1), ("length", 1, 4), ("channel", 9, 0),
                               ("log time", 9 + 2 + 4 + 7, 3), ("cdr header", 31, 2)]:
        data = bytearray(src)
        data[rec + offset] ^= 1 << bit
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        got, report = _read(bad)
        assert report.error and "without CRC" in report.error, field
        assert len(msgs) - 2 <= len(got) <= len(msgs), (field, len(got))


def test_bit_flips_in_compressed_chunks_keep_most_of_the_chunk(tmp_path: Path) -> None:
    """The demo recording (zstd chunks of ~3600 messages, 450 s each): a flipped bit used to
    cost its whole chunk almost always. Chunk positions come from the mcap package's reader."""
    from mcap.reader import make_reader

    src = BAG.read_bytes()
    with open(BAG, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    full = list(mi.read_messages(BAG))
    per_chunk = len(full) / len(chunks)
    rng = random.Random(3)
    total_lost = 0
    trials = 16
    for _ in range(trials):
        c = chunks[rng.randrange(len(chunks))]
        at = c.chunk_start_offset + 9 + 64 + rng.randrange(c.chunk_length - 9 - 64)
        data = bytearray(src)
        data[at] ^= 1 << rng.randrange(8)
        bad = tmp_path / "bad.mcap"
        bad.write_bytes(bytes(data))
        got, report = _read(bad)
        total_lost += len(full) - len(got)
        changed = len(got) != len(full) or [m.data for m in got] != [m.data for m in full]
        assert report.error or not changed, at  # anything that changed is reported
    assert total_lost < 0.25 * trials * per_chunk, total_lost


def test_locate_bit_flip_finds_every_single_bit(tmp_path: Path) -> None:
    import zlib

    rng = random.Random(5)
    data = bytes(rng.randrange(256) for _ in range(3000))
    crc = zlib.crc32(data)
    for _ in range(50):
        byte, bit = rng.randrange(len(data)), rng.randrange(8)
        bad = bytearray(data)
        bad[byte] ^= 1 << bit
        assert ms.locate_bit_flip(bytes(bad), crc) == (byte, bit)
    two = bytearray(data)
    two[10] ^= 1
    two[2000] ^= 4
    assert ms.locate_bit_flip(bytes(two), crc) is None
