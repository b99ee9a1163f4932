"""sensor_msgs/Imu per sample, offline as live (issue 11, per-worker throughput): the replay's
batched path (chunks of messages as arrays, decoded and routed at once, the samples held until
the pipeline hands them to the tracker) against the two general paths it must equal.

Oracles: the live node's calls, message by message (``add_serialized_vector`` with the log time
as receive time, a tick at every step time its data time makes due), and the replay's own
message-by-message reading (``on_message``: each message's bytes on their own, the path every
kind of damage takes). The recording is the shipped Imu lock-in with hostile edits: 4 ms
stamp jitter, messages logged 1.5 s late, duplicates, NaN, stamps an hour off, unknown frame
ids, garbage and truncated messages.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest

import craft
from conftest import ROOT
from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag.cdr_fast import CdrError, decode_imu, decode_imu_many, decode_vector_rows
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.settings import load_node_yaml

SOURCE = ROOT / "bags" / "imu_single_mode.mcap"
#: the first 150 s of the recording (its VIV starts at once): the tracker's window fills
SPAN_NS = 150 * 10**9


def _hostile(dst: Path) -> Path:
    """The recording with hostile edits. Messages no sensor reads (frame id deck_9) and
    truncated messages that keep their header are stamped half a second ahead of the others
    (plausible stamps): the node steps only on the stamps of the samples it takes, and so must
    the replay (it stepped on every plausible header stamp, half a second early there)."""
    rng = np.random.default_rng(3)
    state = {"n": 0, "t0": None}

    def edit(m):  # noqa: ANN001, ANN202
        if state["t0"] is None:
            state["t0"] = m.log_time_ns
        if m.log_time_ns - state["t0"] > SPAN_NS:
            return []
        state["n"] += 1
        n = state["n"]
        f = decode_imu(m.data)
        t = f.stamp_ns + int(rng.normal(0.0, 4e6))  # 4 ms jitter at 20 Hz
        az = math.nan if n % 97 == 0 else f.az
        frame = f.frame_id
        if n % 149 == 0:
            frame, t = "deck_9", t + 5 * 10**8  # no such sensor (a frame id of the same length)
        if n % 203 == 0:
            t += 3600 * 10**9  # an hour off its log time: refused
        data = craft.imu_cdr(frame, t, az)
        log = m.log_time_ns + (1_500_000_000 if n % 71 == 0 else 0)  # logged late
        out = [(log, data)]
        if n % 89 == 0:
            out.append((log, data))  # sent twice
        if n % 121 == 0:
            out.append((log, b"\x00\x01\x00\x00" + bytes(8)))  # a 12-byte Imu
        if n % 131 == 0:
            out.append((log, craft.imu_cdr(frame, t + 5 * 10**8, az)[:40]))  # cut after its header
        return out

    return craft.rewrite(SOURCE, dst, edit)


def _live(bag: Path, settings):  # noqa: ANN001, ANN202
    """The node's calls on the recording, message by message (ros/node.py ``_on_vector`` and
    ``_data_time``), and the last partial period's full update as replay ends."""
    pipe = build_pipeline(settings, resolve=lambda n: "/" + n.lstrip("/")).pipeline
    schedule = pipe.new_schedule()
    outs = []
    for m in mi.read_messages(bag):
        t = pipe.add_serialized_vector(m.data, m.topic, m.type_name,
                                       received_s=m.log_time_ns * 1e-9)
        if t is not None:
            for t_step in schedule.advance(t):
                out = pipe.tick(t_step)
                if out is not None:
                    outs.append(out)
    outs.append(pipe.step(schedule.next_s))
    return pipe, outs


@pytest.fixture(scope="module")
def settings():
    return load_node_yaml()


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:  # noqa: ANN001
    return _hostile(tmp_path_factory.mktemp("imu") / "hostile.mcap")


def test_offline_replay_of_hostile_imu_gives_every_output_of_the_live_calls(bag, settings) -> None:
    res = replay(bag, settings)
    pipe, outs = _live(bag, settings)
    # the damage is there and counted (else the comparison below would prove little)
    assert res.decode_errors == pipe.counters["decode_errors"] > 5
    last = {h.sensor_id: h.values for h in outs[-1].sensor_health}
    assert all(v["duplicates"] > 0 and v["nan_dropped"] > 0 for v in last.values())
    assert sum(v["out_of_order"] for v in last.values()) > 0
    assert pipe.counters["stamp_rejected"] > 5 and pipe.inputs.unmatched_messages > 5
    assert "deck_9" in res.outputs[-1].estimator_values["unmatched_inputs"]
    assert "CLOSURE" in {c.level for c in res.changes}
    # every output, bit for bit (repr of floats round-trips), and the counters
    assert len(res.outputs) == len(outs)
    for a, b in zip(res.outputs, outs):
        assert repr(a) == repr(b), a.time_s


