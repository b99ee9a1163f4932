"""The ingest rooms of issue 24 (decode.py, coalesce.py, stamp_window.py) against copies of the code
they replace, on random inputs (Hypothesis).

Oracles: the functions as they stood in pipeline.py and replay.py before the rewrite, copied
below unchanged but for their names (``_old_*``): a chunk's messages decoded as one
(``_decoded_vectors`` of the rows, or of a slice of them, or of the rows of several chunks joined
by ``_joined``), per-sample messages held in Python lists and converted at the flush, coalesced
blocks as positional lists, and the stamp window tested inline. Integer and time outputs must
be equal exactly, the values bit for bit (the rewrite only changes how they are batched).
"""

from __future__ import annotations

import math
import struct
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import craft
from vivride_ros.bag.cdr_fast import decode_imu_many, decode_vector_rows
from vivride_ros.coalesce import BlockRun, ImuRun
from vivride_ros.decode import decode_vectors, join_decoded
from vivride_ros.ingest import IMU
from vivride_ros.stamp_window import plausible_many, stamps_plausible

FAST = settings(max_examples=60, deadline=None)


# -- the oracles: the code before the rewrite ---------------------------------------------------
def _old_coded(frame_ids):  # noqa: ANN001, ANN202
    index = {frame: k for k, frame in enumerate(dict.fromkeys(frame_ids))}
    return list(index), np.fromiter(map(index.__getitem__, frame_ids), dtype=np.intp,
                                    count=len(frame_ids))


def _old_decoded_vectors(datas, type_name):  # noqa: ANN001, ANN202
    if isinstance(datas, np.ndarray):
        coded = decode_vector_rows(datas, "Imu")
        if coded is not None:
            return (coded.names, coded.codes, coded.stamp_ns.astype(np.float64) * 1e-9,
                    coded.accel, np.arange(len(datas)), [])
    batch, bad = decode_imu_many(datas)
    keep = np.ones(len(datas), dtype=bool)
    keep[[i for i, _ in bad]] = False
    names, codes = _old_coded(batch.frame_ids)
    return (names, codes, batch.stamp_ns.astype(np.float64) * 1e-9, batch.accel,
            np.flatnonzero(keep), bad)


def _old_joined(datas, received):  # noqa: ANN001, ANN202
    log_s = np.concatenate([np.asarray(r, dtype=float).reshape(-1) for r in received])
    if len({d.shape[1] for d in datas}) == 1:
        return datas[0] if len(datas) == 1 else np.concatenate(datas), log_s
    return [row.tobytes() for d in datas for row in d], log_s


def _old_decode_raw(raw, kind):  # noqa: ANN001, ANN202
    dtype, n_axes, vi = kind
    x = np.frombuffer(raw, dtype=dtype)
    if n_axes > 1:
        x = x.reshape(-1, n_axes)[:, vi]
    return np.ascontiguousarray(x, dtype=np.float64)


def _old_pending_samples(pend):  # noqa: ANN001, ANN202
    parts = pend[2]
    if pend[4] is None:
        return parts[0] if len(parts) == 1 else np.concatenate(parts)
    return _old_decode_raw(parts[0] if len(parts) == 1 else b"".join(parts), pend[4])


class _OldCoalescer:
    """Pipeline._coalesce / _flush_blocks before the rewrite (what the tracker was handed)."""

    def __init__(self) -> None:
        self.pend: list[Any] | None = None
        self.out: list[tuple[float, float, np.ndarray]] = []

    def add(self, t0_s, fs_hz, part, n, kind):  # noqa: ANN001, ANN201
        pend = self.pend
        if pend is not None:
            t_next = pend[0] + pend[3] / pend[1]
            if pend[1] == fs_hz and abs(t0_s - t_next) <= 0.5 / fs_hz and pend[3] < 1 << 16:
                if pend[4] != kind:
                    if pend[4] is not None:
                        pend[2], pend[4] = [_old_pending_samples(pend)], None
                    if kind is not None:
                        part = _old_decode_raw(part, kind)
                pend[2].append(part)
                pend[3] += n
                return
            self.flush()
        self.pend = [t0_s, fs_hz, [part], n, kind]

    def flush(self):  # noqa: ANN201
        if self.pend is not None:
            self.out.append((self.pend[0], self.pend[1], _old_pending_samples(self.pend)))
            self.pend = None


def _old_plausible_one(first_s, last_s, received_s, past, future):  # noqa: ANN001, ANN202
    # Pipeline._stamps_plausible, and its inline twin in _add_planned_block for finite stamps
    if received_s is None or not math.isfinite(received_s):
        return True
    return (math.isfinite(first_s) and math.isfinite(last_s)
            and received_s - past <= first_s and last_s <= received_s + future)


