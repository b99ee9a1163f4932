"""Fast decoders for the two input types, straight from CDR bytes (no rclpy, no per-field objects).

rclpy's ``deserialize_message`` builds a full Python message (≈ 30-40 k msg/s); replay needs only a
few fields, so these read them with :mod:`struct` and :mod:`numpy` from the serialized bytes
(encapsulation header included, XCDR1 little- or big-endian as rclpy/Fast DDS write):

* :func:`decode_acceleration_block` — ``vivride_msgs/msg/AccelerationBlock``.
* :func:`decode_imu` — one ``sensor_msgs/msg/Imu``: frame id, stamp, linear acceleration.
* :func:`decode_imu_many` — many Imu messages at once, vectorised, each judged on its own;
  :func:`decode_imu_batch` — the same, raising on the first malformed one.
* :func:`decode_accel_stamped` / :func:`decode_accel_stamped_many` /
  :func:`decode_accel_stamped_batch` — ``geometry_msgs/msg/AccelStamped`` (header, then linear
  and angular acceleration), the same way.
* :func:`decode_stamped_vector` / :func:`decode_stamped_vector_many` — the anemometers'
  ``geometry_msgs/msg/Vector3Stamped`` (header, vector) and ``geometry_msgs/msg/TwistStamped``
  (header, then twist.linear and twist.angular: the layout of AccelStamped), the same way.
* :func:`decode_vector_rows` — the replay's usual chunk (messages of one length as rows, every
  one good and little-endian, frame ids of one length) at a fraction of the cost, the frame ids
  as codes into the distinct names; None for any other chunk (then the above judge each).

Malformed bytes raise :class:`CdrError` (a :class:`ValueError`) saying what is wrong and where.
CDR alignment is relative to the byte after the 4-byte encapsulation header.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

__all__ = [
    "CdrError",
    "AccelerationBlockFields",
    "ImuFields",
    "ImuBatch",
    "decode_acceleration_block",
    "BlockLayoutCache",
    "decode_imu",
    "decode_imu_batch",
    "decode_accel_stamped",
    "decode_accel_stamped_batch",
    "header_stamp_s",
    "decode_imu_many",
    "decode_accel_stamped_many",
    "CodedBatch",
    "decode_vector_rows",
    "decode_stamped_vector",
    "decode_stamped_vector_many",
]

_LE = struct.Struct("<iII")  # stamp.sec, stamp.nanosec, frame_id length
_BE = struct.Struct(">iII")
#: Imu after its header: orientation (4), orientation_covariance (9), angular_velocity (3),
#: its covariance (9), linear_acceleration (3), its covariance (9) — 37 float64.
_IMU_TAIL = 37 * 8
_IMU_ACCEL_FROM_END = (3 + 9) * 8
#: AccelStamped after its header: accel.linear (3), accel.angular (3) — 6 float64.
_ACCEL_TAIL = 6 * 8
_ACCEL_LINEAR_FROM_END = 6 * 8
#: Vector3Stamped after its header: vector (3 float64); TwistStamped: twist.linear (3),
#: twist.angular (3), as AccelStamped.
_VECTOR3_TAIL = 3 * 8


class CdrError(ValueError):
    """Serialized bytes that do not hold the expected message."""


class AccelerationBlockFields(NamedTuple):
    """The fields of one AccelerationBlock; ``samples`` is ``(n_samples, n_axes)``, read-only."""

    frame_id: str
    stamp_ns: int
    sample_rate_hz: float
    sequence: int
    axis_names: tuple[str, ...]
    samples: np.ndarray


class ImuFields(NamedTuple):
    """What replay needs of one sensor_msgs/Imu (acceleration in m/s², gravity included)."""

    frame_id: str
    stamp_ns: int
    ax: float
    ay: float
    az: float


class ImuBatch(NamedTuple):
    """Many Imu messages: ``frame_ids[i]``, ``stamp_ns[i]`` (int64), ``accel[i] = (ax, ay, az)``."""

    frame_ids: list[str]
    stamp_ns: np.ndarray
    accel: np.ndarray


class CodedBatch(NamedTuple):
    """Many messages of one kind whose frame ids are coded: message ``i`` has frame id
    ``names[codes[i]]`` (the distinct names in order of first appearance), ``stamp_ns[i]``
    (int64) and ``accel[i] = (ax, ay, az)``."""

    names: list[str]
    codes: np.ndarray
    stamp_ns: np.ndarray
    accel: np.ndarray


def _endian(data: bytes | memoryview) -> str:
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        head = bytes(data[:4]).hex() or "nothing"
        raise CdrError(f"not XCDR1 data (encapsulation header {head}, expected 0001 or 0000)")
    return "<" if data[1] == 1 else ">"


def _string(data: bytes, pos: int, end: str, what: str) -> tuple[str, int]:
    """A CDR string at relative offset ``pos`` (already aligned): (text, next offset)."""
    base = 4 + pos
    if base + 4 > len(data):
        raise CdrError(f"{what}: data ends at byte {len(data)} before the string length")
    (n,) = struct.unpack_from(end + "I", data, base)
    if n == 0 or base + 4 + n > len(data):
        raise CdrError(f"{what}: string of length {n} at byte {base} overruns {len(data)} bytes")
    if data[base + 3 + n] != 0:
        raise CdrError(f"{what}: string at byte {base} is not NUL-terminated")
    try:
        text = bytes(data[base + 4: base + 3 + n]).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CdrError(f"{what}: string at byte {base} is not UTF-8 ({exc.reason})") from None
    return text, pos + 4 + n


def header_stamp_s(data: bytes) -> float | None:
    """``header.stamp`` in seconds of a serialized message that starts with a std_msgs/Header
    (Imu, AccelStamped, AccelerationBlock), or None when the bytes are too short or not XCDR1."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec + nsec * 1e-9


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) & -n