def test_replay_of_arrays_gives_what_replay_of_single_messages_gives(bag, settings) -> None:
    fast = replay(bag, settings)
    seen: list[int] = []
    single = replay(bag, settings, on_message=lambda m: seen.append(m.log_time_ns))
    assert len(seen) == single.messages == fast.messages
    assert fast.rejected == single.rejected and fast.decode_errors == single.decode_errors > 5
    assert len(fast.outputs) == len(single.outputs)
    for a, b in zip(fast.outputs, single.outputs):
        assert repr(a) == repr(b), a.time_s


def _imu_be(frame_id: str, t_ns: int, az: float) -> bytes:
    """craft.imu_cdr's message in big-endian CDR (as a big-endian DDS host writes it)."""
    name = frame_id.encode() + b"\0"
    body = struct.pack(">iII", t_ns // 10**9, t_ns % 10**9, len(name)) + name
    body += b"\0" * ((-len(body)) % 8)  # the tail's float64 aligned after the 4-byte head
    tail = [0.0, 0.0, 0.0, 1.0, -1.0] + [0.0] * 20 + [0.0, 0.0, az] + [0.0] * 9
    return b"\x00\x00\x00\x00" + body + struct.pack(">37d", *tail)


def _same_hash(frame_id: bytes) -> bytes:
    """Another 16-byte ASCII frame id whose two 8-byte words fold to the same 64-bit key as
    ``frame_id``'s in decode_vector_rows (``w0 * 0x100000001B3 ^ w1``)."""
    mask, prime = (1 << 64) - 1, 0x100000001B3
    key = ((int.from_bytes(frame_id[:8], "little") * prime) & mask) ^ int.from_bytes(
        frame_id[8:], "little")
    rng = np.random.default_rng(5)
    while True:
        head = bytes(rng.integers(0x61, 0x7b, 8, dtype=np.uint8).tolist())
        tail = (((int.from_bytes(head, "little") * prime) & mask) ^ key).to_bytes(8, "little")
        if all(0x20 <= c < 0x7f for c in tail):
            return head + tail


def _rows(datas: list[bytes]) -> np.ndarray:
    return np.frombuffer(b"".join(datas), np.uint8).reshape(len(datas), -1)


@pytest.mark.parametrize("ids", [
    ["s3", "s1", "s2", "s0"],                                   # up to 8 bytes: the id is the key
    ["deck_3_i", "deck_1_i", "deck_2_i"],                       # 8 bytes
    ["deck_03_imu_link", "deck_01_imu_link", "deck_02_imu_link", "deck_04_imu_lin_"],
    ["brücke_3", "brücke_1"],                                   # UTF-8 of two bytes per ü
    ["", ""],                                                   # empty frame ids
])
def test_coded_rows_give_each_message_what_the_single_decoder_gives(ids: list[str]) -> None:
    rng = np.random.default_rng(7)
    order = [ids[i] for i in rng.permutation(np.arange(40) % len(ids))]  # not sorted, not cyclic
    datas = [craft.imu_cdr(f, craft.T0_NS + 10**7 * i + 3, float(rng.normal()))
             for i, f in enumerate(order)]
    coded = decode_vector_rows(_rows(datas), "Imu")
    assert coded is not None
    singles = [decode_imu(d) for d in datas]
    assert [coded.names[c] for c in coded.codes.tolist()] == [f.frame_id for f in singles]
    assert coded.names == list(dict.fromkeys(order))  # in order of first appearance
    assert coded.stamp_ns.tolist() == [f.stamp_ns for f in singles]
    assert coded.accel.tolist() == [[f.ax, f.ay, f.az] for f in singles]


def test_chunks_the_coded_rows_cannot_judge_go_to_the_general_decoder() -> None:
    a = b"deck_01_imu_link"
    twin = _same_hash(a).decode()
    cases = {
        "frame ids of one key": [craft.imu_cdr(f, craft.T0_NS + i, 1.0)
                                 for i, f in enumerate([a.decode(), twin, twin, a.decode()])],
        "a big-endian message": [craft.imu_cdr("s1", craft.T0_NS, 1.0),
                                 _imu_be("s2", craft.T0_NS, 2.0)],
        "frame ids of two lengths": [craft.imu_cdr("s1", craft.T0_NS, 1.0),
                                     craft.imu_cdr("s12", craft.T0_NS, 2.0)],  # one padded size
        "a frame id not UTF-8": [craft.imu_cdr("s1", craft.T0_NS, 1.0),
                                 craft.imu_cdr("s1", craft.T0_NS, 2.0).replace(b"s1", b"\xff1")],
    }
    for what, datas in cases.items():
        assert len({len(d) for d in datas}) == 1, what
        assert decode_vector_rows(_rows(datas), "Imu") is None, what
        batch, bad = decode_imu_many(_rows(datas))  # each judged as the single decoder does
        good = []
        for i, d in enumerate(datas):
            try:
                good.append(decode_imu(d))
            except CdrError:
                assert i in [j for j, _ in bad], what
        assert batch.frame_ids == [f.frame_id for f in good], what
        assert batch.accel[:, 2].tolist() == [f.az for f in good], what


def test_a_chunk_s_data_times_are_what_the_live_call_returns_for_each_message(settings) -> None:
    """The schedule's data times of a chunk (``Pipeline.vector_data_times``, all rows at once,
    and ``vector_data_time`` of one message) against what ``add_serialized_vector`` returns
    for each message in a fresh pipeline (the live node steps on it): the stamp when the sample
    is taken, None when the message does not decode, reaches no configured sensor, or is stamped
    outside the window around its receive time; nothing is counted by the former."""
    rng = np.random.default_rng(2)
    stamps = craft.T0_NS + rng.integers(0, 10**12, 64)
    log_s = (stamps + rng.integers(-8 * 10**9, 70 * 10**9, 64)) * 1e-9
    frames = [("deck_1", "deck_2", "deck_9")[i] for i in rng.integers(0, 3, 64)]
    little = [craft.imu_cdr(f, int(t), 1.0) for f, t in zip(frames, stamps)]
    mixed = [_imu_be(f, int(t), 1.0) if i % 3 == 0 else d
             for i, (f, t, d) in enumerate(zip(frames, stamps, little))]
    mixed[5] = b"\x00\x02" + mixed[5][2:]  # not XCDR1
    mixed[7] = mixed[7][:40]  # cut after its header
    for datas in (little, mixed):
        probe = build_pipeline(settings, resolve=lambda n: "/" + n.lstrip("/")).pipeline
        got = probe.vector_data_times(_rows(datas) if datas is little else datas, "/vivride/imu",
                                      "sensor_msgs/msg/Imu", log_s)
        one = [probe.vector_data_time(d, "/vivride/imu", "sensor_msgs/msg/Imu", t)
               for d, t in zip(datas, log_s.tolist())]
        assert probe.counters == build_pipeline(settings).pipeline.counters  # nothing counted
        live = build_pipeline(settings, resolve=lambda n: "/" + n.lstrip("/")).pipeline
        want = [live.add_serialized_vector(d, "/vivride/imu", received_s=t)
                for d, t in zip(datas, log_s.tolist())]
        want_arr = np.array([math.nan if w is None else w for w in want])
        assert np.array_equal(got, want_arr, equal_nan=True)
        assert one == want
        assert 10 < np.isnan(got).sum() < 54  # (refused, foreign and taken ones all there)


def _accel_stamped(frame_id: str, t_ns: int, linear: tuple[float, float, float]) -> bytes:
    """A serialized geometry_msgs/AccelStamped (little-endian): header, accel.linear, angular."""
    name = frame_id.encode() + b"\0"
    body = struct.pack("<iII", t_ns // 10**9, t_ns % 10**9, len(name)) + name
    body += b"\0" * ((-len(body)) % 8)
    return b"\x00\x01\x00\x00" + body + struct.pack("<6d", *linear, 0.5, 0.25, 0.125)


def test_coded_rows_of_accel_stamped_give_what_its_single_decoder_gives() -> None:
    from vivride_ros.bag.cdr_fast import decode_accel_stamped

    rng = np.random.default_rng(8)
    order = [("imu_b_link", "imu_a_link", "imu_c_link")[i] for i in rng.integers(0, 3, 30)]
    datas = [_accel_stamped(f, craft.T0_NS + 10**7 * i, tuple(rng.normal(size=3)))
             for i, f in enumerate(order)]
    coded = decode_vector_rows(_rows(datas), "AccelStamped")
    assert coded is not None and coded.names == list(dict.fromkeys(order))
    singles = [decode_accel_stamped(d) for d in datas]
    assert [coded.names[c] for c in coded.codes.tolist()] == [f.frame_id for f in singles]
    assert coded.stamp_ns.tolist() == [f.stamp_ns for f in singles]
    assert coded.accel.tolist() == [[f.ax, f.ay, f.az] for f in singles]
