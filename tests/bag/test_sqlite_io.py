"""rosbag2 sqlite3 storage: the real rosbag2-written fixtures and bags written by the independent
rosbags library read as rosbags reads them; what we write, rosbags reads back; faults are named.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from _sensor_stack import STACK, write_stack
from conftest import run, vivride_cmd
from vivride_ros.bag import storage as st

FIXTURES = ("rosbag2_py_test_resources_sqlite3_talker", "rosbag2_tests_resources_sqlite3_cdr_test",
            "rosbag2_transport_test_resources_sqlite3_test_bag_for_seek")


def _rosbags(path: Path) -> tuple[dict[str, tuple[str, int]], list[tuple[str, int, bytes]]]:
    """topic -> (type, count) and (topic, time, data) of every message, per rosbags."""
    from rosbags.rosbag2 import Reader

    with Reader(path) as r:
        topics = {c.topic: (c.msgtype, c.msgcount) for c in r.connections}
        msgs = [(c.topic, t, bytes(d)) for c, t, d in r.messages()]
    return topics, msgs


def _ours(path: Path) -> tuple[dict[str, tuple[str, int]], list[tuple[str, int, bytes]]]:
    report = st.ReadReport()
    msgs = [(m.topic, m.log_time_ns, m.data) for m in st.read_messages(path, report=report)]
    assert report.error is None and not report.truncated, report
    return {c.topic: (c.type_name, c.message_count) for c in st.list_channels(path)}, msgs


def _rosbag2_says(path: Path) -> tuple[dict[str, tuple[str, int]], list[tuple[str, int, bytes]]]:
    """What rosbag2 wrote: metadata.yaml's topics and counts, and the rows of the messages table.

    (rosbags 0.11.9 reads no message from the talker fixture, whose topics table numbers the
    topics in another order than its metadata.yaml, so rosbag2's own records are the oracle.)
    """
    import yaml

    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    topics = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in info["topics_with_message_count"]}
    (db,) = path.glob("*.db3")
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as c:
        names = dict(c.execute("SELECT id, name FROM topics"))
        rows = [(names[tid], ts, bytes(d)) for tid, ts, d in
                c.execute("SELECT topic_id, timestamp, data FROM messages")]
    return topics, rows


@pytest.mark.parametrize("name", FIXTURES)
def test_real_rosbag2_sqlite3_bags_read_as_rosbag2_wrote_them(shared_data: Path, name: str) -> None:
    path = shared_data / "rosbag2_sqlite3" / name
    assert st.storage_of(path) == "sqlite3"
    ref_topics, ref = _rosbag2_says(path)
    topics, msgs = _ours(path)
    # Legacy names ("test_msgs/BasicTypes", before Foxy's "/msg/") are normalised.
    assert topics == {t: (ty if "/msg/" in ty else ty.replace("/", "/msg/"), n)
                      for t, (ty, n) in ref_topics.items()}
    assert sorted(msgs, key=lambda m: (m[1], m[0])) == sorted(ref, key=lambda m: (m[1], m[0]))
    assert [t for _, t, _ in msgs] == sorted(t for _, t, _ in msgs)
    bare = next(path.glob("*.db3"))  # a bare .db3 reads the same
    assert _ours(bare) == (topics, msgs)
    if name != FIXTURES[0]:  # and, where it can, as rosbags reads them
        assert sorted(_rosbags(path)[1]) == sorted(msgs)


def test_a_reader_left_unfinished_may_be_closed_from_another_thread(shared_data: Path) -> None:
    """A Dask worker's pool finalises a half-read generator in whatever thread the garbage
    collector runs: closing its connections there must not raise (it did: sqlite3's
    same-thread check, a traceback in the catalogue's worker)."""
    import threading

    from vivride_ros.bag.sqlite_io import read_messages

    gen = iter(read_messages(shared_data / "rosbag2_sqlite3" / FIXTURES[1]))
    next(gen)
    errors: list[BaseException] = []

    def finish() -> None:
        try:
            gen.close()
        except BaseException as exc:  # noqa: BLE001 - the test reports whatever it was
            errors.append(exc)

    th = threading.Thread(target=finish)
    th.start()
    th.join()
    assert errors == []


@pytest.mark.parametrize("name", FIXTURES)
def test_real_sqlite3_bags_are_refused_plainly_by_replay(shared_data: Path, name: str) -> None:
    """Regression: they were refused as "a directory without any .mcap file"."""
    path = shared_data / "rosbag2_sqlite3" / name
    cli = run(vivride_cmd("replay", str(path)), timeout=120)
    assert cli.returncode == 2 and "Traceback" not in cli.stderr
    assert "no accelerometer channel" in cli.stderr and ".mcap" not in cli.stderr
    for topic in st.list_channels(path):
        assert topic.topic in cli.stderr


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bags_written_by_rosbags_read_identically(tmp_path: Path, storage: str) -> None:
    import numpy as np

    t = 1.7e9 + np.arange(50) / 100.0
    bag = tmp_path / "stack"
    n = write_stack(bag, t, np.random.default_rng(1).normal(9.8, 0.01, (50, 4)), storage, reliable=False)
    assert st.storage_of(bag) == storage
    ref_topics, ref = _rosbags(bag)
    topics, msgs = _ours(bag)
    assert topics == ref_topics and len(msgs) == n == 200
    assert sorted(msgs) == sorted(ref)
    assert set(topics) == {s[1] for s in STACK}
    # rosbag2 from Jazzy on (and rosbags) write QoS policies by name ("best_effort").
    from vivride_ros.bag.qos import parse_profiles

    for c in st.list_channels(bag):
        (offer,) = parse_profiles(c.qos)
        assert (offer.history, offer.depth, offer.reliability, offer.durability) == (1, 100, 2, 2)


def test_what_we_write_in_sqlite3_rosbags_reads_back(ros_env: None, tmp_path: Path) -> None:
    from sensor_msgs.msg import Imu

    from vivride_ros.bag.qos import StoredQos, parse_profiles

    bag = tmp_path / "out"
    latched = [StoredQos(history=1, depth=1, reliability=1, durability=1)]
    with st.open_writer(bag, "sqlite3") as w:
        w.add_topic("/vivride/advisory", "vivride_msgs/msg/Advisory", qos=latched)
        for k in range(20):
            m = Imu()
            m.header.frame_id = f"imu{k % 2}"
            m.linear_acceleration.z = 9.8 + k
            w.write_message("/imu", m, 1000 + k)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "out_0.db3"]
    ref_topics, ref = _rosbags(bag)
    assert ref_topics == {"/imu": ("sensor_msgs/msg/Imu", 20),
                          "/vivride/advisory": ("vivride_msgs/msg/Advisory", 0)}
    assert _ours(bag)[1] == ref
    from rosbags.rosbag2 import Reader

    with Reader(bag) as r:
        (adv,) = [c for c in r.connections if c.topic == "/vivride/advisory"]
        q = adv.ext.offered_qos_profiles[0]
        assert (q.reliability.value, q.durability.value, q.depth) == (1, 1, 1)
    (offer,) = parse_profiles({c.topic: c for c in st.list_channels(bag)}["/vivride/advisory"].qos)
    assert (offer.reliability, offer.durability) == (1, 1)


def test_sqlite3_faults_are_named_and_never_crash(tmp_path: Path, shared_data: Path) -> None:
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"hello, not sqlite at all" * 10)
    with pytest.raises(st.BagReadError, match="junk.db3: not an MCAP file"):
        st.list_channels(junk)  # no sqlite magic: handed to MCAP, which says what it is not
    other = tmp_path / "other.db3"
    with sqlite3.connect(other) as c:
        c.execute("CREATE TABLE things(x)")
    with pytest.raises(st.BagReadError, match="without rosbag2's topics and messages tables"):
        st.list_channels(other)
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n"
                                       "  relative_file_paths: [missing.db3]\n")
    with pytest.raises(st.BagReadError, match="missing.db3: no such file"):
        st.list_channels(bag)
    src = next((shared_data / "rosbag2_sqlite3" / FIXTURES[0]).glob("*.db3"))
    cut = tmp_path / "cut.db3"
    data = src.read_bytes()
    cut.write_bytes(data[: len(data) * 3 // 4])
    report = st.ReadReport()
    try:
        got = list(st.read_messages(cut, report=report))
    except st.BagReadError as exc:  # the cut hit the schema pages: refused before any message
        assert "cut.db3" in str(exc)
    else:
        assert len(got) <= 20 and (report.error is None) == (len(got) == 20)


def test_play_publishes_a_sqlite3_bag(shared_data: Path, tmp_path: Path) -> None:
    """Regression: play refused sqlite3 bags ("a directory without any .mcap file")."""
    bag = tmp_path / "talker"
    shutil.copytree(shared_data / "rosbag2_sqlite3" / FIXTURES[0], bag)
    res = run(vivride_cmd("play", str(bag), "--rate", "0", "--wait-subscribers", "0"), timeout=60)
    assert res.returncode == 0, res.stderr
    assert "played 20 messages" in res.stdout and "/topic" in res.stdout
