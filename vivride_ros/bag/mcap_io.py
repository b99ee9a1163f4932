"""Reading and writing ROS 2 recordings in MCAP, the way rosbag2 and Foxglove do.

Reading (:func:`list_channels`, :func:`read_messages`) works on finished files through their summary
(chunk indexes, in log-time order) and, when a file was never finished or is cut or damaged,
sequentially from the start, yielding every complete message before the fault (those of a cut
zstd/lz4 chunk included) and saying where it was in a :class:`ReadReport`; a chunk whose CRC
fails is dropped and reported, the rest read on. A rosbag2 directory (``metadata.yaml`` plus
one or more ``.mcap`` splits) reads as one recording. Messages come as raw CDR (:class:`BagMessage`); decode them with
:func:`deserialize` (rclpy, any type) or the fast decoders re-exported from
:mod:`vivride_ros.bag.cdr_fast` (AccelerationBlock, Imu).

Writing (:class:`BagWriter`) produces what ``ros2 bag record -s mcap`` produces: profile ``ros2``,
``ros2msg`` schemas with every dependency, CDR messages, channel metadata
``offered_qos_profiles`` and ``topic_type_hash``, a ``rosbag2`` metadata record, zstd chunks of
1 MiB, and the summary that makes the file seekable.
"""

from __future__ import annotations

import mmap
import os
import warnings
from collections.abc import Collection, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from operator import itemgetter, length_hint
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from . import mcap_scan as ms
from . import rosbag2_metadata as _meta
from .cdr_fast import (  # noqa: F401  (re-exported: the replay's fast path)
    AccelerationBlockFields,
    CdrError,
    ImuBatch,
    ImuFields,
    decode_acceleration_block,
    decode_imu,
    decode_imu_batch,
)
from .msgdefs import (  # noqa: F401  (re-exported)
    UnknownTypeError,
    message_class,
    normalize_type_name,
    schema_text,
    type_hash,
)
from .cdr_pad import zero_padding
from .bagdir import BagPathError, open_storage_file, storage_files
from .qos import StoredQos, dump_profiles

__all__ = [
    "ChannelInfo",
    "BagMessage",
    "ReadReport",
    "BagReadError",
    "BagReadWarning",
    "list_channels",
    "read_messages",
    "normalize_type_name",
    "message_class",
    "deserialize",
    "serialize",
    "schema_text",
    "type_hash",
    "BagWriter",
    "ACCELERATION_BLOCK",
    "IMU",
    "decode_acceleration_block",
    "decode_imu",
    "decode_imu_batch",
    "CdrError",
    "AccelerationBlockFields",
    "ImuFields",
    "ImuBatch",
    "UnknownTypeError",
    "type_name_of",
    "bag_files",
]

ACCELERATION_BLOCK = "vivride_msgs/msg/AccelerationBlock"
IMU = "sensor_msgs/msg/Imu"
LIBRARY = "vivride (mcap-python)"
#: Schema encodings whose messages are CDR as rclpy reads them.
_CDR_SCHEMAS = frozenset({"ros2msg", "ros2idl"})


@dataclass(frozen=True)
class ChannelInfo:
    """One channel (topic) of a recording.

    ``message_count`` is the summary's count (None when a finished file has no statistics; the
    number of messages recovered when the file had to be scanned). ``qos`` is the
    ``offered_qos_profiles`` metadata text ("" when absent); ``supported`` is False with the
    reason in ``why`` for channels :func:`read_messages` skips.
    """

    topic: str
    type_name: str
    encoding: str
    message_count: int | None
    schema_encoding: str = ""
    qos: str = ""
    type_hash: str = ""
    supported: bool = True
    why: str = ""
    #: the channel was written in arrival order with receive times as log times (the node's
    #: input log, :data:`ARRIVAL_ORDER_KEY`): a replay reads it in file order, since those
    #: times go back where the node's clock went back
    arrival_order: bool = False


#: Channel metadata key (value ``"arrival"``) of a channel whose messages were written in
#: arrival order (:attr:`ChannelInfo.arrival_order`).
ARRIVAL_ORDER_KEY = "vivride_log_order"


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One recorded message: raw CDR ``data`` (encapsulation header included) and its times."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


@dataclass
class ReadReport:
    """What a read found: messages yielded, whether the file was cut short, and the first fault.

    ``truncated``: the file ends early (never finished, or cut); ``error`` names the file, the
    byte offset of the fault and how many messages were recovered; ``skipped_channels`` maps
    topic → why its messages were not read (e.g. not CDR).
    """

    messages: int = 0
    truncated: bool = False
    error: str | None = None
    skipped_channels: dict[str, str] = field(default_factory=dict)
    #: every fault read past (the first ms.MAX_PROBLEMS), and how many there were
    problems: list[str] = field(default_factory=list)
    damaged: int = 0

    def problem(self, text: str) -> None:
        """Record one fault (the first also becomes ``error``)."""
        self.damaged += 1
        self.error = self.error or text
        if len(self.problems) < ms.MAX_PROBLEMS:
            self.problems.append(text)


