"""The catalogue's baseline samples (the published 10-minute rule's input) from a batch of rows
at once against the same rows one message at a time (``_BaselineSamples.message``, the
reference): every sensor's sample times, values and rate equal, array for array, on hostile
batches (unknown frame ids, no vertical axis, zero rate, two layouts of one sensor, big-endian
rows, rows that do not decode)."""

from __future__ import annotations

import numpy as np

import craft
from vivride_ros.bag.storage import BagMessage, MessageBatch
from vivride_ros.catalog.tasks import _BaselineSamples
from vivride_ros.runtime import build_pipeline
from vivride_ros.settings import load_node_yaml


def _batch(type_name: str, topic: str, datas: list[bytes]) -> MessageBatch:
    t = np.arange(len(datas), dtype=np.int64) * 10**8 + craft.T0_NS
    return MessageBatch(topic, type_name, t, t, np.frombuffer(b"".join(datas), np.uint8)
                        .reshape(len(datas), -1).copy())


def _same(a: _BaselineSamples, b: _BaselineSamples) -> int:
    assert a.fs == b.fs
    assert sorted(a.t) == sorted(b.t) and sorted(a.x) == sorted(b.x)
    n = 0
    for sid in a.t:
        assert len(a.t[sid]) == len(b.t[sid]) == len(a.x[sid]) == len(b.x[sid])
        for u, v in zip(a.t[sid] + a.x[sid], b.t[sid] + b.x[sid]):
            assert u.dtype == v.dtype and u.shape == v.shape
            assert np.array_equal(u, v, equal_nan=True)
            n += u.size
    return n


def _both(rt, b: MessageBatch) -> int:  # noqa: ANN001
    fast, ref = _BaselineSamples(rt), _BaselineSamples(rt)
    fast.item(b)
    for i in range(len(b.log_time_ns)):
        ref.message(BagMessage(b.topic, b.type_name, int(b.log_time_ns[i]),
                               int(b.publish_time_ns[i]), b.data[i].tobytes()))
    return _same(fast, ref)


def test_a_batch_of_blocks_gives_the_samples_of_its_messages_one_by_one() -> None:
    rt = build_pipeline(load_node_yaml())
    rng = np.random.default_rng(4)
    block = "vivride_msgs/msg/AccelerationBlock"
    cases = []
    for kind in range(6):
        datas = []
        for i in range(60):
            frame = ("deck_1", "deck_2", "deck_3", "deck_4", "deck_9")[int(rng.integers(0, 5))]
            fs, axes = 100.0, ("z",)
            if kind >= 1 and i % 7 == 3:
                axes = ("x",)  # no vertical axis
            if kind >= 2 and i % 11 == 5:
                fs = 0.0
            if kind >= 3 and frame == "deck_2" and i % 2:
                fs = 50.0  # a second layout of one sensor
            t_ns = craft.T0_NS + 10**8 * i + int(rng.integers(0, 10**6))
            datas.append(craft.block_cdr(frame, t_ns, fs, rng.normal(size=10).tolist(), axes,
                                         sequence=i, big_endian=kind == 4 and i % 3 == 0))
        if kind == 5:
            datas[17] = bytes(rng.integers(0, 256, len(datas[17]), dtype=np.uint8))
            datas[18] = b"\x00\x01\x00\x00" + bytes(len(datas[18]) - 4)
        cases.append(_batch(block, "/vivride/acceleration", datas))
    # three axes, deck_3 reading x (its vertical axis from the sensors file is z: the z column)
    cases.append(_batch(block, "/vivride/acceleration", [
        craft.block_cdr(f"deck_{1 + i % 4}", craft.T0_NS + 10**8 * i, 100.0,
                        rng.normal(size=30).tolist(), ("x", "y", "z")) for i in range(40)]))
    assert sum(_both(rt, b) for b in cases) > 5000


def test_a_batch_of_imu_gives_the_samples_of_its_messages_one_by_one() -> None:
    rt = build_pipeline(load_node_yaml())
    rng = np.random.default_rng(6)
    imu = "sensor_msgs/msg/Imu"
    frames = [("deck_1", "deck_2", "deck_3", "deck_4", "deck_9")[int(k)]
              for k in rng.integers(0, 5, 200)]
    datas = [craft.imu_cdr(f, craft.T0_NS + 10**7 * i + int(rng.integers(0, 10**6)),
                           float(rng.normal())) for i, f in enumerate(frames)]
    assert _both(rt, _batch(imu, "/vivride/imu", datas)) > 100
    datas[50] = b"\x00\x01\x00\x00" + bytes(len(datas[50]) - 4)  # not decodable: all one by one
    assert _both(rt, _batch(imu, "/vivride/imu", datas)) > 100