def _old_plausible_inline(t0_s, t_last, received_s, past, future):  # noqa: ANN001, ANN202
    return received_s is None or (received_s - past <= t0_s and t_last <= received_s + future)


def _old_plausible_many(t, r, past, future):  # noqa: ANN001, ANN202
    ok = ~np.isfinite(r) | ((t >= r - past) & (t <= r + future))
    return None if ok.all() else ok


# -- messages -----------------------------------------------------------------------------------
#: frame ids: three of one length (the coded rows' path), one longer (another row length)
_FRAMES = ["d_1", "d_2", "d_3", "deck_long_9"]


@st.composite
def _messages(draw):  # noqa: ANN001, ANN202
    """Imu messages of some frame ids, now and then a damaged one (truncated, garbage)."""
    n = draw(st.integers(1, 40))
    frames = draw(st.lists(st.sampled_from(_FRAMES[:draw(st.integers(1, 4))]), min_size=n,
                           max_size=n))
    out = []
    for i, f in enumerate(frames):
        data = craft.imu_cdr(f, 10**9 * 100 + i * 10**7 + draw(st.integers(0, 10**6)),
                             draw(st.floats(-20, 20, allow_nan=False)))
        damage = draw(st.sampled_from(["none"] * 6 + ["garbage", "endian"]))
        if damage == "garbage":
            data = bytes([0, 1, 0, 0]) + b"\xff" * (len(data) - 4)
        elif damage == "endian":
            data = b"\x00\x07" + data[2:]
        out.append(data)
    return out


def _as_rows(datas: list[bytes]) -> np.ndarray | list[bytes]:
    """A chunk's (n, length) rows when the messages are of one length, else the bytes."""
    if len({len(d) for d in datas}) != 1:
        return datas
    return np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), -1)


def _same(new, old) -> None:  # noqa: ANN001
    names, codes, t, accel, index, bad = old
    assert new.names == names
    assert new.codes.tolist() == codes.tolist()
    assert new.t_s.tobytes() == np.asarray(t, dtype=float).tobytes()
    assert np.asarray(new.accel).reshape(-1, 3).tobytes() == \
        np.asarray(accel, dtype=float).reshape(-1, 3).tobytes()
    assert new.index.tolist() == np.asarray(index).tolist()
    assert new.bad == list(bad)


@FAST
@given(_messages(), st.data())
def test_a_slice_of_decoded_messages_is_what_decoding_the_slice_gave(datas, data) -> None:  # noqa: ANN001
    rows = _as_rows(datas)
    n = len(datas)
    a = data.draw(st.integers(0, n))
    b = data.draw(st.integers(a, n))
    dec = decode_vectors(rows, IMU)
    _same(dec, _old_decoded_vectors(rows, IMU))
    assert dec.n == n
    _same(dec.rows(a, b), _old_decoded_vectors(rows[a:b], IMU))


@FAST
@given(st.lists(_messages(), min_size=1, max_size=4), st.data())
def test_joined_slices_of_chunks_are_what_decoding_the_joined_rows_gave(chunks, data) -> None:  # noqa: ANN001
    """The replay's held messages (slices of several chunks) added together: as the old
    replay joined their rows (``_joined``) and decoded them at once."""
    parts_new, rows_old, logs = [], [], []
    for k, datas in enumerate(chunks):
        rows = _as_rows(datas)
        if isinstance(rows, list):  # (a chunk is of one length: the reader's arrays)
            rows = _as_rows([d for d in datas if len(d) == len(datas[0])])
        n = len(rows)
        a = data.draw(st.integers(0, n))
        dec = decode_vectors(rows, IMU)
        parts_new.append(dec.rows(a, n))
        rows_old.append(rows[a:])
        logs.append(np.arange(a, n) * 0.01 + k)
    joined, log_s = _old_joined(rows_old, logs)
    _same(join_decoded(parts_new), _old_decoded_vectors(joined, IMU))
    assert join_decoded(parts_new).n == len(log_s)


_values = st.floats(allow_nan=True, allow_infinity=True, width=64)


@FAST
@given(st.lists(st.one_of(st.tuples(_values, _values),
                          st.lists(st.tuples(_values, _values), max_size=5)), max_size=12))
