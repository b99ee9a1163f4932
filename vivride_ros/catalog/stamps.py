"""What each file holds of each sensor on the header-stamp clock, gathered by the scan's one pass,
and the conflict rule judged on it (pure; no Dask, no file reading here).

A *stream* is one sensor's messages in one file: one topic and one header ``frame_id``. Its
sketch (:class:`StreamSketch`) holds the first and last header stamp, the sample period (the
median spacing of its stamps: the sample period of sensor_msgs/Imu, the block length of
AccelerationBlock), the stamps and digests of its messages within :data:`EDGE_NS` of either end,
and per :data:`BUCKET_NS` of the stamp clock (aligned to the UTC epoch) the count and the sum of
its messages' digests (a multiset digest: equal for the same messages in any order).

**The rule.** Two files' streams of one sensor whose stamp spans share more than one sample
period conflict when a message of the later file in the shared time is not a message of the
earlier file (the same bytes) although the earlier file holds a sample of that sensor at that
time: a message stamped within half a sample period of it (:func:`first_sample_conflict`). So
another phase of the sample grid, a clock shifted by a few ms, a re-sampled copy or other values
at the same stamps conflict; an exact duplicate, an overlapping split (the same bytes) and a
file that fills the other's drop-outs (no sample of the earlier file near its messages) do not.

**The cost.** No pass over the data beyond the scan: buckets that both files cover whole are
compared by their sums; the shared time's partial buckets at its ends, and buckets whose sums
differ, are judged exactly on the edge lists where both files hold them there; only the
windows left (``unsettled``) need the messages, read by :func:`~vivride_ros.catalog.conflicts.
read_windows` from the two files over those windows' log times alone.
"""

from __future__ import annotations

import bisect
import hashlib
import struct
from collections.abc import Hashable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

#: Width of a sketch bucket on the header-stamp clock, ns.
BUCKET_NS = 10 * 10**9
#: Messages stamped within this long of a stream's first or last stamp are kept exactly, ns
#: (at most BUCKET_NS: the tail is kept as the last two buckets' messages).
EDGE_NS = 10 * 10**9
#: At most this many messages per stream end are kept exactly (the covered time ends there).
EDGE_MAX = 20_000
#: Stamps used for the sample period (the median spacing of the first of them).
PERIOD_STAMPS = 257

_MOD = 1 << 128

Key = tuple[str, str]  # (topic, frame_id)


def parse_header(data: bytes) -> tuple[int, str, int] | None:
    """(stamp ns, frame_id, length of the header's bytes) of a serialized message that starts
    with a std_msgs/Header (CDR, either byte order); None when it does not."""
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        return None
    fmt = "<iII" if data[1] == 1 else ">iII"
    sec, nsec, n = struct.unpack_from(fmt, data, 4)
    if n == 0 or 16 + n > len(data) or nsec >= 10**9:
        return None
    frame = data[16:16 + n - 1].decode("utf-8", "replace")
    return sec * 10**9 + nsec, frame, 16 + n


def digest(data: bytes) -> bytes:
    """The message's 128-bit digest (blake2b of all its bytes)."""
    return hashlib.blake2b(data, digest_size=16).digest()