def decode_acceleration_block(data: bytes) -> AccelerationBlockFields:
    """Decode a serialized ``vivride_msgs/msg/AccelerationBlock``.

    ``samples`` is a zero-copy, read-only view of ``data`` shaped ``(n_samples, len(axis_names))``;
    a sample count that is not a multiple of the axis count raises :class:`CdrError`.
    """
    end = _endian(data)
    size = len(data) - 4
    if size < 12:
        raise CdrError(f"AccelerationBlock: {len(data)} bytes is too short for a header")
    sec, nsec, _ = (_LE if end == "<" else _BE).unpack_from(data, 4)
    frame_id, pos = _string(data, 8, end, "AccelerationBlock header.frame_id")
    pos = _align(pos, 8)
    if pos + 16 > size:
        raise CdrError(f"AccelerationBlock: data ends at byte {len(data)} inside sample_rate_hz")
    rate, sequence, n_axes = struct.unpack_from(end + "dII", data, 4 + pos)
    pos += 16
    if n_axes > size:
        raise CdrError(f"AccelerationBlock: axis_names count {n_axes} exceeds the data")
    axes = []
    for i in range(n_axes):
        name, pos = _string(data, _align(pos, 4), end, f"AccelerationBlock axis_names[{i}]")
        axes.append(name)
    pos = _align(pos, 4)
    if pos + 4 > size:
        raise CdrError(f"AccelerationBlock: data ends at byte {len(data)} before samples")
    (n,) = struct.unpack_from(end + "I", data, 4 + pos)
    pos = _align(pos + 4, 8) if n else pos + 4
    if pos + 8 * n > size:
        raise CdrError(
            f"AccelerationBlock: {n} samples at byte {4 + pos} overrun {len(data)} bytes"
        )
    samples = np.frombuffer(data, dtype=end + "f8", count=n, offset=4 + pos)
    if n_axes == 0:
        if n:
            raise CdrError(f"AccelerationBlock: {n} samples but no axis_names")
        shaped = samples.reshape(0, 0)
    elif n % n_axes:
        raise CdrError(
            f"AccelerationBlock: {n} samples is not a multiple of {n_axes} axes {axes}"
        )
    else:
        shaped = samples.reshape(n // n_axes, n_axes)
    return AccelerationBlockFields(frame_id, sec * 1_000_000_000 + nsec, rate, sequence,
                                   tuple(axes), shaped)


class _BlockLayout:
    """What repeats between the blocks of one sensor (see :class:`BlockLayoutCache`)."""

    __slots__ = ("length", "head", "seq", "fixed_a", "fixed_b", "samples_at", "count", "dtype",
                 "shape", "frame_id", "rate", "axes", "stamp", "u32")

    def __init__(self, data: bytes, f: AccelerationBlockFields) -> None:
        end = "<" if data[1] == 1 else ">"
        (n_frame,) = struct.unpack_from(end + "I", data, 12)
        self.seq = 4 + _align(12 + n_frame, 8) + 8  # absolute offsets (the decoder's walk)
        pos = self.seq + 4  # relative offset after sample_rate_hz, sequence, axis count
        for _ in f.axis_names:
            pos = _align(pos, 4)
            (n,) = struct.unpack_from(end + "I", data, 4 + pos)
            pos += 4 + n
        pos = _align(pos, 4)
        self.count = f.samples.size
        pos = _align(pos + 4, 8) if self.count else pos + 4
        self.length = len(data)
        self.head = bytes(data[:2])
        self.fixed_a = bytes(data[12:self.seq])
        self.samples_at = 4 + pos
        self.fixed_b = bytes(data[self.seq + 4:self.samples_at])
        self.dtype = end + "f8"
        self.shape = f.samples.shape
        self.frame_id, self.rate, self.axes = f.frame_id, f.sample_rate_hz, f.axis_names
        self.stamp = _LE_STAMP if end == "<" else _BE_STAMP
        self.u32 = _LE_U32 if end == "<" else _BE_U32

    def rows_match(self, rows: np.ndarray) -> np.ndarray:
        """Which of the (n, length) uint8 message ``rows`` (of this layout's length) have this
        layout: :meth:`BlockLayoutCache.match`'s byte comparisons for each row at once."""
        return ((rows[:, :2] == np.frombuffer(self.head, np.uint8)).all(axis=1)
                & (rows[:, 12:self.seq] == np.frombuffer(self.fixed_a, np.uint8)).all(axis=1)
                & (rows[:, self.seq + 4:self.samples_at]
                   == np.frombuffer(self.fixed_b, np.uint8)).all(axis=1))

    def rows_fields(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The stamps (int64 ns) and samples ((n,) + shape) of ``rows`` of this layout, as
        :meth:`BlockLayoutCache.decode` reads them from each."""
        end = self.dtype[0]
        st = np.ascontiguousarray(rows[:, 4:12])
        stamp_ns = (st[:, :4].copy().view(end + "i4")[:, 0].astype(np.int64) * 1_000_000_000
                    + st[:, 4:].copy().view(end + "u4")[:, 0].astype(np.int64))
        raw = np.ascontiguousarray(rows[:, self.samples_at:self.samples_at + 8 * self.count])
        return stamp_ns, raw.view(self.dtype).reshape((len(rows),) + tuple(self.shape))


class BlockLayoutCache:
    """:func:`decode_acceleration_block` for streams of blocks that repeat their layout.

    A sensor's blocks differ only in stamp, sequence and samples: the bytes from the frame_id
    length to the sample rate, and from the axis count to the first sample, repeat, as does the
    message length. The decoder's result depends on no other bytes (the padding is never read),
    so a message whose length, encapsulation and those two byte ranges equal a layout learned
    before decodes to exactly what :func:`decode_acceleration_block` returns, reading only the
    stamp, the sequence and the samples. Anything else goes through
    :func:`decode_acceleration_block` (which raises :class:`CdrError` as before) and, when it
    decodes, is learned. Layouts are found by their frame_id and rate bytes (sensors that share
    a topic have one each); at most ``max_layouts`` are kept (then the cache starts afresh).
    """

    def __init__(self, max_layouts: int = 256) -> None:
        self._layouts: dict[bytes, _BlockLayout] = {}
        self._max = max_layouts

    @staticmethod
    def key(data: bytes) -> bytes:
        # frame_id length (in the encapsulation's byte order; only a lookup key, the layout
        # checks the bytes), frame_id and sample rate
        n = int.from_bytes(data[12:16], "little" if data[1:2] == b"\x01" else "big")
        return bytes(data[12:min(12 + ((12 + n + 7) & -8), len(data))])

    def match(self, data: bytes) -> _BlockLayout | None:
        """The learned layout ``data`` has (its stamp, sequence and samples are then read at the
        layout's offsets: ``stamp``, ``seq``, ``samples_at``, ``count``, ``dtype``), or None."""
        lay = self._layouts.get(self.key(data))
        if (lay is not None and len(data) == lay.length and data[:2] == lay.head
                and data[12:lay.seq] == lay.fixed_a
                and data[lay.seq + 4:lay.samples_at] == lay.fixed_b):
            return lay
        return None

    def decode(self, data: bytes) -> AccelerationBlockFields:
        """The fields of ``data`` (as :func:`decode_acceleration_block`)."""
        lay = self.match(data)
        if lay is not None:
            sec, nsec = lay.stamp.unpack_from(data, 4)
            (sequence,) = lay.u32.unpack_from(data, lay.seq)
            samples = np.frombuffer(data, dtype=lay.dtype, count=lay.count,
                                    offset=lay.samples_at).reshape(lay.shape)
            return AccelerationBlockFields(lay.frame_id, sec * 1_000_000_000 + nsec, lay.rate,
                                           sequence, lay.axes, samples)
        fields = decode_acceleration_block(data)
        if len(self._layouts) >= self._max:
            self._layouts.clear()
        self._layouts[self.key(data)] = _BlockLayout(data, fields)
        return fields


_LE_STAMP, _BE_STAMP = struct.Struct("<iI"), struct.Struct(">iI")
_LE_U32, _BE_U32 = struct.Struct("<I"), struct.Struct(">I")


def _decode_vector(data: bytes, what: str, tail: int, from_end: int) -> ImuFields:
    end = _endian(data)
    if len(data) < 16 + tail:
        raise CdrError(f"{what}: {len(data)} bytes is too short for an {what} message")
    sec, nsec, n = (_LE if end == "<" else _BE).unpack_from(data, 4)
    expected = 4 + _align(12 + n, 8) + tail
    if n == 0 or len(data) != expected:
        raise CdrError(f"{what}: {len(data)} bytes, expected {expected} for a frame_id of {n} bytes")
    frame_id, _ = _string(data, 8, end, f"{what} header.frame_id")
    ax, ay, az = struct.unpack_from(end + "3d", data, len(data) - from_end)
    return ImuFields(frame_id, sec * 1_000_000_000 + nsec, ax, ay, az)


def decode_imu(data: bytes) -> ImuFields:
    """Decode frame id, stamp and linear acceleration of a serialized ``sensor_msgs/msg/Imu``."""
    return _decode_vector(data, "Imu", _IMU_TAIL, _IMU_ACCEL_FROM_END)


def decode_accel_stamped(data: bytes) -> ImuFields:
    """Decode frame id, stamp and ``accel.linear`` of a serialized ``geometry_msgs/msg/AccelStamped``."""
    return _decode_vector(data, "AccelStamped", _ACCEL_TAIL, _ACCEL_LINEAR_FROM_END)


def decode_imu_batch(datas: Sequence[bytes]) -> ImuBatch:
    """Decode many serialized Imu messages at once (vectorised; frame ids decoded once each).

    Raises :class:`CdrError` naming the index of the first malformed message; use
    :func:`decode_imu_many` to keep the good ones.
    """
    batch, bad = decode_imu_many(datas)
    if bad:
        i, why = bad[0]
        raise CdrError(f"Imu message {i}: {why}")
    return batch


def decode_imu_many(datas: Sequence[bytes] | np.ndarray) -> tuple[ImuBatch, list[tuple[int, str]]]:
    """Decode many serialized Imu messages, each on its own: (the good ones in order, and
    ``(index, reason)`` of every malformed one). ``datas`` may be a (n, length) uint8 array of
    messages of one length (:class:`~vivride_ros.bag.mcap_io.MessageBatch` rows).

    Vectorised for little-endian messages; a message is good exactly when :func:`decode_imu`
    accepts it, and gives the same fields (a property the tests check), so one bad message costs
    one message, offline as live.
    """
    return _vector_batch(datas, "Imu", _IMU_TAIL, _IMU_ACCEL_FROM_END)


def decode_accel_stamped_many(datas: Sequence[bytes] | np.ndarray) -> tuple[ImuBatch, list[tuple[int, str]]]:
    """Decode many serialized AccelStamped messages (``accel`` = ``accel.linear``), each on its
    own, as :func:`decode_imu_many` does for Imu."""
    return _vector_batch(datas, "AccelStamped", _ACCEL_TAIL, _ACCEL_LINEAR_FROM_END)


def decode_accel_stamped_batch(datas: Sequence[bytes]) -> ImuBatch:
    """Decode many serialized AccelStamped messages at once; raises :class:`CdrError` naming the
    index of the first malformed message (:func:`decode_accel_stamped_many` keeps the good ones)."""
    batch, bad = decode_accel_stamped_many(datas)
    if bad:
        i, why = bad[0]
        raise CdrError(f"AccelStamped message {i}: {why}")
    return batch


def _frame_ids_of_rows(buf: np.ndarray, starts: np.ndarray, strlen: np.ndarray,
                       little: np.ndarray, frame_ids: list[str | None]) -> None:
    """The frame ids of the ``little`` messages at ``starts`` in ``buf`` into ``frame_ids``
    (each distinct one decoded once); a frame id that is not UTF-8 clears its ``little``."""
    idx = np.flatnonzero(little)
    lengths = strlen[idx]
    for n in np.unique(lengths).tolist():
        sel = idx[lengths == n]
        if n == 1:
            keys, inverse = [b""], np.zeros(len(sel), dtype=np.int64)
        elif n <= 9:  # up to 8 bytes: one integer per frame id
            raw = np.zeros((len(sel), 8), dtype=np.uint8)
            raw[:, :n - 1] = buf[(starts[sel] + 16)[:, None] + np.arange(n - 1)]
            uniq, inverse = np.unique(raw.view("<u8")[:, 0], return_inverse=True)
            keys = [int(u).to_bytes(8, "little")[:n - 1] for u in uniq.tolist()]
        else:
            raw = buf[(starts[sel] + 16)[:, None] + np.arange(n - 1)]
            uniq, inverse = np.unique(raw, axis=0, return_inverse=True)
            keys = [row.tobytes() for row in uniq]
        decoded: list[str | None] = []
        for key in keys:
            try:
                decoded.append(key.decode("utf-8"))
            except UnicodeDecodeError:
                decoded.append(None)
        inverse = inverse.reshape(-1)
        if len(sel) == len(frame_ids):
            frame_ids[:] = [decoded[v] for v in inverse.tolist()]
        else:
            for i, v in zip(sel.tolist(), inverse.tolist()):
                frame_ids[i] = decoded[v]
        bad = [k for k, name in enumerate(decoded) if name is None]
        if bad:
            little[sel[np.isin(inverse, bad)]] = False


#: The tail (after the header) and the offset of the acceleration from the end, by type name.
_VECTOR_LAYOUTS = {"Imu": (_IMU_TAIL, _IMU_ACCEL_FROM_END),
                   "AccelStamped": (_ACCEL_TAIL, _ACCEL_LINEAR_FROM_END),
                   "Vector3Stamped": (_VECTOR3_TAIL, _VECTOR3_TAIL),
                   "TwistStamped": (_ACCEL_TAIL, _ACCEL_LINEAR_FROM_END)}


def decode_vector_rows(rows: np.ndarray, what: str = "Imu") -> CodedBatch | None:
    """Imu (``what`` "Imu") or AccelStamped ("AccelStamped") messages as the (n, length) uint8
    rows of a chunk, when every row is a good little-endian message and all frame ids have one
    length: the fields :func:`decode_imu` / :func:`decode_accel_stamped` give each row, with the
    frame ids coded (:class:`CodedBatch`). None when any row is not such a message (big-endian,
    malformed, frame ids of several lengths or not UTF-8): the caller then judges each
    (:func:`decode_imu_many`), which this path equals wherever it answers."""
    head = _rows_head(rows, what)
    if head is None:
        return None
    fixed, strlen = head
    n = rows.shape[0]
    k = strlen - 1  # bytes of the frame id
    if k == 0:
        keys, codes = [b""], np.zeros(n, dtype=np.intp)
    else:
        words = (k + 7) // 8
        raw = np.zeros((n, 8 * words), dtype=np.uint8)
        raw[:, :k] = rows[:, 16:16 + k]
        w = raw.view("<u8")
        h = w[:, 0]  # the frame id itself up to 8 bytes; a hash of its words beyond, checked
        for j in range(1, words):
            h = h * np.uint64(0x100000001B3) ^ w[:, j]
        _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        if words > 1 and not (raw == raw[first[inverse]]).all():
            return None  # two frame ids of one hash (the general path tells them apart)
        order = np.argsort(first)  # the names in order of first appearance
        rank = np.empty(len(order), dtype=np.intp)
        rank[order] = np.arange(len(order))
        codes = rank[inverse]
        keys = [raw[i, :k].tobytes() for i in first[order].tolist()]
    try:
        names = [key.decode("utf-8") for key in keys]
    except UnicodeDecodeError:
        return None
    return CodedBatch(names, codes, *_rows_fields(rows, fixed, what))


def _rows_head(rows: np.ndarray, what: str) -> tuple[np.ndarray, int] | None:
    """The checks every row of (n, length) ``what`` messages must pass for the rows' decoders
    (little-endian; one frame id length, the message length it implies, and each row's NUL after
    its frame id): ``(sec/nsec/frame_id length as (n, 3) uint32, frame_id length)``, or None."""
    tail, _ = _VECTOR_LAYOUTS[what]
    n, length = rows.shape
    if n == 0 or length < 16 + tail or not ((rows[:, 0] == 0) & (rows[:, 1] == 1)).all():
        return None
    fixed = np.ascontiguousarray(rows[:, 4:16]).view("<u4")  # sec, nsec, frame_id length
    strlen = int(fixed[0, 2])
    if (strlen == 0 or 4 + _align(12 + strlen, 8) + tail != length
            or not (fixed[:, 2] == strlen).all() or not (rows[:, 15 + strlen] == 0).all()):
        return None
    return fixed, strlen


def _rows_fields(rows: np.ndarray, fixed: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (ns, int64) and the vector ((n, 3) float64) of rows that passed :func:`_rows_head`."""
    _, from_end = _VECTOR_LAYOUTS[what]
    stamps = fixed[:, 0].view("<i4").astype(np.int64) * 1_000_000_000 + fixed[:, 1]
    at = rows.shape[1] - from_end
    return stamps, np.ascontiguousarray(rows[:, at:at + 24]).view("<f8")


def _vector_batch(datas: Sequence[bytes] | np.ndarray, what: str, tail: int,
                  from_end: int) -> tuple[ImuBatch, list[tuple[int, str]]]:
    count = len(datas)
    if count == 0:
        return ImuBatch([], np.zeros(0, np.int64), np.zeros((0, 3))), []
    if isinstance(datas, np.ndarray):
        coded = decode_vector_rows(datas, what)
        if coded is not None:
            names = coded.names
            return ImuBatch([names[c] for c in coded.codes.tolist()], coded.stamp_ns,
                            coded.accel), []
    rows = isinstance(datas, np.ndarray)  # (n, length) uint8: messages of one length
    if rows and datas.shape[1] < 16 + tail:
        datas, rows = [r.tobytes() for r in datas], False
    if rows:
        buf = np.ascontiguousarray(datas).reshape(-1)
        slens = lens = np.full(count, datas.shape[1], dtype=np.int64)
        ok = np.ones(count, dtype=bool)
        starts = np.arange(count, dtype=np.int64) * datas.shape[1]
    else:
        lens = np.fromiter(map(len, datas), dtype=np.int64, count=count)
        ok = lens >= 16 + tail
        safe = [d if good else bytes(16 + tail) for d, good in zip(datas, ok.tolist())]
        slens = np.where(ok, lens, 16 + tail)
        buf = np.frombuffer(b"".join(safe), dtype=np.uint8)
        starts = np.zeros(count, dtype=np.int64)
        np.cumsum(slens[:-1], out=starts[1:])
    little = ok & (buf[starts] == 0) & (buf[starts + 1] == 1)
    fixed = buf[starts[:, None] + np.arange(4, 16)].copy().view("<u4")  # sec, nsec, strlen
    strlen = fixed[:, 2].astype(np.int64)
    expected = 4 + ((12 + strlen + 7) & -8) + tail
    little &= (expected == slens) & (strlen > 0)
    nul = np.zeros(count, dtype=bool)
    idx = np.flatnonzero(little)
    nul[idx] = buf[starts[idx] + 15 + strlen[idx]] == 0
    little &= nul
    names: dict[bytes, str | None] = {}
    frame_ids: list[str | None] = [None] * count
    if rows:
        _frame_ids_of_rows(buf, starts, strlen, little, frame_ids)
    for i, n in ([] if rows else zip(np.flatnonzero(little).tolist(), strlen[little].tolist())):
        key = datas[i][16: 15 + n]
        name = names.get(key, "")
        if name == "":
            try:
                name = bytes(key).decode("utf-8")
            except UnicodeDecodeError:
                name = None
            names[key] = name
        frame_ids[i] = name
        if name is None:
            little[i] = False
    stamps = fixed[:, 0].view("<i4").astype(np.int64) * 1_000_000_000 + fixed[:, 1]
    accel = buf[(starts + slens - from_end)[:, None] + np.arange(24)].copy()
    accel = accel.view("<f8").reshape(count, 3)
    bad: list[tuple[int, str]] = []
    good = little.copy()
    for i in np.flatnonzero(~little).tolist():
        try:  # the reference decoder: big-endian data, or the exact reason of a bad message
            f = _decode_vector(datas[i].tobytes() if rows else datas[i], what, tail, from_end)
        except CdrError as exc:
            bad.append((i, str(exc)))
            continue
        frame_ids[i] = f.frame_id
        stamps[i] = f.stamp_ns
        accel[i] = (f.ax, f.ay, f.az)
        good[i] = True
    if bad:
        bad.sort()
    sel = np.flatnonzero(good)
    return (ImuBatch([frame_ids[i] for i in sel.tolist()], stamps[sel], accel[sel]),  # type: ignore[misc]
            bad)


def decode_stamped_vector(data: bytes, what: str) -> ImuFields:
    """Frame id, stamp and the vector of a serialized ``geometry_msgs/msg/Vector3Stamped``
    (``what`` "Vector3Stamped": ``vector``) or ``TwistStamped`` ("TwistStamped":
    ``twist.linear``), in the ``ax, ay, az`` fields (the anemometers' wind velocity, m/s)."""
    if what not in ("Vector3Stamped", "TwistStamped"):
        raise ValueError(f"what: Vector3Stamped or TwistStamped, got {what!r}")
    tail, from_end = _VECTOR_LAYOUTS[what]
    return _decode_vector(data, what, tail, from_end)


def decode_stamped_vector_rows(rows: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Vector3Stamped / TwistStamped messages (``what``) as the (n, length) uint8 rows of
    messages of one length, when every row is a good little-endian message whose frame id (of
    one length in all rows) is ASCII: ``(stamp_ns int64 (n,), vector (n, 3) float64)``, the
    fields :func:`decode_stamped_vector` gives each row (the frame ids are checked, not
    returned: the anemometers' path). None when any row is not such a message: the caller then
    judges each (:func:`decode_stamped_vector_many`), which this path equals wherever it
    answers."""
    head = _rows_head(rows, what)
    if head is None:
        return None
    fixed, strlen = head
    if strlen > 1 and (rows[:, 16:15 + strlen] >= 0x80).any():  # (ASCII is UTF-8)
        return None
    return _rows_fields(rows, fixed, what)


def decode_stamped_vector_many(datas: Sequence[bytes] | np.ndarray, what: str
                               ) -> tuple[ImuBatch, list[tuple[int, str]]]:
    """Many Vector3Stamped / TwistStamped messages (``what``), each judged on its own exactly as
    :func:`decode_stamped_vector` judges it, vectorised as :func:`decode_imu_many`."""
    if what not in ("Vector3Stamped", "TwistStamped"):
        raise ValueError(f"what: Vector3Stamped or TwistStamped, got {what!r}")
    tail, from_end = _VECTOR_LAYOUTS[what]
    return _vector_batch(datas, what, tail, from_end)