def test_held_samples_are_the_lists_the_pipeline_held(ops) -> None:  # noqa: ANN001
    run, ts, vs = ImuRun(), [], []
    for op in ops:
        if isinstance(op, tuple):  # one message (add_imu)
            run.add_one(*op)
            ts.append(op[0])
            vs.append(op[1])
        else:  # a batch (_hold_imu): the caller's arrays may change afterwards
            t = np.array([x for x, _ in op], dtype=float)
            v = np.array([y for _, y in op], dtype=float)
            run.add_many(t, v)
            ts.extend(t.tolist())
            vs.extend(v.tolist())
            t[:] = 7.0
            v[:] = 7.0
    got = run.take()
    if not ts:
        assert got is None
        return
    assert got[0].tobytes() == np.asarray(ts, dtype=float).tobytes()
    assert got[1].tobytes() == np.asarray(vs, dtype=float).tobytes()
    assert run.take() is None


@FAST
@given(st.lists(st.tuples(st.sampled_from(["array", "f8x1", "f8x3", "f4x2"]),
                          st.integers(1, 6), st.sampled_from([0.0, 0.0, 0.0, 0.004, 0.5]),
                          st.sampled_from([100.0, 100.0, 50.0])), min_size=1, max_size=10),
       st.integers(0, 2**31))
def test_coalesced_blocks_are_what_the_positional_runs_gave(blocks, seed) -> None:  # noqa: ANN001
    rng = np.random.default_rng(seed)
    old, new_out, run = _OldCoalescer(), [], None
    t_next = 10.0
    for kind_name, n, jump, fs in blocks:
        t0 = t_next + jump
        if kind_name == "array":
            part, kind = rng.normal(size=n), None
        else:
            dtype = "<f8" if kind_name.startswith("f8") else "<f4"
            axes = int(kind_name[-1])
            part = rng.normal(size=n * axes).astype(dtype).tobytes()
            kind = (np.dtype(dtype), axes, axes - 1)
        old.add(t0, fs, part, n, kind)
        if run is None or not run.extend(t0, fs, part, n, kind):
            if run is not None:
                new_out.append((run.t0_s, run.fs_hz, run.samples()))
            run = BlockRun(t0, fs, [part], n, kind)
        t_next = t0 + n / fs
    old.flush()
    new_out.append((run.t0_s, run.fs_hz, run.samples()))
    assert [(a, b, c.tobytes()) for a, b, c in new_out] == \
        [(a, b, c.tobytes()) for a, b, c in old.out]


_times = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([math.nan, math.inf, -math.inf]))


@FAST
@given(_times, _times, st.one_of(st.none(), _times), st.floats(0, 100), st.floats(0, 100))
def test_one_stamp_window_for_every_ingest_path(first, last, received, past, future) -> None:  # noqa: ANN001
    """The inline twin differed from the rule in one case only, a non-finite receive time (it
    refused the block, the rule does not judge it: no caller passes one, the replay passes
    None for a NaN log time and the node's clock is finite)."""
    got = stamps_plausible(first, last, received, past, future)
    assert got == _old_plausible_one(first, last, received, past, future)
    if (math.isfinite(first) and math.isfinite(last)  # (a planned block's stamps: finite)
            and (received is None or math.isfinite(received))):
        assert got == _old_plausible_inline(first, last, received, past, future)


@FAST
@given(st.lists(st.tuples(_times, _times), max_size=20), st.floats(0, 100), st.floats(0, 100))
def test_many_stamps_judged_as_before(pairs, past, future) -> None:  # noqa: ANN001
    t = np.array([p[0] for p in pairs], dtype=float)
    r = np.array([p[1] for p in pairs], dtype=float)
    got, want = plausible_many(t, r, past, future), _old_plausible_many(t, r, past, future)
    assert (got is None) == (want is None)
    if got is not None:
        assert got.tolist() == want.tolist()
        for i in range(len(t)):  # one-sample messages: the rule of one message
            assert bool(got[i]) == stamps_plausible(t[i], t[i], r[i], past, future) or \
                not math.isfinite(t[i])


def test_struct_layout_of_the_crafted_imu_is_what_the_row_decoder_reads() -> None:
    """(The generator's messages decode: a frame id and a stamp come back.)"""
    data = craft.imu_cdr("d_1", 123 * 10**9 + 5, 1.5)
    dec = decode_vectors([data], IMU)
    assert dec.names == ["d_1"] and dec.t_s[0] == (123 * 10**9 + 5) * 1e-9
    assert struct.unpack_from("<d", data, len(data) - 9 * 8 - 8)[0] == 1.5


# -- a chunk of blocks judged at once (Pipeline.plan_block_rows) --------------------------------
TOPIC = "/vivride/acceleration"  # (the default block topic, resolved)