class BagReadError(Exception):
    """The file cannot be read at all (missing, not MCAP, empty...); the message says why."""


class BagReadWarning(UserWarning):
    """A read recovered only part of a file and no :class:`ReadReport` was passed to say so."""


# --------------------------------------------------------------------------------------------
# Reading


class _Source:
    """An opened recording: the memory map, its summary (if finished) and channel table."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.name = str(path)
        try:
            fd, size = open_storage_file(path)  # regular files only: a FIFO would hang
        except BagPathError as exc:
            raise BagReadError(str(exc)) from None
        try:
            if size == 0:
                raise BagReadError(f"{self.name}: empty file, not an MCAP recording")
            self.buf: Any = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
        finally:
            os.close(fd)
        if size < len(ms.MAGIC) or self.buf[: len(ms.MAGIC)] != ms.MAGIC:
            self.buf.close()
            raise BagReadError(
                f"{self.name}: not an MCAP file (it does not start with the MCAP magic bytes)"
            )
        self.size = size
        self.summary = ms.read_summary(self.buf)

    def close(self) -> None:
        """Unmap the file, unless a view into the map is still alive (a message or batch a
        reader's caller still holds when the reading stops early): then the map stays until
        the last such view is gone, and CPython unmaps it with the map object."""
        if not self.buf.closed:
            try:
                self.buf.close()
            except BufferError:  # "cannot close exported pointers exist"
                pass


def bag_files(path: str | os.PathLike[str], suffixes: tuple[str, ...] = (".mcap",)) -> list[Path]:
    """The storage files of a recording: ``[path]`` for a file; for a rosbag2 directory, the
    files its ``metadata.yaml`` lists (``relative_file_paths``, each inside the directory), else
    its files in split order (:func:`vivride_ros.bag.bagdir.storage_files`).

    ``suffixes``: the storage's file endings (".mcap"; ".db3" for sqlite3).
    """
    try:
        return storage_files(path, suffixes)
    except BagPathError as exc:
        raise BagReadError(str(exc)) from None


def _open_all(path: str | os.PathLike[str]) -> list[_Source]:
    sources: list[_Source] = []
    try:
        for f in bag_files(path):
            sources.append(_Source(f))
    except BagReadError:
        for src in sources:
            src.close()
        raise
    return sources


def _channel_support(ch: ms.ChannelRec, tables: ms.Tables) -> str:
    """'' when messages of ``ch`` can be read as ROS 2 CDR, else why not."""
    if ch.message_encoding != "cdr":
        return f"message encoding {ch.message_encoding!r} is not CDR"
    schema = tables.schemas.get(ch.schema_id)
    if schema is None:
        return "channel has no schema (type unknown)"
    if schema.encoding not in _CDR_SCHEMAS:
        return f"unknown schema encoding {schema.encoding!r} (expected ros2msg or ros2idl)"
    return ""


def _type_of(ch: ms.ChannelRec, tables: ms.Tables) -> str:
    schema = tables.schemas.get(ch.schema_id)
    return normalize_type_name(schema.name) if schema is not None else ""


def _info(ch: ms.ChannelRec, tables: ms.Tables, count: int | None) -> ChannelInfo:
    schema = tables.schemas.get(ch.schema_id)
    why = _channel_support(ch, tables)
    return ChannelInfo(
        topic=ch.topic,
        type_name=_type_of(ch, tables),
        encoding=ch.message_encoding,
        message_count=count,
        schema_encoding=schema.encoding if schema is not None else "",
        qos=ch.metadata.get("offered_qos_profiles", ""),
        type_hash=ch.metadata.get("topic_type_hash", ""),
        supported=not why,
        why=why,
        arrival_order=ch.metadata.get(ARRIVAL_ORDER_KEY, "") == "arrival",
    )


def list_channels(path: str | os.PathLike[str], report: ReadReport | None = None,
                  ) -> list[ChannelInfo]:
    """The channels of a recording, in channel-id order (service-event channels included).

    A finished file answers from its summary; an unfinished one is scanned (``report`` then says
    whether it was cut). Raises :class:`BagReadError` when the file is not readable MCAP at all.
    """
    merged: dict[str, ChannelInfo] = {}
    for src in _open_all(path):
        try:
            for info in _file_channels(src, report):
                seen = merged.get(info.topic)
                if seen is None:
                    merged[info.topic] = info
                elif seen.message_count is not None and info.message_count is not None:
                    merged[info.topic] = replace(
                        seen, message_count=seen.message_count + info.message_count)
        finally:
            src.close()
    return list(merged.values())


def _file_channels(src: _Source, report: ReadReport | None) -> list[ChannelInfo]:
    if src.summary is not None:
        tables, counts = src.summary.tables, src.summary.counts
        return [_info(ch, tables, None if counts is None else counts.get(cid, 0))
                for cid, ch in sorted(tables.channels.items())]
    tables = ms.Tables()
    state = ms.ScanState()
    found: dict[int, int] = {}
    for group in ms.scan(src.buf, tables, state, None):
        for m in group:
            found[m[2]] = found.get(m[2], 0) + 1
    _finish_report(src, state, report, state.messages)
    return [_info(ch, tables, found.get(cid, 0)) for cid, ch in sorted(tables.channels.items())]


def _finish_report(src: _Source, state: ms.ScanState, report: ReadReport | None,
                   recovered: int) -> None:
    for text in state.problems:
        msg = f"{src.name}: {text}"
        if report is not None:
            report.problem(msg)
        else:
            warnings.warn(msg, BagReadWarning, stacklevel=3)
    if report is not None and state.damaged > len(state.problems):
        report.damaged += state.damaged - len(state.problems)
    fault = state.fault
    if fault is None:
        return
    if fault.truncated:
        msg = (f"{src.name}: truncated after {recovered} messages at byte {fault.offset} of "
               f"{src.size} (no summary: {fault.reason}); recovered {recovered} messages")
    else:
        msg = (f"{src.name}: damaged at byte {fault.offset} ({fault.reason}); recovered "
               f"{recovered} messages before it")
    if report is not None:
        report.truncated = report.truncated or fault.truncated
        report.problem(msg)
    else:
        warnings.warn(msg, BagReadWarning, stacklevel=3)


#: Most chunks merged into one log-time ordered run while they overlap in time. Writers close
#: a chunk before the next, so real files overlap by one or two; more is damage or a crafted
#: index, and the merge then releases what it holds (order not guaranteed across the cut)
#: instead of growing without bound.
MAX_OVERLAPPING_CHUNKS = 64


def _in_log_time_order(groups: Iterable[tuple[int, list[ms.RawMessage]]],
                       on_problem: Any = None) -> Iterator[ms.RawMessage]:
    """Merge groups (start time, messages in file order) into one log-time ordered stream.

    Groups must come sorted by start time; each is sorted stably. Messages of earlier groups are
    released as soon as no later group can precede them, so memory holds only overlapping groups
    (normally one chunk, at most :data:`MAX_OVERLAPPING_CHUNKS`).
    """
    import bisect
    import heapq

    key = itemgetter(0)  # (a message's log time)

    def last(run: Any) -> int:
        if type(run) is ms.SplitMessages:
            return run.last
        return int(run.log_time[-1]) if type(run) is ms.UniformMessages else run[-1][0]

    def release(run: Any) -> Iterator[Any]:
        if type(run) is ms.UniformMessages or type(run) is ms.SplitMessages:
            yield run  # a chunk as arrays (sorted already: ms.parse_uniform, ms.parse_split)
        else:
            yield from run

    def raw(run: Any) -> list[ms.RawMessage]:
        return run if type(run) is list else run.to_raw()

    pending: Any = []
    depth = 0
    for start, msgs in groups:
        if type(msgs) is list:
            msgs.sort(key=key)
        if pending:
            if last(pending) <= start:
                yield from release(pending)
                pending, depth = msgs, 1
                continue
            if depth >= MAX_OVERLAPPING_CHUNKS:
                if on_problem is not None:
                    on_problem(f"more than {MAX_OVERLAPPING_CHUNKS} chunks overlap in log time; "
                               "messages released early (log-time order not guaranteed)")
                yield from release(pending)
                pending, depth = msgs, 1
                continue
            pending, msgs = raw(pending), raw(msgs)
            i = bisect.bisect_right(pending, start, key=key)
            yield from pending[:i]
            pending = list(heapq.merge(pending[i:], msgs, key=key))
            depth = depth + 1 if len(pending) > len(msgs) else 1
        else:
            pending, depth = msgs, 1
    yield from release(pending)


def read_messages(path: str | os.PathLike[str], topics: Collection[str] | None = None,
                  report: ReadReport | None = None, file_order: bool = False
                  ) -> Iterator[BagMessage]:
    """Yield the messages of a recording in log-time order, optionally only of ``topics``
    (``file_order``: in the order they were written instead, chunk after chunk).

    Channels that are not ROS 2 CDR are skipped and named in ``report.skipped_channels``. A file
    without summary (never finished, cut, damaged) is read from the start: every complete
    message before the fault is yielded, then ``report.truncated``/``report.error`` say where it
    ended. After the first message nothing is raised; a :class:`BagReadError` comes only before,
    when the file is not MCAP at all. Without ``report`` a fault is a :class:`BagReadWarning`.
    """
    return _read_all(path, topics, report, False, file_order)


def read_batches(path: str | os.PathLike[str], topics: Collection[str] | None = None,
                 report: ReadReport | None = None, file_order: bool = False,
                 side: SideMessages | None = None) -> Iterator[BagMessage | MessageBatch]:
    """:func:`read_messages`, except that a chunk of a finished file whose messages are all one
    channel's, of one length and in log-time order comes as one :class:`MessageBatch` (arrays,
    no object per message) in its place in the stream: the same messages in the same order.
    ``side``: the messages of its topics are not yielded but appended to it as the stream
    reaches them (:class:`SideMessages`)."""
    return _read_all(path, topics, report, True, file_order, side)


class SideMessages:
    """Messages of some topics (``topics``, wanted too) that :func:`read_batches` sets aside as
    the stream reaches them instead of yielding them, with no object per message (the
    anemometers' 20 Hz beside the accelerometers: the consumer takes them when it needs them, a
    run at once). At any point of the stream :meth:`take` gives exactly the messages of these
    topics that came before it and were not taken yet.

    A sound chunk's messages of these topics come as arrays (:class:`~vivride_ros.bag.
    mcap_scan.SplitMessages`, :meth:`open_chunk`): which of them came before the message being
    yielded is found when they are taken, from how far the reader has gone through the chunk's
    other messages; any other chunk's one by one (``times``/``datas``, appended by the reader).

    ``count`` every message taken so far; ``first_ns``/``last_ns`` the log times of the first
    and the last of them."""

    def __init__(self, topics: Collection[str]) -> None:
        self.topics = frozenset(topics)
        self.count = 0
        self.first_ns: int | None = None
        self.last_ns: int | None = None
        # per topic: closed runs (log times int64 array, a list of bytes or (n, length) rows),
        # the open run's pieces of chunks given as arrays, and its single messages' log times
        # and data (appended to by the reader)
        self._runs: dict[str, list[tuple[np.ndarray, Any]]] = {t: [] for t in self.topics}
        self._pieces: dict[str, list[tuple[np.ndarray, Any]]] = {t: [] for t in self.topics}
        self.times: dict[str, list[int]] = {t: [] for t in self.topics}
        self.datas: dict[str, list[bytes]] = {t: [] for t in self.topics}
        # the chunk being read (ms.SplitMessages), the iterator over its other messages, and
        # how many of each topic's messages in it were moved to the pieces
        self._chunk: ms.SplitMessages | None = None
        self._it: Any = None
        self._moved: dict[str, int] = {}
        #: messages given so far (an open chunk's counted whole; the single ones when they move
        #: into the pieces): with ``count`` and the single ones, a bound of :attr:`held`
        self._given = 0

    def open_chunk(self, chunk: ms.SplitMessages, it: Any) -> None:
        """A chunk whose messages of these topics came as arrays (``chunk.side``, by topic);
        ``it``: the iterator over ``chunk.main`` the reader yields from."""
        self.close_chunk()
        for topic in chunk.side:
            self._singles(topic)
        self._chunk, self._it, self._moved = chunk, it, dict.fromkeys(chunk.side, 0)
        self._given += chunk.side_count()

    def close_chunk(self) -> None:
        """The chunk read to its end: all its messages of these topics came."""
        if self._chunk is not None:
            self._move(None)
            self._chunk = self._it = None

    def _reached(self) -> int:
        """The position in the open chunk's ``main`` of the message the reader yielded last
        (-1: none yet). (``length_hint`` of a list's iterator: the items left.)"""
        assert self._chunk is not None
        return len(self._chunk.main) - length_hint(self._it) - 1

    def _came(self, topic: str, k: int | None) -> int:
        """How many of ``topic``'s messages in the open chunk come before its main message
        ``k`` (None: all)."""
        chunk = self._chunk
        assert chunk is not None
        if k is None:
            return len(chunk.side[topic][0])
        return int(chunk.before[topic][k]) if k >= 0 else 0

    def _move(self, k: int | None) -> None:
        """The open chunk's messages before its main message ``k`` (None: all) into the pieces."""
        chunk = self._chunk
        assert chunk is not None
        for topic, (lt, _pt, _cid, rows) in chunk.side.items():
            a = self._moved[topic]
            b = self._came(topic, k)
            if b > a:
                self._pieces[topic].append((lt[a:b], rows[a:b]))
                self._moved[topic] = b

    def _available(self) -> int:
        """Messages in the open chunk that came and were not moved yet."""
        if self._chunk is None:
            return 0
        k = self._reached()
        return sum(self._came(t, k) - m for t, m in self._moved.items())

    def _singles(self, topic: str) -> None:
        """The single messages appended so far, into the open run's pieces."""
        if self.times[topic]:
            self._pieces[topic].append((np.array(self.times[topic], dtype=np.int64),
                                        self.datas[topic]))
            self._given += len(self.times[topic])
            self.times[topic], self.datas[topic] = [], []

    def _close(self, topic: str) -> None:
        """The open run of ``topic`` closed: its pieces as one run (rows where all are rows of
        one length, else a list of bytes)."""
        self._singles(topic)
        pieces = self._pieces[topic]
        if not pieces:
            return
        self._pieces[topic] = []
        if len(pieces) == 1:
            self._runs[topic].append(pieces[0])
            return
        lt = np.concatenate([p[0] for p in pieces])
        datas = [p[1] for p in pieces]
        if all(type(d) is np.ndarray for d in datas) and len({d.shape[1] for d in datas}) == 1:
            data: Any = np.concatenate(datas)
        else:
            data = []
            for d in datas:
                data.extend([row.tobytes() for row in d] if type(d) is np.ndarray else d)
        self._runs[topic].append((lt, data))

    def add_batch(self, topic: str, log_time_ns: np.ndarray, rows: np.ndarray) -> None:
        """A :class:`MessageBatch`'s messages (after the single ones before it)."""
        self._close(topic)
        self._runs[topic].append((log_time_ns, rows))
        self._given += len(log_time_ns)

    @property
    def pending(self) -> bool:
        """Whether any message waits to be taken."""
        return (any(self.times.values()) or any(self._runs.values())
                or any(self._pieces.values()) or self._available() > 0)

    @property
    def held(self) -> int:
        """Messages waiting to be taken (the single ones and the batches' rows)."""
        return (sum(map(len, self.times.values()))
                + sum(len(lt) for runs in self._runs.values() for lt, _ in runs)
                + sum(len(lt) for runs in self._pieces.values() for lt, _ in runs)
                + self._available())

    @property
    def held_at_most(self) -> int:
        """A bound of :attr:`held` in O(topics) (every message given and not taken yet, an open
        chunk's counted whole: :attr:`held` walks the runs and the chunk's position)."""
        return self._given + sum(map(len, self.times.values())) - self.count

    def take(self) -> dict[str, list[tuple[np.ndarray, Any]]]:
        """The messages set aside since the last call, in stream order per topic: topic -> runs
        of (log times ns, int64 array; a list of bytes or (n, length) uint8 rows)."""
        if self._chunk is not None:
            self._move(self._reached())
        out: dict[str, list[tuple[np.ndarray, Any]]] = {}
        first: int | None = None
        for topic in self.topics:
            self._close(topic)
            runs = self._runs[topic]
            if not runs:
                continue
            out[topic] = runs
            self._runs[topic] = []
            for lt, _ in runs:
                self.count += len(lt)
            t0, t1 = int(runs[0][0][0]), int(runs[-1][0][-1])
            first = t0 if first is None else min(first, t0)
            self.last_ns = t1 if self.last_ns is None else max(self.last_ns, t1)
        if self.first_ns is None:
            self.first_ns = first
        return out


@dataclass(frozen=True, slots=True)
class MessageBatch:
    """Consecutive messages of one topic and one length (:func:`read_batches`): ``log_time_ns``
    and ``publish_time_ns`` int64 arrays, ``data`` a (n, length) uint8 array whose row ``i`` is
    message ``i``'s raw CDR."""

    topic: str
    type_name: str
    log_time_ns: np.ndarray
    publish_time_ns: np.ndarray
    data: np.ndarray

    def messages(self) -> Iterator[BagMessage]:
        """The batch as the :class:`BagMessage` objects :func:`read_messages` gives."""
        for lt, pt, row in zip(self.log_time_ns.tolist(), self.publish_time_ns.tolist(),
                               self.data):
            yield BagMessage(self.topic, self.type_name, lt, pt, row.tobytes())


def _read_all(path: str | os.PathLike[str], topics: Collection[str] | None,
              report: ReadReport | None, batches: bool, file_order: bool = False,
              side: SideMessages | None = None) -> Iterator[Any]:
    sources = _open_all(path)
    wanted_topics = None if topics is None else set(topics)
    if len(sources) == 1:
        return _read(sources[0], wanted_topics, report, batches, file_order, side)
    return _read_split(sources, wanted_topics, report, batches, file_order, side)


def _read_split(sources: list[_Source], topics: set[str] | None, report: ReadReport | None,
                batches: bool, file_order: bool = False, side: SideMessages | None = None
                ) -> Iterator[Any]:
    """The files of a split recording one after the other (rosbag2 splits in time order)."""
    try:
        for src in sources:
            yield from _read(src, topics, report, batches, file_order, side)
    finally:
        for src in sources:
            src.close()


def _in_file_order(groups: Iterable[tuple[int, Any]]) -> Iterator[Any]:
    """The groups' messages as written: group after group, each in its own order."""
    for _start, msgs in groups:
        if type(msgs) is ms.UniformMessages:
            yield msgs
        else:
            yield from msgs


def _read(src: _Source, topics: set[str] | None, report: ReadReport | None,
          batches: bool = False, file_order: bool = False, side: SideMessages | None = None
          ) -> Iterator[Any]:
    rep = report if report is not None else ReadReport()
    aside = frozenset() if side is None else side.topics
    set_aside: dict[int, str] = {}  # channel id -> its topic, for the channels set aside
    side_times = {} if side is None else side.times  # (their lists are replaced, not these)
    side_datas = {} if side is None else side.datas
    tables = src.summary.tables if src.summary is not None else ms.Tables()
    resolved: dict[int, tuple[str, str] | None] = {}

    def resolve(cid: int) -> tuple[str, str] | None:
        ch = tables.channels.get(cid)
        if ch is None:
            return None
        if topics is not None and ch.topic not in topics:
            out = None
        elif why := _channel_support(ch, tables):
            rep.skipped_channels[ch.topic] = why
            out = None
        else:
            out = (ch.topic, _type_of(ch, tables))
            if ch.topic in aside:
                set_aside[cid] = ch.topic
        resolved[cid] = out
        return out

    def wanted(cid: int) -> bool:
        if cid in resolved:
            return resolved[cid] is not None
        ch = tables.channels.get(cid)
        if ch is None:
            return True  # channel record not seen yet (corrupt file): decide when it appears
        return resolve(cid) is not None

    try:
        scanned: ms.ScanState | None = None
        if src.summary is not None and src.summary.chunk_indexes:
            groups = _indexed_groups(src, tables, wanted, rep, report is None, batches,
                                     file_order, set_aside if aside and not file_order else None)
        else:
            scanned = ms.ScanState()
            groups = _scan_groups(ms.scan(src.buf, tables, scanned, wanted))
        make = BagMessage
        count = 0
        said: set[str] = set()

        def overlap(text: str) -> None:
            if text not in said:
                said.add(text)
                _problem(rep, f"{src.name}: {text}", report is None)

        for item in (_in_file_order(groups) if file_order else _in_log_time_order(groups, overlap)):
            if type(item) is ms.SplitMessages:  # only with ``side``: its arrays set aside,
                n = item.side_count()              # the rest yielded one by one
                count += n
                rep.messages += n
                it = iter(item.main)
                side.open_chunk(item, it)  # type: ignore[union-attr]
                for log_time, pub_time, cid, data in it:
                    names = resolved[cid] if cid in resolved else resolve(cid)
                    if names is None:
                        continue
                    count += 1
                    rep.messages += 1
                    yield make(names[0], names[1], log_time, pub_time, data)
                side.close_chunk()  # type: ignore[union-attr]
                continue
            if type(item) is ms.UniformMessages:  # only with ``batches``
                cid = item.cid
                names = resolved[cid] if cid in resolved else resolve(cid)
                if names is not None:
                    count += len(item)
                    rep.messages += len(item)
                    if cid in set_aside:
                        side.add_batch(names[0], item.log_time, item.data)  # type: ignore[union-attr]
                        continue
                    yield MessageBatch(names[0], names[1], item.log_time, item.pub_time,
                                       item.data)
                continue
            log_time, pub_time, cid, data = item
            names = resolved[cid] if cid in resolved else resolve(cid)
            if names is None:
                continue
            count += 1
            rep.messages += 1
            if cid in set_aside:  # (two appends: no object per message)
                side_times[names[0]].append(log_time)
                side_datas[names[0]].append(data)
                continue
            yield make(names[0], names[1], log_time, pub_time, data)
        if scanned is not None:
            _finish_report(src, scanned, report, count)
    finally:
        src.close()


def _scan_groups(groups: Iterator[list[ms.RawMessage]]
                 ) -> Iterator[tuple[int, list[ms.RawMessage]]]:
    for g in groups:
        yield min(m[0] for m in g), g


def _problem(rep: ReadReport, msg: str, warn: bool) -> None:
    rep.problem(msg)
    if warn:
        warnings.warn(msg, BagReadWarning, stacklevel=5)


def _indexed_groups(src: _Source, tables: ms.Tables, wanted: Any, rep: ReadReport,
                    warn: bool, uniform: bool = False, file_order: bool = False,
                    side: dict[int, str] | None = None) -> Iterator[tuple[int, Any]]:
    """The chunks of a finished file in start-time order (``file_order``: in file order),
    skipping those without wanted topics (``side``: channel id -> topic of the channels whose
    messages a sound chunk gives as arrays, :class:`~vivride_ros.bag.mcap_scan.SplitMessages`).

    The index is checked first: each chunk is read once however often it is listed (repeated
    entries made reads quadratic), and entries that overlap another chunk's bytes or point
    outside the file are refused and reported.
    """
    assert src.summary is not None
    by_offset: dict[int, ms.ChunkIndexRec] = {}
    repeats = 0
    for ci in src.summary.chunk_indexes:
        if ci.offset in by_offset:
            repeats += 1
        else:
            by_offset[ci.offset] = ci
    if repeats:
        _problem(rep, f"{src.name}: chunk index lists {repeats} chunk(s) more than once; each is "
                      "read once", warn)
    valid: list[ms.ChunkIndexRec] = []
    last_end = 0
    for off in sorted(by_offset):
        ci = by_offset[off]
        end = ci.offset + ci.length
        if (end > src.size or ci.offset < len(ms.MAGIC) or ci.length < 9 + 40
                or src.buf[ci.offset] != ms.OP_CHUNK):
            _problem(rep, f"{src.name}: chunk index entry for byte {ci.offset} points outside "
                          "the file or not at a chunk; skipped", warn)
            continue
        if ci.offset < last_end:
            _problem(rep, f"{src.name}: chunk index entry for byte {ci.offset} overlaps the "
                          "chunk before it; skipped", warn)
            continue
        valid.append(ci)
        last_end = end
    for ci in (valid if file_order else sorted(valid, key=lambda c: (c.start_time, c.offset))):
        if ci.channel_ids and not any(wanted(cid) for cid in ci.channel_ids):
            continue
        head = ci.offset
        msgs, bad = ms.read_chunk(src.buf, head + 9, head + ci.length, tables, wanted, uniform,
                                  side)
        if bad:
            _problem(rep, f"{src.name}: chunk at byte {head} is damaged ({bad}); kept "
                          f"{len(msgs)} of its messages and read on", warn)
        if msgs:
            yield ci.start_time, msgs


def deserialize(msg: BagMessage) -> object:
    """The rclpy message object of ``msg`` (needs the type's Python package installed)."""
    from rclpy.serialization import deserialize_message

    return deserialize_message(msg.data, message_class(msg.type_name))


def serialize(obj: object) -> bytes:
    """CDR bytes (encapsulation header included) of an rclpy message object, its alignment
    padding zero (rclpy leaves it uninitialised: :mod:`~vivride_ros.bag.cdr_pad`), so that equal
    messages are equal bytes in every file written."""
    from rclpy.serialization import serialize_message

    return zero_padding(serialize_message(obj), type_name_of(obj))


def type_name_of(obj: object) -> str:
    """``pkg/msg/Type`` of an rclpy message object or class."""
    cls = obj if isinstance(obj, type) else type(obj)
    parts = cls.__module__.split(".")
    if len(parts) < 2:
        raise TypeError(f"{cls!r} is not a rosidl-generated ROS 2 message class")
    return f"{parts[0]}/{parts[1]}/{cls.__name__}"


# --------------------------------------------------------------------------------------------
# Writing


_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE, "": CompressionType.NONE}

def check_write(topic: str, added: bool, data: bytes, log_time_ns: int) -> None:
    """Raise ValueError unless ``data`` can be written to ``topic`` (every writer checks this)."""
    if not added:
        raise ValueError(f"topic {topic} was not added (call add_topic first)")
    if len(data) < 4 or data[0] != 0:
        raise ValueError(f"topic {topic}: {len(data)} bytes are not CDR (no encapsulation header)")
    if log_time_ns < 0:
        raise ValueError(f"topic {topic}: negative log time {log_time_ns}")


#: The profile written when the caller does not know what the publisher offered.
DEFAULT_OFFER = StoredQos(history=1, depth=100)


@dataclass
class _Topic:
    channel_id: int
    type_name: str
    qos: str
    hash: str
    count: int = 0
    sequence: int = 0


class BagWriter:
    """Write a rosbag2-compatible MCAP file (use as a context manager, or call :meth:`close`).

    ``compression``: "zstd" (default), "lz4" or "none"; ``chunk_size`` in bytes (1 MiB). The file
    is created at once (parent directories must exist; an existing file is replaced).
    :meth:`close` — also run when the ``with`` block exits through an exception — writes the
    summary, so a recording interrupted by an error still opens everywhere.
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = "zstd",
                 chunk_size: int = 1024 * 1024) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(
                f"compression {compression!r}: expected one of zstd, lz4, none"
            )
        if chunk_size <= 0:
            raise ValueError(f"chunk_size must be positive, got {chunk_size}")
        self.path = Path(path)
        self._compression = "" if compression in ("none", "") else compression
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=_COMPRESSION[compression])
        self._writer.start(profile="ros2", library=LIBRARY)
        self._file.flush()  # the magic and header reach the file at once: never a 0-byte file
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._first = None  # type: int | None
        self._last = None  # type: int | None
        self._closed = False

    # -- topics

    def add_topic(self, topic: str, type_name: str, qos: str | Sequence[StoredQos] | None = None,
                  metadata: dict[str, str] | None = None) -> None:
        """Declare ``topic`` of ``type_name``; ``qos``: offered_qos_profiles text or profiles;
        ``metadata``: further channel metadata (e.g. :data:`ARRIVAL_ORDER_KEY`).

        Adding a topic again with the same type is a no-op; with another type, a ValueError.
        Raises :class:`UnknownTypeError` when the type's definition is not installed.
        """
        self._check_open()
        if not topic or not isinstance(topic, str):
            raise ValueError(f"topic must be a non-empty string, got {topic!r}")
        type_name = normalize_type_name(type_name)
        if topic in self._topics:
            if self._topics[topic].type_name != type_name:
                raise ValueError(
                    f"topic {topic} already added as {self._topics[topic].type_name}, "
                    f"not {type_name}"
                )
            return
        if qos is None:
            qos_text = dump_profiles([DEFAULT_OFFER])
        elif isinstance(qos, str):
            qos_text = qos
        else:
            qos_text = dump_profiles(list(qos))
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = schema_text(type_name)
            schema_id = self._writer.register_schema(type_name, "ros2msg", text.encode("utf-8"))
            self._schemas[type_name] = schema_id
        digest = type_hash(type_name)
        cid = self._writer.register_channel(
            topic, "cdr", schema_id,
            {"offered_qos_profiles": qos_text, "topic_type_hash": digest, **(metadata or {})},
        )
        self._topics[topic] = _Topic(cid, type_name, qos_text, digest)

    @property
    def topics(self) -> dict[str, str]:
        """topic → type name of every topic added."""
        return {t: v.type_name for t, v in self._topics.items()}

    @property
    def counts(self) -> dict[str, int]:
        """topic → messages written so far."""
        return {t: v.count for t, v in self._topics.items()}

    # -- messages

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Write one serialized message (CDR with its encapsulation header) of an added topic."""
        self._check_open()
        entry = self._topics.get(topic)
        check_write(topic, entry is not None, data, log_time_ns)
        assert entry is not None
        pub = log_time_ns if publish_time_ns is None else publish_time_ns
        self._writer.add_message(entry.channel_id, log_time_ns, bytes(data), pub,
                                 sequence=entry.sequence)
        entry.sequence = (entry.sequence + 1) & 0xFFFFFFFF
        entry.count += 1
        if self._first is None or log_time_ns < self._first:
            self._first = log_time_ns
        if self._last is None or log_time_ns > self._last:
            self._last = log_time_ns

    def write_message(self, topic: str, msg: object, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Serialize an rclpy message and write it; adds ``topic`` on first use."""
        if topic not in self._topics:
            self.add_topic(topic, type_name_of(msg))
        elif self._topics[topic].type_name != type_name_of(msg):
            raise ValueError(
                f"topic {topic} holds {self._topics[topic].type_name}, not {type_name_of(msg)}"
            )
        self.write(topic, serialize(msg), log_time_ns, publish_time_ns)

    # -- finishing

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the writer is closed")

    def _rosbag2_metadata(self) -> str:
        topics = {name: (t.type_name, t.qos, t.hash) for name, t in self._topics.items()}
        counts = {name: t.count for name, t in self._topics.items()}
        return _meta.dump(_meta.metadata_dict("mcap", [self.path.name], topics, counts,
                                              self._first, self._last))

    def close(self) -> None:
        """Finish the file (rosbag2 metadata, summary, footer) and close it; idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.add_metadata("rosbag2", {"serialized_metadata": self._rosbag2_metadata()})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()

    def flush(self) -> None:
        """Finish the chunk in progress and push everything to the OS.

        What was written before survives a crash of this process then (a reader recovers it
        from the unfinished file). Each flush ends a chunk early, so flush every few seconds,
        not per message.
        """
        self._check_open()
        self._writer.flush()
        self._file.flush()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a forgotten close still finishes the file
        try:
            if not getattr(self, "_closed", True):
                self.close()
        except Exception:
            pass
