"""Serialized vector messages (sensor_msgs/Imu, geometry_msgs/AccelStamped) decoded many at a
time, as the pipeline takes them (pure, no ROS).

:func:`decode_vectors` decodes a chunk's messages once (CDR fast path on the (n, length) rows
of a chunk, :func:`~vivride_ros.bag.cdr_fast.decode_vector_rows`, else each message judged as
:func:`~vivride_ros.bag.cdr_fast.decode_imu` judges it); a replay computes the data times from
the decoded messages and later ingests slices of them (:meth:`DecodedVectors.rows`,
:func:`join_decoded`) without decoding them again.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from .bag.cdr_fast import decode_accel_stamped_many, decode_imu_many, decode_vector_rows
from .estimation.sensors import IMU

__all__ = ["BlockPlan", "PlannedBlocks", "block_keys", "DecodedVectors", "coded", "decode_vectors", "join_decoded"]


class BlockPlan(NamedTuple):
    """What every serialized AccelerationBlock of one layout on one topic gets
    (``Pipeline._block_plan``: decided from the layout alone): the sensor it is routed to, its
    rate (Hz), samples per axis ``n``, the time from its first to its last sample (s), where its
    samples are in the message (bytes ``samples_at:samples_stop``) and their ``kind``, (dtype,
    axes, vertical index: :func:`~vivride_ros.coalesce.decode_raw_samples`)."""

    sensor_id: str
    fs_hz: float
    n: int
    span_s: float
    samples_at: int
    samples_stop: int
    kind: tuple[Any, int, int]


class PlannedBlocks(NamedTuple):
    """A chunk's AccelerationBlocks, every one of a layout planned before
    (``Pipeline.plan_block_rows``): per block its plan, first sample's stamp (s, as sent) and
    receive time (s); ``size``: the bytes of one message, ``raw``: the chunk's bytes."""

    plans: list[BlockPlan]
    t0_s: list[float]
    received_s: list[float]
    size: int
    raw: bytes


def block_keys(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The layout keys of a chunk's little-endian AccelerationBlocks ((n, length) uint8 rows):
    ``BlockLayoutCache.key`` of each row, as (the distinct keys, each row's index into them);
    None when the rows are not all little-endian with one frame_id length."""
    n, size = rows.shape
    if n == 0 or size < 16 or not ((rows[:, 0] == 0) & (rows[:, 1] == 1)).all():
        return None
    flen = np.ascontiguousarray(rows[:, 12:16]).view("<u4").reshape(-1)
    klen = min((12 + int(flen[0]) + 7) & -8, size - 12)
    if not (flen == flen[0]).all() or klen <= 0:
        return None
    keys = np.ascontiguousarray(rows[:, 12:12 + klen]).view(np.dtype((np.void, klen)))
    uniq, inverse = np.unique(keys.reshape(-1), return_inverse=True)
    return uniq, inverse.reshape(-1)


def coded(frame_ids: Sequence[str]) -> tuple[list[str], np.ndarray]:
    """The distinct frame ids in order of first appearance, and each message's code into them
    (one pass over the ids)."""
    index = {frame: k for k, frame in enumerate(dict.fromkeys(frame_ids))}
    return list(index), np.fromiter(map(index.__getitem__, frame_ids), dtype=np.intp,
                                    count=len(frame_ids))


class DecodedVectors(NamedTuple):
    """``n`` serialized vector messages, decoded: the good ones' frame ids coded (message
    ``index[i]`` among the ``n`` has frame id ``names[codes[i]]``; every name used, in order of
    first appearance), stamps (s: ``stamp_ns * 1e-9``), (ax, ay, az) rows, m/s^2; and the bad
    ones' (index, reason), in order."""

    names: list[str]
    codes: np.ndarray
    t_s: np.ndarray
    accel: np.ndarray
    index: np.ndarray
    bad: list[tuple[int, str]]
    n: int

    def rows(self, start: int, stop: int) -> DecodedVectors:
        """Messages ``start:stop`` of the ``n`` (``0 <= start <= stop <= n``), as
        :func:`decode_vectors` of just those would give them (indices from ``start``)."""
        if start == 0 and stop == self.n:
            return self
        a, b = np.searchsorted(self.index, (start, stop)).tolist()
        codes = self.codes[a:b]
        names, codes = _first_appearance(self.names, codes)
        return DecodedVectors(names, codes, self.t_s[a:b], self.accel[a:b],
                              self.index[a:b] - start,
                              [(i - start, why) for i, why in self.bad if start <= i < stop],
                              stop - start)


def _first_appearance(names: list[str], codes: np.ndarray) -> tuple[list[str], np.ndarray]:
    """``names`` and ``codes`` reduced to the names used, in order of first appearance."""
    if len(names) <= 1 or not codes.size:
        return (names, codes) if codes.size else ([], codes)
    # the usual slice (every name used, first in their order): the running maximum of the
    # codes starts at 0, steps by at most 1 and ends at the last name (O(n), no sort)
    top = np.maximum.accumulate(codes)
    if top[0] == 0 and top[-1] == len(names) - 1 and (top[1:] - top[:-1] <= 1).all():
        return names, codes
    used, first = np.unique(codes, return_index=True)
    if used.size == len(names) and (np.diff(first) > 0).all():
        return names, codes  # (every name used, already in order of first appearance)
    order = used[np.argsort(first)]
    rank = np.full(len(names), -1, dtype=np.intp)
    rank[order] = np.arange(order.size)
    return [names[k] for k in order.tolist()], rank[codes]


def decode_vectors(datas: Sequence[bytes] | np.ndarray, type_name: str) -> DecodedVectors:
    """Many serialized Imu / AccelStamped messages (``type_name``; a chunk's (n, length) rows,
    usually all good and decoded at once, or a list of bytes), each judged as by
    :func:`~vivride_ros.bag.cdr_fast.decode_imu`."""
    n = len(datas)
    if isinstance(datas, np.ndarray):
        c = decode_vector_rows(datas, "Imu" if type_name == IMU else "AccelStamped")
        if c is not None:
            return DecodedVectors(c.names, c.codes, c.stamp_ns.astype(np.float64) * 1e-9,
                                  c.accel, np.arange(n), [], n)
    batch, bad = (decode_imu_many if type_name == IMU else decode_accel_stamped_many)(datas)
    keep = np.ones(n, dtype=bool)
    keep[[i for i, _ in bad]] = False
    names, codes = coded(batch.frame_ids)
    return DecodedVectors(names, codes, batch.stamp_ns.astype(np.float64) * 1e-9, batch.accel,
                          np.flatnonzero(keep), bad, n)


def join_decoded(parts: Sequence[DecodedVectors]) -> DecodedVectors:
    """Several :class:`DecodedVectors` one after the other as one (what decoding their
    messages together gives)."""
    if len(parts) == 1:
        return parts[0]
    names: dict[str, int] = {}
    codes, index, bad, offset = [], [], [], 0
    for p in parts:  # (each part's names in order of first appearance: so are the union's)
        remap = np.array([names.setdefault(x, len(names)) for x in p.names], dtype=np.intp)
        codes.append(remap[p.codes] if remap.size else p.codes)
        index.append(p.index + offset)
        bad.extend((i + offset, why) for i, why in p.bad)
        offset += p.n
    return DecodedVectors(list(names), np.concatenate(codes),
                          np.concatenate([p.t_s for p in parts]),
                          np.concatenate([p.accel for p in parts]).reshape(-1, 3),
                          np.concatenate(index), bad, offset)
