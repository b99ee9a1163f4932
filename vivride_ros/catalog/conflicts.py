"""Recordings of the same time that disagree: found before any slice runs, then refused or
resolved (``--on-conflict``).

Two files *conflict* when they hold, for one sensor (topic and header ``frame_id``), different
samples of one time: a message of the later file that the earlier file does not hold although
it holds a sample of that sensor stamped within half a sample period of it (the rule, and how
it is judged on the scan's sketches without another pass over the data, in :mod:`.stamps`).
Two recordings of the same data (a duplicate file, an overlapping split: the same bytes) do not
conflict and are merged message by message as before. Files whose log-time ranges overlap are
compared (:func:`pair_conflict`, one Dask task per pair, on the sketches the scan left on the
cluster); the few windows the sketches cannot settle are read from the two files.

Policies: ``refuse`` (the default: the command exits 2 naming both files and the first
conflicting time), ``first`` (the earlier file's data wins: the later file's messages logged in
the time both files cover are left out), ``skip-later`` (the later file is left out whole).
The earlier file is the one first in the archive's order (first log time, then the order of
the PATH arguments and names within a directory).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..bag.storage import BagReadError, ReadReport, read_messages
from .stamps import (Key, Sketcher, StreamSketch, Window, compare_sketches, first_sample_conflict,
                     log_span, parse_header)

POLICIES = ("refuse", "first", "skip-later")

#: Messages logged up to this long before or after the windows' are still read with them (a
#: late delivery), ns.
MARGIN_NS = 60 * 10**9
#: Windows the sketches leave unsettled read per pass over a pair (bounded memory).
WINDOWS_PER_READ = 16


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


def pair_conflict(earlier: str, later: str, topics: Sequence[str],
                  sk_earlier: dict[Key, StreamSketch], sk_later: dict[Key, StreamSketch]
                  ) -> tuple[float, str, str] | None:
    """(stamp s, topic, frame_id) of the first conflict of ``later`` with ``earlier`` by the
    rule of :mod:`.stamps`, from their scans' sketches, reading the files only over the windows
    the sketches leave unsettled (a Dask task then); None when they agree."""
    v = compare_sketches(sk_earlier, sk_later)
    found = v.conflict
    todo = v.unsettled
    while todo:  # (a group of windows per read: bounded memory)
        group, todo = todo[:WINDOWS_PER_READ], todo[WINDOWS_PER_READ:]
        got = read_windows(earlier, later, topics, group, log_span([sk_earlier, sk_later], group))
        if got is not None:
            if found is None or got[0] < found[0]:
                found = got
            break
    return None if found is None else (found[0] * 1e-9, found[1], found[2])


def needs_read(sk_earlier: dict[Key, StreamSketch], sk_later: dict[Key, StreamSketch]) -> bool:
    """Whether :func:`pair_conflict` of these sketches reads the files (else it is immediate)."""
    return bool(compare_sketches(sk_earlier, sk_later).unsettled)


def read_windows(earlier: str, later: str, topics: Sequence[str], windows: Sequence[Window],
                 log: tuple[int, int] | None) -> tuple[int, str, str] | None:
    """The first conflict (stamp ns, topic, frame_id) in ``windows`` from the two files'
    messages themselves (logged within ``log``, plus :data:`MARGIN_NS` for late deliveries);
    a file that cannot be read to the end is judged as far as it reads (the scan names it
    damaged). Memory: the messages of the windows."""
    if log is None:
        return None
    lo, hi = log[0] - MARGIN_NS, log[1] + MARGIN_NS
    held: dict[tuple[int, Key], list[tuple[int, bytes]]] = {}
    by_key: dict[Key, list[Window]] = {}
    for w in windows:
        by_key.setdefault((w.topic, w.frame_id), []).append(w)
    for tag, path in ((0, earlier), (1, later)):
        try:
            for m in read_messages(path, topics=list(topics), report=ReadReport()):
                if m.log_time_ns < lo:
                    continue
                if m.log_time_ns > hi:
                    break
                h = parse_header(m.data)
                if h is None:
                    continue
                for w in by_key.get((m.topic, h[1]), ()):
                    if w.lo_ns - w.period_ns <= h[0] <= w.hi_ns + w.period_ns:
                        held.setdefault((tag, (m.topic, h[1])), []).append((h[0], bytes(m.data)))
                        break
        except (BagReadError, OSError, ValueError):
            pass
    found: tuple[int, str, str] | None = None
    for w in windows:
        key = (w.topic, w.frame_id)
        t = first_sample_conflict(held.get((0, key), []), held.get((1, key), []), w.period_ns,
                                  w.lo_ns, w.hi_ns)
        if t is not None and (found is None or t < found[0]):
            found = (t, w.topic, w.frame_id)
    return found


def first_conflict(earlier: str, later: str, topics: Sequence[str]) -> tuple[float, str, str] | None:
    """:func:`pair_conflict` of two files not scanned yet (their sketches made here: one pass
    over each)."""
    return pair_conflict(earlier, later, topics, sketch_file(earlier, topics),
                         sketch_file(later, topics))


def sketch_file(path: str, topics: Sequence[str]) -> dict[Key, StreamSketch]:
    """The stream sketches of a file's messages of ``topics`` (as the scan makes them)."""
    sk = Sketcher()
    try:
        for m in read_messages(path, topics=list(topics), report=ReadReport()):
            sk.add(m.topic, m.data, m.log_time_ns)
    except (BagReadError, OSError, ValueError):
        pass
    return sk.sketches()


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
