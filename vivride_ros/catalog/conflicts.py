"""Recordings of the same time that disagree: found before any slice runs, then refused or
resolved (``--on-conflict``).

Two files *conflict* when they hold, for one sensor, different samples of one time: a message
on the same topic with the same header (``frame_id`` and ``stamp``: the sensor and the time of
its first sample) whose bytes differ. Two recordings of the same data (a duplicate file, an
overlapping split: the same bytes) do not conflict and are merged message by message as before.
Only files whose log-time ranges overlap are compared, over that overlap (plus a margin for
messages logged late), one Dask task per pair, each holding at most the messages of the margin
(:func:`first_conflict`).

Policies: ``refuse`` (the default: the command exits 2 naming both files and the first
conflicting time), ``first`` (the earlier file's data wins: the later file's messages logged in
the time both files cover are left out), ``skip-later`` (the later file is left out whole).
The earlier file is the one first in the archive's order (first log time, then the order of
the PATH arguments and names within a directory).
"""

from __future__ import annotations

import heapq
import struct
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from ..bag.storage import BagReadError, ReadReport, read_messages

POLICIES = ("refuse", "first", "skip-later")

#: Messages logged up to this long after the same header's message in the other file are still
#: compared with it (a late delivery), ns.
MARGIN_NS = 60 * 10**9


@dataclass(frozen=True)
class Conflict:
    """The first disagreement between an earlier and a later file."""

    path: str  # the later file
    other: str  # the earlier file
    time_unix_s: float  # header stamp of the first message of one sensor and time that differs
    topic: str
    frame_id: str
    from_ns: int  # the time both files cover (log time)
    to_ns: int

    def describe(self) -> str:
        import datetime

        when = datetime.datetime.fromtimestamp(self.time_unix_s, datetime.timezone.utc)
        return (f"{self.path} and {self.other} hold different data of sensor "
                f"'{self.frame_id}' on {self.topic} at {when.isoformat(timespec='milliseconds').replace('+00:00', 'Z')}"
                f" ({self.time_unix_s:.3f} s)")


def header_key(data: bytes) -> bytes | None:
    """The bytes of a serialized message up to the end of its std_msgs/Header (encapsulation,
    stamp, frame_id): equal for two messages of one sensor and one time. None when the bytes
    do not hold a header."""
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        return None
    (n,) = struct.unpack_from("<I" if data[1] == 1 else ">I", data, 12)
    if n == 0 or 16 + n > len(data):
        return None
    return bytes(data[:16 + n])


def overlapping_pairs(spans: Sequence[tuple[int, int]]) -> list[tuple[int, int, int, int]]:
    """(earlier, later, from_ns, to_ns) for every two files (by index into ``spans``: their
    (first, last) log times, in archive order, by first time) whose log-time ranges overlap.
    A sweep: only the files still running at a file's start are compared with it."""
    out = []
    active: list[int] = []  # earlier files whose range reaches the current file's start
    for j, (a2, b2) in enumerate(spans):
        active = [i for i in active if spans[i][1] >= a2]
        for i in active:
            a1, b1 = spans[i]
            out.append((i, j, max(a1, a2), min(b1, b2)))
        active.append(j)
    return out


def first_conflict(earlier: str, later: str, topics: Sequence[str], from_ns: int,
                   to_ns: int) -> tuple[float, str, str] | None:
    """(header stamp s, topic, frame_id) of the first message of ``later`` logged in
    [from_ns - margin, to_ns + margin] whose header matches a message of ``earlier`` within the
    margin and whose bytes differ; None when they agree (a Dask task). Memory: the messages of
    one margin. A file that cannot be read to the end is compared as far as it reads (the scan
    names it damaged)."""
    try:
        return _first_conflict(earlier, later, topics, from_ns, to_ns)
    except (BagReadError, OSError, ValueError):
        return None


def _first_conflict(earlier: str, later: str, topics: Sequence[str], from_ns: int,
                    to_ns: int) -> tuple[float, str, str] | None:
    lo, hi = from_ns - MARGIN_NS, to_ns + MARGIN_NS

    def stream(path: str, tag: int) -> Iterator[tuple[int, int, Any]]:
        for m in read_messages(path, topics=list(topics), report=ReadReport()):
            if m.log_time_ns < lo:
                continue
            if m.log_time_ns > hi:
                return
            yield m.log_time_ns, tag, m

    seen: dict[tuple[str, bytes], tuple[int, bytes]] = {}  # (topic, header) -> (file, bytes)
    order: deque[tuple[int, tuple[str, bytes]]] = deque()
    for t, tag, m in heapq.merge(stream(earlier, 0), stream(later, 1), key=lambda x: (x[0], x[1])):
        while order and order[0][0] < t - MARGIN_NS:
            _, k = order.popleft()
            seen.pop(k, None)
        h = header_key(m.data)
        if h is None:
            continue
        key = (m.topic, h)
        data = bytes(m.data)
        got = seen.get(key)
        if got is None:
            seen[key] = (tag, data)
            order.append((t, key))
        elif got[0] != tag and got[1] != data:
            (sec, nsec) = struct.unpack_from("<iI" if h[1] == 1 else ">iI", h, 4)
            (n,) = struct.unpack_from("<I" if h[1] == 1 else ">I", h, 12)
            frame = h[16:16 + n - 1].decode("utf-8", "replace")
            return sec + nsec * 1e-9, m.topic, frame
    return None


@dataclass
class Resolution:
    """What a policy made of the conflicts: files left out, spans of files left out."""

    skipped: set[str]
    drops: tuple[tuple[str, int, int], ...]
    report: list[dict[str, Any]]


def resolve(conflicts: Sequence[Conflict], policy: str) -> Resolution:
    """Apply ``first`` or ``skip-later`` to the conflicts found (``conflicts`` in archive order
    of their later file): ``skip-later`` leaves out every later file that conflicts with an
    earlier file not itself left out; ``first`` leaves out each later file's messages logged
    in the time it shares with a file it conflicts with. The report lists each (summary.json's
    ``conflicts``)."""
    if policy not in ("first", "skip-later"):
        raise ValueError(f"--on-conflict: one of first, skip-later (got {policy!r})")
    skipped: set[str] = set()
    drops: list[tuple[str, int, int]] = []
    report: list[dict[str, Any]] = []
    for c in conflicts:
        row = {"path": c.path, "with": c.other, "first_conflict_unix_s": c.time_unix_s,
               "topic": c.topic, "frame_id": c.frame_id, "policy": policy}
        if policy == "skip-later":
            if c.other in skipped or c.path in skipped:
                continue  # (its earlier file is left out, or it already is)
            skipped.add(c.path)
            row.update(dropped="the whole file")
        else:
            drops.append((c.path, c.from_ns, c.to_ns))
            row.update(dropped="its data over the time both cover",
                       dropped_from_unix_s=c.from_ns * 1e-9, dropped_to_unix_s=c.to_ns * 1e-9)
        report.append(row)
    return Resolution(skipped, tuple(drops), report)