@dataclass
class StreamSketch:
    """One sensor's messages in one file on the stamp clock (see the module), in arrays (a few
    tens of bytes per bucket and per edge message)."""

    first_ns: int
    last_ns: int
    count: int
    period_ns: int  # median stamp spacing (0: one message)
    bucket_index: np.ndarray  # int64, sorted: stamp // BUCKET_NS of the buckets with messages
    bucket_count: np.ndarray  # int64: their messages
    bucket_sum: np.ndarray  # (n, 16) uint8: their digests' sum mod 2^128, little-endian
    bucket_log: np.ndarray  # (n, 2) int64: their first and last log time
    head_ns: np.ndarray  # int64 stamps of every message stamped < head_to_ns, sorted
    head_digest: np.ndarray  # (n, 16) uint8: their digests
    head_to_ns: int
    tail_ns: np.ndarray  # ... of every message stamped >= tail_from_ns
    tail_digest: np.ndarray
    tail_from_ns: int

    def bucket(self, k: int) -> tuple[int, bytes]:
        """(messages, digest sum) of bucket ``k`` ((0, b"") when empty)."""
        i = int(np.searchsorted(self.bucket_index, k))
        if i < len(self.bucket_index) and self.bucket_index[i] == k:
            return int(self.bucket_count[i]), self.bucket_sum[i].tobytes()
        return 0, b""

    def covers_exactly(self, lo: int, hi: int) -> list[tuple[int, bytes]] | None:
        """The exact (stamp, digest) list of [lo, hi] when an edge list holds all of it."""
        if lo >= self.first_ns and hi < self.head_to_ns:
            return [(int(t), d.tobytes()) for t, d in zip(self.head_ns, self.head_digest)]
        if lo >= self.tail_from_ns:
            return [(int(t), d.tobytes()) for t, d in zip(self.tail_ns, self.tail_digest)]
        return None

    def log_range(self, lo: int, hi: int) -> tuple[int, int] | None:
        """The log times of the messages stamped in [lo, hi], as far as the buckets tell."""
        a, b = np.searchsorted(self.bucket_index, [lo // BUCKET_NS, hi // BUCKET_NS + 1])
        if b <= a:
            return None
        return int(self.bucket_log[a:b, 0].min()), int(self.bucket_log[a:b, 1].max())


def _edge(rows: list[tuple[int, bytes]]) -> tuple[np.ndarray, np.ndarray]:
    ns = np.array([t for t, _ in rows], dtype=np.int64)
    d = np.frombuffer(b"".join(x for _, x in rows), dtype=np.uint8).reshape(-1, 16)
    return ns, d


_LE = struct.Struct("<iII")
_BE = struct.Struct(">iII")


class _Acc:
    """One stream's sketch while its file is read (the current bucket kept apart: messages come
    mostly in stamp order)."""

    __slots__ = ("first", "last", "count", "stamps", "buckets", "head", "top", "top_list",
                 "below", "tail_lost", "k", "kn", "ksum", "klo", "khi")

    def __init__(self, stamp: int) -> None:
        self.first = self.last = stamp
        self.count = 0
        self.stamps: list[int] = []
        self.buckets: dict[int, list[int]] = {}
        self.head: list[tuple[int, bytes]] = []
        # the tail: the messages of the highest bucket and of the one below it (EDGE_NS is at
        # most BUCKET_NS: the last EDGE_NS lie in those two)
        self.top = stamp // BUCKET_NS
        self.top_list: list[tuple[int, bytes]] = []
        self.below: list[tuple[int, bytes]] = []
        self.tail_lost = -(1 << 62)  # the largest stamp dropped from the tail by its bound
        self.k: int | None = None  # the current bucket: index, messages, digest sum, log times
        self.kn = self.ksum = self.klo = self.khi = 0

    def flush(self) -> None:
        """The current bucket into the others."""
        if self.k is None:
            return
        b = self.buckets.get(self.k)
        if b is None:
            self.buckets[self.k] = [self.kn, self.ksum % _MOD, self.klo, self.khi]
        else:
            b[0] += self.kn
            b[1] = (b[1] + self.ksum) % _MOD
            b[2], b[3] = min(b[2], self.klo), max(b[3], self.khi)
        self.k = None


class Sketcher:
    """Builds the sketches of one file's streams message by message (in the scan's pass)."""

    def __init__(self) -> None:
        self._acc: dict[tuple[str, bytes], _Acc] = {}  # (topic, frame_id's bytes)

    def add(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """One message (:func:`parse_header`'s rule: no header, not sketched)."""
        if len(data) < 16 or data[0] != 0:
            return
        e = data[1]
        if e == 1:
            sec, nsec, n = _LE.unpack_from(data, 4)
        elif e == 0:
            sec, nsec, n = _BE.unpack_from(data, 4)
        else:
            return
        if n == 0 or 16 + n > len(data) or nsec >= 1_000_000_000:
            return
        stamp = sec * 1_000_000_000 + nsec
        key = (topic, bytes(data[16:15 + n]))
        a = self._acc.get(key)
        if a is None:
            a = self._acc[key] = _Acc(stamp)
        d = hashlib.blake2b(data, digest_size=16).digest()
        a.count += 1
        if stamp < a.first:
            a.first = stamp
        elif stamp > a.last:
            a.last = stamp
        if a.count <= PERIOD_STAMPS:
            a.stamps.append(stamp)
        k = stamp // BUCKET_NS
        v = int.from_bytes(d, "little")
        if k == a.k:
            a.kn += 1
            a.ksum += v
            if log_time_ns < a.klo:
                a.klo = log_time_ns
            elif log_time_ns > a.khi:
                a.khi = log_time_ns
        else:
            a.flush()
            a.k, a.kn, a.ksum, a.klo, a.khi = k, 1, v, log_time_ns, log_time_ns
        if stamp < a.first + EDGE_NS:
            a.head.append((stamp, d))
            if len(a.head) > 2 * EDGE_MAX:
                a.head = sorted(a.head)[:EDGE_MAX + 1]
        if k == a.top:
            a.top_list.append((stamp, d))
            if len(a.top_list) > EDGE_MAX:  # (bounded: the exact tail covers less)
                a.top_list.sort()
                a.tail_lost = max(a.tail_lost, a.top_list.pop(0)[0])
                a.below = []
        elif k > a.top:
            a.below = a.top_list if k == a.top + 1 else []
            a.top, a.top_list = k, [(stamp, d)]
        elif k == a.top - 1:
            a.below.append((stamp, d))
            if len(a.below) > EDGE_MAX:
                a.below.sort()
                a.tail_lost = max(a.tail_lost, a.below.pop(0)[0])

    def sketches(self) -> dict[Key, StreamSketch]:
        out = {}
        for (topic, frame), a in self._acc.items():
            a.flush()
            key = (topic, frame.decode("utf-8", "replace"))
            s = sorted(a.stamps)
            gaps = sorted(y - x for x, y in zip(s, s[1:]) if y > x)
            period = gaps[len(gaps) // 2] if gaps else 0
            head = sorted(x for x in a.head if x[0] < a.first + EDGE_NS)
            head_to = a.first + EDGE_NS
            if len(head) > EDGE_MAX:  # (bounded: the exact list covers less)
                head_to, head = head[EDGE_MAX][0], head[:EDGE_MAX]
                head = [x for x in head if x[0] < head_to]
            tail_from = max(a.last - EDGE_NS, a.tail_lost + 1)  # (bounded: covers less)
            tail = sorted(x for x in a.below + a.top_list if x[0] >= tail_from)
            keys = sorted(a.buckets)
            b = [a.buckets[k] for k in keys]
            sums = b"".join(v[1].to_bytes(16, "little") for v in b)
            out[key] = StreamSketch(
                a.first, a.last, a.count, period, np.array(keys, dtype=np.int64),
                np.array([v[0] for v in b], dtype=np.int64),
                np.frombuffer(sums, dtype=np.uint8).reshape(-1, 16),
                np.array([(v[2], v[3]) for v in b], dtype=np.int64).reshape(-1, 2),
                *_edge(head), head_to, *_edge(tail), tail_from)
        return out


def first_sample_conflict(earlier: Iterable[tuple[int, Hashable]],
                          later: Iterable[tuple[int, Hashable]], period_ns: int, lo: int,
                          hi: int) -> int | None:
    """The stamp (ns) of the first message of ``later`` stamped in [lo, hi] that ``earlier``
    does not hold (its bytes, or their digest) while ``earlier`` holds a message stamped within
    ``period_ns``/2 of it: the same sensor sampled at the same time, differently; None when
    there is none. Both are (stamp, bytes or digest) of one stream."""
    e = sorted(earlier, key=lambda x: x[0])
    stamps = [s for s, _ in e]
    held = {v for _, v in e}
    half = period_ns // 2
    for stamp, v in sorted(later, key=lambda x: x[0]):
        if stamp < lo or stamp > hi or v in held:
            continue
        j = bisect.bisect_left(stamps, stamp - half)
        if j < len(stamps) and stamps[j] <= stamp + half:
            return stamp
    return None


@dataclass(frozen=True)
class Window:
    """A stretch of one stream's shared time that the sketches cannot settle (stamps, ns)."""

    topic: str
    frame_id: str
    lo_ns: int
    hi_ns: int
    period_ns: int


@dataclass
class Verdict:
    """What the sketches say of two files: the first conflict they prove (stamp ns, topic,
    frame_id) and the windows before it that only the messages can settle."""

    conflict: tuple[int, str, str] | None
    unsettled: list[Window]


def compare_sketches(earlier: dict[Key, StreamSketch], later: dict[Key, StreamSketch]
                     ) -> Verdict:
    """Judge two files by :func:`first_sample_conflict` as far as their sketches allow (see the
    module): over each common stream's shared stamp time (when longer than one sample period),
    bucket by bucket in stamp order."""
    found: tuple[int, str, str] | None = None
    windows: list[Window] = []
    for key in sorted(set(earlier) & set(later)):
        a, b = earlier[key], later[key]
        lo, hi = max(a.first_ns, b.first_ns), min(a.last_ns, b.last_ns)
        period = max(a.period_ns, b.period_ns)
        if hi - lo <= period:
            continue  # (touching ends: no shared sample time)
        for k in range(lo // BUCKET_NS, hi // BUCKET_NS + 1):
            s, e = max(lo, k * BUCKET_NS), min(hi, (k + 1) * BUCKET_NS - 1)
            if found is not None and s > found[0]:
                break
            whole = all(x.first_ns <= k * BUCKET_NS and x.last_ns >= (k + 1) * BUCKET_NS - 1
                        for x in (a, b))
            if whole and a.bucket(k) == b.bucket(k):
                continue  # the same messages
            ea, eb = a.covers_exactly(s, e), b.covers_exactly(s, e)
            if ea is None or eb is None:
                windows.append(Window(key[0], key[1], s, e, period))
                continue
            t = first_sample_conflict(ea, eb, period, s, e)
            if t is not None:
                if found is None or t < found[0]:
                    found = (t, key[0], key[1])
                break
    if found is not None:
        windows = [w for w in windows if w.lo_ns <= found[0]]
    return Verdict(found, sorted(windows, key=lambda w: w.lo_ns))


def log_span(sketches: Sequence[dict[Key, StreamSketch]], windows: Sequence[Window]
             ) -> tuple[int, int] | None:
    """The log times over which the files' messages of ``windows`` were logged (from the
    buckets)."""
    spans = [r for w in windows for sk in sketches if (w.topic, w.frame_id) in sk
             for r in [sk[(w.topic, w.frame_id)].log_range(w.lo_ns, w.hi_ns)] if r is not None]
    if not spans:
        return None
    return min(a for a, _ in spans), max(b for _, b in spans)
