"""sensor_msgs/Imu per sample, offline as live (issue 11, per-worker throughput): the replay's
batched path (chunks of messages as arrays, decoded and routed at once, the samples held until
the pipeline hands them to the tracker) against the two general paths it must equal.

Oracles: the live node's calls, message by message (``add_serialized_vector`` with the log time
as receive time, a tick at every step time its data time makes due), and the replay's own
message-by-message reading (``on_message``: each message's bytes on their own, the path every
kind of damage takes). The recording is the shipped Imu lock-in with hostile edits: 4 ms
stamp jitter, messages logged 1.5 s late, duplicates, NaN, stamps an hour off, garbage and
(for the second oracle only) unknown frame ids and truncated messages whose header survives.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import craft
from conftest import ROOT
from vivride_ros.bag import mcap_io as mi
from vivride_ros.bag.cdr_fast import decode_imu
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.settings import load_node_yaml

SOURCE = ROOT / "bags" / "imu_single_mode.mcap"
#: the first 150 s of the recording (its VIV starts at once): the tracker's window fills
SPAN_NS = 150 * 10**9


def _hostile(dst: Path, foreign: bool) -> Path:
    """The recording with hostile edits; ``foreign``: also messages no sensor reads (unknown
    frame ids) and truncated messages that keep a plausible header stamp."""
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
        frame = "ghost" if foreign and n % 149 == 0 else f.frame_id
        if n % 203 == 0:
            t += 3600 * 10**9  # an hour off its log time: refused
        data = craft.imu_cdr(frame, t, az)
        log = m.log_time_ns + (1_500_000_000 if n % 71 == 0 else 0)  # logged late
        out = [(log, data)]
        if n % 89 == 0:
            out.append((log, data))  # sent twice
        if n % 121 == 0:
            out.append((log, data[:40] if foreign else b"\x00\x01\x00\x00" + bytes(8)))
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


def test_offline_replay_of_hostile_imu_gives_every_output_of_the_live_calls(
        tmp_path_factory, settings) -> None:
    bag = _hostile(tmp_path_factory.mktemp("imu") / "hostile.mcap", foreign=False)
    res = replay(bag, settings)
    pipe, outs = _live(bag, settings)
    # the damage is there and counted (else the comparison below would prove little)
    assert res.decode_errors == pipe.counters["decode_errors"] > 5
    last = {h.sensor_id: h.values for h in outs[-1].sensor_health}
    assert all(v["duplicates"] > 0 and v["nan_dropped"] > 0 for v in last.values())
    assert sum(v["out_of_order"] for v in last.values()) > 0
    assert pipe.counters["stamp_rejected"] > 5
    assert "CLOSURE" in {c.level for c in res.changes}
    # every output, bit for bit (repr of floats round-trips), and the counters
    assert len(res.outputs) == len(outs)
    for a, b in zip(res.outputs, outs):
        assert repr(a) == repr(b), a.time_s


def test_replay_of_arrays_gives_what_replay_of_single_messages_gives(tmp_path_factory,
                                                                      settings) -> None:
    bag = _hostile(tmp_path_factory.mktemp("imu") / "foreign.mcap", foreign=True)
    fast = replay(bag, settings)
    seen: list[int] = []
    single = replay(bag, settings, on_message=lambda m: seen.append(m.log_time_ns))
    assert len(seen) == single.messages == fast.messages
    assert fast.rejected == single.rejected and fast.decode_errors == single.decode_errors > 5
    unmatched = fast.outputs[-1].estimator_values["unmatched_inputs"]
    assert "ghost" in unmatched and unmatched == single.outputs[-1].estimator_values["unmatched_inputs"]
    assert len(fast.outputs) == len(single.outputs)
    for a, b in zip(fast.outputs, single.outputs):
        assert repr(a) == repr(b), a.time_s
