"""The replay's reader with topics set aside (issue 25: the anemometers beside the accelerometers).

A sound chunk's messages of the side topics are read as arrays (``mcap_scan.parse_split``: no
object per message, log times checked for order and sorted only when they are not); any other
chunk message by message. Oracle: ``read_messages`` without anything set aside (every message an
object, the per-message path): at every point of the stream ``SideMessages.take`` must give
exactly the side topics' messages that came before the message being yielded, in stream order,
and the other messages must come as that reader gives them; ``SideMessages.held_at_most`` (the
replay's cheap bound) is never below ``held``. Files are small (a few hundred
bytes per chunk) and uncompressed or zstd; hostile cases drawn by Hypothesis: log times out of
order and tied across topics, chunks overlapping in log time, a topic on two channels, a side
topic whose messages change length, a damaged chunk.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag import mcap_scan as ms

MAIN, SIDE = "/m", ("/s0", "/s1")


def _cdr(k: int, width: int) -> bytes:
    text = f"{k:0{width}d}".encode()
    return b"\x00\x01\x00\x00" + (len(text) + 1).to_bytes(4, "little") + text + b"\x00"


def _write(path: Path, rows: list[tuple[str, int, int, bytes]], chunk: int, zstd: bool) -> None:
    """``rows``: (topic, channel of the topic (0 or 1: a topic on two channels), log time, data)
    in file order."""
    from mcap.writer import CompressionType, Writer

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk,
                   compression=CompressionType.ZSTD if zstd else CompressionType.NONE)
        w.start(profile="ros2", library="test")
        sc = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        chans: dict[tuple[str, int], int] = {}
        for seq, (topic, c, t, data) in enumerate(rows):
            if (topic, c) not in chans:
                chans[topic, c] = w.register_channel(topic, "cdr", sc)
            w.add_message(chans[topic, c], t, data, t + 1, sequence=seq)
        w.finish()


def _flat(runs: list[tuple[np.ndarray, object]]) -> list[tuple[int, bytes]]:
    out = []
    for lt, data in runs:
        rows = [r.tobytes() for r in data] if isinstance(data, np.ndarray) else list(data)
        assert len(rows) == len(lt)
        out.extend(zip(lt.tolist(), rows))
    return out


def _check(path: Path, takes: list[bool]) -> int:
    """Read ``path`` with the side topics set aside, taking them where ``takes`` says (cycled
    over the yielded items); compare with the oracle. Returns the chunks read as arrays."""
    made = [0]
    real = ms.parse_split

    def counted(*a, **k):  # noqa: ANN002, ANN003, ANN202
        got = real(*a, **k)
        made[0] += type(got) is ms.SplitMessages
        return got

    topics = [MAIN, *SIDE]
    ra, rb = mi.ReadReport(), mi.ReadReport()
    want = list(mi.read_messages(path, topics=topics, report=ra))
    # the oracle: each main message's position, and the side messages before each position
    mains = [i for i, m in enumerate(want) if m.topic == MAIN]
    side = mi.SideMessages(SIDE)
    taken: dict[str, list[tuple[int, bytes]]] = {t: [] for t in SIDE}
    got_main: list[mi.BagMessage] = []
    ms.parse_split = counted
    try:
        for n, item in enumerate(mi.read_batches(path, topics=topics, report=rb, side=side)):
            batch = list(item.messages()) if isinstance(item, mi.MessageBatch) else [item]
            assert all(m.topic == MAIN for m in batch)
            at = mains[len(got_main)]  # (the stream position of the item's first message)
            got_main.extend(batch)
            assert side.held <= side.held_at_most  # (the replay's cheap bound of what is held)
            if takes[n % len(takes)]:
                for topic, runs in side.take().items():
                    taken[topic].extend(_flat(runs))
                for topic in SIDE:
                    assert taken[topic] == [(m.log_time_ns, m.data) for m in want[:at]
                                            if m.topic == topic], (n, topic)
                assert side.held == 0 and not side.pending
    finally:
        ms.parse_split = real
    held = side.held
    assert held <= side.held_at_most
    for topic, runs in side.take().items():
        taken[topic].extend(_flat(runs))
    assert got_main == [want[i] for i in mains]
    for topic in SIDE:
        assert taken[topic] == [(m.log_time_ns, m.data) for m in want if m.topic == topic]
    n_side = len(want) - len(mains)
    assert side.count == n_side and held <= n_side
    if n_side:  # (the last message of each topic in stream order: the latest of them)
        assert side.last_ns == max(taken[t][-1][0] for t in SIDE if taken[t])
    assert ra == rb
    return made[0]


def test_side_topics_read_as_arrays_give_what_each_message_gives() -> None:
    # an anemometer-like stream: 3 side messages per main one, in log-time order, one length
    # per topic, several chunks; then the same file order shuffled (sorted per chunk, chunks
    # overlapping)
    rows = []
    for k in range(240):
        topic = MAIN if k % 4 == 0 else SIDE[k % 2]
        rows.append((topic, 0, 1000 * k, _cdr(k, 6 if topic == MAIN else 4)))
    rng = np.random.default_rng(3)
    with tempfile.TemporaryDirectory() as d:
        _write(Path(d) / "a.mcap", rows, 900, True)
        assert _check(Path(d) / "a.mcap", [True, False, False]) > 5
        _write(Path(d) / "b.mcap", [rows[i] for i in rng.permutation(len(rows))], 900, False)
        assert _check(Path(d) / "b.mcap", [False, True]) > 5


@st.composite
def _files(draw: st.DrawFn) -> tuple[list[tuple[str, int, int, bytes]], int, bool, int | None]:
    n = draw(st.integers(1, 90))
    vary = draw(st.booleans())  # a side topic's messages of more than one length
    rows = []
    for k in range(n):
        topic = draw(st.sampled_from([MAIN, *SIDE, SIDE[0]]))
        c = draw(st.integers(0, 1)) if topic == SIDE[1] else 0
        t = draw(st.integers(0, 40)) * 1000  # (ties across topics)
        width = 5 if topic == MAIN else 3 + (vary and topic == SIDE[0] and k % 7 == 0)
        rows.append((topic, c, t, _cdr(k, width)))
    if draw(st.booleans()):
        rows.sort(key=lambda r: r[2])  # (as a recorder writes)
    damage = draw(st.none() | st.integers(200, 2000))
    return rows, draw(st.sampled_from([250, 600, 100000])), draw(st.booleans()), damage


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_files(), st.lists(st.booleans(), min_size=1, max_size=5))
def test_hostile_streams_set_aside_give_what_each_message_gives(
        f: tuple[list[tuple[str, int, int, bytes]], int, bool, int | None],
        takes: list[bool]) -> None:
    rows, chunk, zstd, damage = f
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "x.mcap"
        _write(path, rows, chunk, zstd)
        if damage is not None:
            raw = bytearray(path.read_bytes())
            if damage + 8 < len(raw) - 200:  # (inside the data, not the summary)
                raw[damage: damage + 8] = b"\xfe" * 8
                path.write_bytes(bytes(raw))
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", mi.BagReadWarning)
            _check(path, takes)