def _calm(vehicle, speeds, f, amp):  # noqa: ANN001, ANN202
    from vivride_ros.pipeline import ComfortArrays

    z = np.zeros_like(speeds)
    return ComfortArrays(z + 0.1, z, z, 1650 / (speeds / 3.6), tuple("ok" for _ in speeds))


def _block_state(p) -> tuple:  # noqa: ANN001
    """Everything a block changes in a pipeline: counters, routing, refusals, the clocks'
    corrections and the runs held for the tracker."""
    runs = {sid: (r.t0_s, r.fs_hz, r.n, r.samples().tobytes()) for sid, r in p._blocks.items()}
    return (dict(p.counters), p.inputs.counters(), dict(p.inputs.routed), list(p._stamp_ids),
            p._last_stamp_offset_s, p._received_in, p.receive_clock.newest_s,
            repr(p.clocks.corrections(p._received_in)),
            repr([p.clocks.status(sid, p._received_in).values() for sid in p.sensors]), runs)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31), st.integers(2, 60), st.sampled_from([0.0, 0.0, 2.5, -40.0]),
       st.sampled_from([0.0, 1e-3, 0.3]))
def test_a_chunk_of_planned_blocks_judged_at_once_is_each_block_judged_in_turn(
        seed, n_blocks, clock_off_s, jitter_s) -> None:  # noqa: ANN001
    """Oracle: :meth:`Pipeline.add_serialized_block` of each block in turn (the per-message
    path, unchanged): the same data times, counters, refusals, clock state and runs. Blocks of 3 sensors on one topic, a sensor clock off by ``clock_off_s``
    (corrected once estimated), stamp jitter, some blocks stamped an hour off (refused), a
    receive time jumping ahead; both pipelines first learn the layouts from the same blocks."""
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.pipeline import Pipeline, PipelineConfig

    rng = np.random.default_rng(seed)
    sensors = [SensorConfig(f"s{k}", 100.0 * (k + 1)) for k in range(3)]
    rows, log_s = [], []
    for i in range(n_blocks + 6):
        k = i % 3
        t = 1000.0 + 0.1 * (i // 3) + rng.uniform(-jitter_s, jitter_s)
        off = 3600.0 if rng.random() < 0.05 else 0.0
        rows.append(craft.block_cdr(f"s{k}", int(round((t + off + clock_off_s * (k == 1))
                                                       * 1e9)), 10.0, rng.normal(size=10).tolist()))
        log_s.append(t + 0.05 + (30.0 if i > (n_blocks + 6) * 3 // 4 else 0.0))
    rows_a = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(len(rows), -1)
    r = np.array(log_s)
    pa, pb = (Pipeline(sensors, _calm, PipelineConfig()) for _ in range(2))
    for p in (pa, pb):  # the layouts learnt and planned (each sensor's first two blocks)
        for i in range(6):
            p.add_serialized_block(rows[i], TOPIC, received_s=float(r[i]))
    want = [pa.add_serialized_block(rows[i], TOPIC, received_s=float(r[i]))
            for i in range(6, len(rows))]
    planned = pb.plan_block_rows(rows_a[6:], TOPIC, r[6:])
    assert planned is not None
    got = [pb.take_planned_block(planned, i) for i in range(len(rows) - 6)]
    assert got == want
    assert _block_state(pb) == _block_state(pa)


def test_a_chunk_that_needs_the_general_path_is_left_to_it() -> None:
    """No plan (nothing done) for layouts not planned yet, a receive time not finite or going
    back: each block then goes through add_serialized_block."""
    from vivride_ros.estimation import SensorConfig
    from vivride_ros.pipeline import Pipeline, PipelineConfig

    p = Pipeline([SensorConfig("s0", 100.0)], _calm, PipelineConfig())
    rows = [craft.block_cdr("s0", int((1000 + 0.1 * i) * 1e9), 10.0, [0.0] * 10) for i in range(4)]
    rows_a = np.frombuffer(b"".join(rows), dtype=np.uint8).reshape(4, -1)
    r = 1000.05 + 0.1 * np.arange(4)
    assert p.plan_block_rows(rows_a, TOPIC, r) is None  # not planned yet
    for i in range(2):
        p.add_serialized_block(rows[i], TOPIC, received_s=float(r[i]))
    before = _block_state(p)
    assert p.plan_block_rows(rows_a, TOPIC, np.where([0, 1, 0, 0], np.nan, r)) is None
    assert p.plan_block_rows(rows_a, TOPIC, r - 3600.0) is None  # goes back
    assert _block_state(p) == before
    assert p.plan_block_rows(rows_a, TOPIC, r) is not None
