"""Low-level MCAP record parsing for :mod:`vivride_ros.bag.mcap_io`: fast and fault tolerant.

The ``mcap`` package's readers parse through ``BytesIO`` streams and refuse unfinished files; this
module parses records with precompiled :mod:`struct` formats straight from a memory map and stops
cleanly at the first fault, keeping everything before it — including the complete messages of a
chunk cut short (a truncated zstd/lz4 stream is decompressed as far as it goes).

Internally a message is a tuple ``(log_time, publish_time, channel_id, data)``; a *group* is the
list of messages of one chunk (or of a run of unchunked messages), in file order.

Damage costs only its neighbourhood, and work and memory stay bounded:

* a chunk decompresses to at most its declared size and at most :data:`MAX_CHUNK_BYTES`, cut or
  not (a zstd/lz4 "bomb" costs that much and no more);
* a chunk whose CRC fails is repaired when the damage is one flipped bit (located from the CRC
  syndrome, :func:`locate_bit_flip`): only the message holding that bit is dropped. Otherwise,
  and for chunks without a CRC, every record is checked (opcode, channel, log time within the
  chunk's range, CDR header) and parsing resumes at the next record boundary after a damaged
  one (:func:`parse_checked`);
* a sequential scan resumes at the next plausible record after a damaged top-level record, and
  a file whose footer or trailing magic is cut is reported as truncated;
* records larger than :data:`MAX_RECORD_BYTES` are damage; summary records are parsed within
  their own bounds.
"""

from __future__ import annotations

import math
import re
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zstandard

try:  # lz4 is optional for mcap; rosbag2 can write it
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover - installed with mcap here
    _lz4 = None

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_DATA_END = 8, 11, 12, 15

_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
FOOTER_SIZE = _FOOTER.size
#: Largest record other than a chunk, bytes (one message); larger lengths are damage.
MAX_RECORD_BYTES = 64 * 2**20
#: Largest decompressed chunk, bytes (rosbag2 writes 768 KiB chunks, vivride 1 MiB).
MAX_CHUNK_BYTES = 64 * 2**20
#: Compressed chunk records are bounded by the file; this is the limit on their length field.
RECORD_LIMIT = 4 * 2**30
#: Problems kept per read (counted beyond).
MAX_PROBLEMS = 20
#: Most chunk-index entries believed in a summary (a 10 GB bag of 1 MiB chunks has 10 000).
MAX_CHUNK_INDEXES = 1_000_000
_OP_MESSAGE_INDEX = 7
_INNER_OPS = frozenset({3, 4, 5})
_COMPRESSIONS = ("", "zstd", "lz4")

RawMessage = tuple[int, int, int, bytes]

_OP_NAMES = {1: "header", 2: "footer", 3: "schema", 4: "channel", 5: "message", 6: "chunk",
             7: "message index", 8: "chunk index", 9: "attachment", 10: "attachment index",
             11: "statistics", 12: "metadata", 13: "metadata index", 14: "summary offset",
             15: "data end"}


def op_name(op: int) -> str:
    """Readable name of an MCAP opcode."""
    return _OP_NAMES.get(op, f"opcode 0x{op:02x}")


class ScanFault(Exception):
    """A record that cannot be parsed: ``offset`` is where it starts in the file."""

    def __init__(self, offset: int, reason: str, truncated: bool) -> None:
        super().__init__(reason)
        self.offset = offset
        self.reason = reason
        self.truncated = truncated


@dataclass
class SchemaRec:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class ChannelRec:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class ChunkIndexRec:
    start_time: int
    end_time: int
    offset: int
    length: int
    channel_ids: frozenset[int]


@dataclass
class Tables:
    """Schemas and channels met so far (the summary's, or those read on the way)."""

    schemas: dict[int, SchemaRec] = field(default_factory=dict)
    channels: dict[int, ChannelRec] = field(default_factory=dict)


def _str(buf: bytes | memoryview, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise struct.error("string overruns its record")
    return bytes(buf[pos + 4: end]).decode("utf-8", "replace"), end


def _map(buf: bytes | memoryview, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        key, pos = _str(buf, pos)
        value, pos = _str(buf, pos)
        out[key] = value
    return out, end


def parse_schema(buf: bytes | memoryview, pos: int) -> SchemaRec:
    (sid,) = _U16.unpack_from(buf, pos)
    name, pos = _str(buf, pos + 2)
    encoding, pos = _str(buf, pos)
    (n,) = _U32.unpack_from(buf, pos)
    return SchemaRec(sid, name, encoding, bytes(buf[pos + 4: pos + 4 + n]))


def parse_channel(buf: bytes | memoryview, pos: int) -> ChannelRec:
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, pos = _str(buf, pos + 4)
    encoding, pos = _str(buf, pos)
    metadata, _ = _map(buf, pos)
    return ChannelRec(cid, sid, topic, encoding, metadata)


def parse_chunk_index(buf: bytes | memoryview, pos: int) -> ChunkIndexRec:
    """A Chunk Index record whose body starts at ``pos`` (``buf`` ends with the record)."""
    start, end, offset, length = struct.unpack_from("<QQQQ", buf, pos)
    (n,) = _U32.unpack_from(buf, pos + 32)
    if pos + 36 + n > len(buf):
        raise struct.error("chunk index offsets overrun their record")
    ids = frozenset(
        _U16.unpack_from(buf, pos + 36 + i)[0] for i in range(0, n - n % 10, 10)
    )
    return ChunkIndexRec(start, end, offset, length, ids)


def parse_metadata(buf: bytes | memoryview, pos: int) -> tuple[str, dict[str, str]]:
    name, pos = _str(buf, pos)
    data, _ = _map(buf, pos)
    return name, data


def parse_statistics(buf: bytes | memoryview, pos: int) -> dict[int, int]:
    """channel id → message count of a Statistics record."""
    pos += 8 + 2 + 4 + 4 + 4 + 4 + 8 + 8  # message_count .. message_end_time
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise struct.error("statistics channel counts overrun their record")
    out = {}
    for p in range(pos, pos + n - n % 10, 10):
        cid, count = struct.unpack_from("<HQ", buf, p)
        out[cid] = count
    return out


def parse_inner(buf: bytes, tables: Tables, out: list[RawMessage],
                wanted: Callable[[int], bool] | None) -> tuple[int, str | None]:
    """Parse the records of a chunk (schemas, channels, messages) into ``tables`` and ``out``.

    Stops at the first incomplete record (a cut chunk): returns (bytes parsed, fault or None).
    """
    pos, size = 0, len(buf)
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
    append = out.append
    while pos < size:
        if pos + 9 > size:
            return pos, "record header cut"
        op, length = unpack_rec(buf, pos)
        body = pos + 9
        nxt = body + length
        if nxt > size:
            return pos, f"record of {length} bytes cut"
        if op == OP_MESSAGE:
            if length < 22:
                return pos, f"message record of {length} bytes is too short"
            cid, _, log_time, pub_time = unpack_msg(buf, body)
            if wanted is None or wanted(cid):
                append((log_time, pub_time, cid, buf[body + 22: nxt]))
        elif op == OP_CHANNEL or op == OP_SCHEMA:
            bad = add_table_record(op, buf, body, tables)
            if bad:
                return pos, bad
        pos = nxt
    return pos, None


class UniformMessages:
    """The message records of one chunk when they all belong to one channel, have one length
    and come in log-time order (what writers of fixed-size messages produce): as arrays, without
    a Python object per message. ``log_time``/``pub_time``: int64 ns; ``data``: (n, length) uint8,
    row ``i`` the CDR bytes of message ``i`` (file order, which is log-time order)."""

    __slots__ = ("cid", "log_time", "pub_time", "data")

    def __init__(self, cid: int, log_time: np.ndarray, pub_time: np.ndarray,
                 data: np.ndarray) -> None:
        self.cid, self.log_time, self.pub_time, self.data = cid, log_time, pub_time, data

    def __len__(self) -> int:
        return len(self.log_time)

    def to_raw(self) -> list[RawMessage]:
        """The same messages as :func:`parse_inner` gives them."""
        return [(lt, pt, self.cid, row.tobytes()) for lt, pt, row in
                zip(self.log_time.tolist(), self.pub_time.tolist(), self.data)]


def parse_uniform(buf: bytes, tables: Tables,
                  wanted: Callable[[int], bool] | None) -> UniformMessages | list[RawMessage] | None:
    """:func:`parse_inner` of a sound chunk whose message records are all of one channel and one
    length, in log-time order, after any schema and channel records: those into ``tables``,
    the messages as :class:`UniformMessages` ([] when their channel is not ``wanted``). None
    (nothing parsed into ``tables``) for any other chunk: :func:`parse_inner` reads it."""
    pos, size = 0, len(buf)
    while pos + 9 <= size and buf[pos] in (OP_SCHEMA, OP_CHANNEL):
        op, length = _REC.unpack_from(buf, pos)
        if pos + 9 + length > size:
            return None
        pos += 9 + length
    if pos + 9 + 22 > size or buf[pos] != OP_MESSAGE:
        return None
    (length,) = _U64.unpack_from(buf, pos + 1)
    stride = 9 + length
    if length < 22 or (size - pos) % stride:
        return None
    rows = np.frombuffer(buf, dtype=np.uint8, offset=pos).reshape(-1, stride)
    head = rows[:, :15].copy()
    if (head[:, 0] != OP_MESSAGE).any() or (head[:, 1:9].view("<u8")[:, 0] != length).any():
        return None
    cids = head[:, 9:11].view("<u2")[:, 0]
    cid = int(cids[0])
    if (cids != cid).any():
        return None
    times = rows[:, 15:31].copy().view("<u8")
    log_time = times[:, 0].astype(np.int64)
    if (times[:, 0] >= 2**63).any() or (log_time[1:] < log_time[:-1]).any():
        return None
    q = 0
    while q < pos:
        op, n = _REC.unpack_from(buf, q)
        if add_table_record(op, buf, q + 9, tables):
            return None
        q += 9 + n
    if wanted is not None and not wanted(cid):
        return []
    return UniformMessages(cid, log_time, times[:, 1].astype(np.int64), rows[:, 31:])


class SplitMessages:
    """The message records of a sound chunk with those of some channels set aside as arrays
    (:func:`parse_split`: the anemometers' 20 Hz beside the accelerometers, no Python object per
    message). ``main``: the other wanted messages as :func:`parse_inner` gives them, sorted by
    log time (stable); ``side``: per key of the channels set aside (their topic), their
    messages in log-time order (stable) as (log times int64 ns, publish times uint64 ns,
    channel ids, (n, length) uint8 rows of their CDR bytes); ``before``: per key, for each
    message of ``main``, how many of the key's messages come before it in the chunk's log-time
    order (the stable sort of all the chunk's wanted messages, as :func:`parse_inner`'s list
    sorted by log time gives it); ``last``: the chunk's latest log time."""

    __slots__ = ("main", "side", "before", "last", "_seq")

    def __init__(self, main: list[RawMessage],
                 side: dict[Any, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                 before: dict[Any, np.ndarray], last: int, seq: np.ndarray) -> None:
        self.main, self.side, self.before, self.last = main, side, before, last
        self._seq = seq  # per message in log-time order: its key's index in ``side``, -1 main

    def side_count(self) -> int:
        """Messages set aside."""
        return sum(len(g[0]) for g in self.side.values())

    def __len__(self) -> int:
        return len(self.main) + self.side_count()

    def to_raw(self) -> list[RawMessage]:
        """All the messages in log-time order as :func:`parse_inner` and a stable sort by log
        time give them (where chunks overlap in log time and must be merged message by
        message)."""
        groups = [zip(lt.tolist(), pt.tolist(), cid.tolist(), rows)
                  for lt, pt, cid, rows in self.side.values()]
        main = iter(self.main)
        out: list[RawMessage] = []
        for g in self._seq.tolist():
            if g < 0:
                out.append(next(main))
            else:
                lt, pt, cid, row = next(groups[g])
                out.append((lt, pt, cid, row.tobytes()))
        return out


def _rows_at(u8: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """The ``width`` bytes of ``u8`` from each of ``starts`` (all within it) as (n, width) rows:
    one row copy each (a strided view of the buffer indexed by row)."""
    view = np.lib.stride_tricks.as_strided(u8, shape=(u8.size - width + 1, width),
                                           strides=(1, 1), writeable=False)
    return view[starts]


def parse_split(buf: bytes, tables: Tables, wanted: Callable[[int], bool] | None,
                side: dict[int, Any]) -> SplitMessages | list[RawMessage] | None:
    """:func:`parse_inner` of a sound chunk, with the messages of the channels of ``side``
    (channel id -> key, e.g. its topic; consulted after ``wanted`` of the channel) not made
    into objects but set aside as arrays (:class:`SplitMessages`). A chunk without such
    messages: :func:`parse_inner`'s list. None (parse it with :func:`parse_inner`) where the
    chunk is not plain: a record cut or too short, a faulty schema or channel record, a
    message of a channel not defined yet, a key's messages of more than one length or a log
    time from 2**63 ns."""
    pos, size = 0, len(buf)
    unpack_rec, unpack_msg, unpack_cid = _REC.unpack_from, _MSG.unpack_from, _U16.unpack_from
    main: list[RawMessage] = []
    at: list[int] = []  # the record offset of every wanted message, in file order
    append, at_append = main.append, at.append
    kind: dict[int, int] = {}  # channel id -> 0 not wanted, 1 main, 2 set aside
    channels = tables.channels
    while pos < size:
        if pos + 9 > size:
            return None
        op, length = unpack_rec(buf, pos)
        nxt = pos + 9 + length
        if nxt > size:
            return None
        if op == OP_MESSAGE:
            if length < 22:
                return None
            (cid,) = unpack_cid(buf, pos + 9)
            k = kind.get(cid)
            if k is None:
                if cid not in channels:
                    return None
                k = kind[cid] = (0 if wanted is not None and not wanted(cid)
                                 else 2 if cid in side else 1)
            if k == 2:
                at_append(pos)
            elif k == 1:
                cid, _, log_time, pub_time = unpack_msg(buf, pos + 9)
                append((log_time, pub_time, cid, buf[pos + 31: nxt]))
                at_append(pos)
        elif op == OP_CHANNEL or op == OP_SCHEMA:
            if add_table_record(op, buf, pos + 9, tables):
                return None
        pos = nxt
    if len(at) == len(main):  # (nothing set aside)
        return main
    u8 = np.frombuffer(buf, dtype=np.uint8)
    offs = np.array(at, dtype=np.int64)
    head = _rows_at(u8, offs, 31)  # opcode, length, channel, sequence, log and publish times
    length_all = head[:, 1:9].copy().view("<u8")[:, 0]
    cid_all = head[:, 9:11].copy().view("<u2")[:, 0]
    times = head[:, 15:31].copy().view("<u8")
    lt_all = times[:, 0]
    is_main = np.ones(offs.size, dtype=bool)
    aside = [c for c, k in kind.items() if k == 2]
    for c in aside:
        is_main &= cid_all != c
    if (lt_all[1:] < lt_all[:-1]).any():  # (a recorder writes in order: no sort then)
        order = np.argsort(lt_all, kind="stable")
        main_index = np.cumsum(is_main) - 1
        main = [main[i] for i in main_index[order[is_main[order]]].tolist()]
        offs, length_all, cid_all = offs[order], length_all[order], cid_all[order]
        times, is_main = times[order], is_main[order]
        lt_all = times[:, 0]
    keys: dict[Any, list[int]] = {}
    for c in aside:
        keys.setdefault(side[c], []).append(c)
    seq = np.full(offs.size, -1, dtype=np.int64)
    groups: dict[Any, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = {}
    before: dict[Any, np.ndarray] = {}
    for g, (key, cids) in enumerate(keys.items()):
        sel = cid_all == cids[0]
        for c in cids[1:]:
            sel |= cid_all == c
        lengths = length_all[sel]
        lt = lt_all[sel]
        if (lengths != lengths[0]).any() or lengths[0] == 22 or (lt >= 2**63).any():
            return None
        seq[sel] = g
        groups[key] = (lt.astype(np.int64), times[sel, 1], cid_all[sel].astype(np.int64),
                       _rows_at(u8, offs[sel] + 31, int(lengths[0]) - 22))
        before[key] = np.cumsum(sel)[is_main]
    return SplitMessages(main, groups, before, int(lt_all[-1]), seq)


def add_table_record(op: int, buf: bytes | memoryview, body: int, tables: Tables) -> str | None:
    """Parse a schema or channel record into ``tables`` (first one wins); the fault, if any."""
    try:
        if op == OP_SCHEMA:
            sc = parse_schema(buf, body)
            tables.schemas.setdefault(sc.id, sc)
        else:
            ch = parse_channel(buf, body)
            tables.channels.setdefault(ch.id, ch)
    except (struct.error, UnicodeDecodeError) as exc:
        return f"corrupt {op_name(op)} record ({exc})"
    return None


def _zstd_blocks(data: bytes) -> list[int]:
    """Ends (offsets in ``data``) of the compressed blocks of zstd frames, from their headers
    alone; stops at the first header that does not parse (damage: the decoder sees it)."""
    ends: list[int] = []
    pos, size = 0, len(data)
    while pos + 6 <= size:
        if data[pos: pos + 4] != b"\x28\xb5\x2f\xfd":
            break
        fhd = data[pos + 4]
        single = (fhd >> 5) & 1
        fcs = (fhd >> 6) & 3
        pos += 5 + (0 if single else 1) + (0, 1, 2, 4)[fhd & 3]
        pos += (1 if single else 0, 2, 4, 8)[fcs]
        while pos + 3 <= size:
            head = data[pos] | data[pos + 1] << 8 | data[pos + 2] << 16
            last, kind, bsize = head & 1, (head >> 1) & 3, head >> 3
            if kind == 3:
                return ends
            pos += 3 + (1 if kind == 1 else bsize)
            ends.append(min(pos, size))
            if last:
                break
        else:
            break
        if fhd & 4:
            pos += 4
    return ends


def _lz4_blocks(data: bytes) -> list[int]:
    """Ends of the blocks of lz4 frames, from their headers alone (as :func:`_zstd_blocks`)."""
    ends: list[int] = []
    pos, size = 0, len(data)
    while pos + 7 <= size:
        if data[pos: pos + 4] != b"\x04\x22\x4d\x18":
            break
        flg = data[pos + 4]
        pos += 4 + 2 + (8 if flg & 0x08 else 0) + (4 if flg & 0x01 else 0) + 1
        block_sum = 4 if flg & 0x10 else 0
        while pos + 4 <= size:
            (word,) = _U32.unpack_from(data, pos)
            if word == 0:
                pos += 4
                break
            pos += 4 + (word & 0x7FFFFFFF) + block_sum
            ends.append(min(pos, size))
        else:
            break
        if flg & 0x04:
            pos += 4
    return ends


@dataclass
class Decoded:
    """A chunk payload decompressed block by block: the output, where each compressed block's
    output ends in it, and the decoder's error (None when it decoded to the end)."""

    data: bytes
    block_ends: list[int] | None  # None: decoded in one go (ask again with whole=False)
    error: str | None = None


def decompress_blocks(compression: str, data: bytes | memoryview, size: int,
                      limit: int = MAX_CHUNK_BYTES, whole: bool = True) -> Decoded:
    """Decompress a chunk payload one compressed block at a time, to at most ``min(size,
    limit)`` bytes (more raises ValueError: a decompression bomb or a damaged size).

    Output before the block in which a decoder error occurs, or before the block where the
    damage began, is exactly what the writer wrote (each block decodes from the bytes before
    it); ``block_ends`` lets the caller drop whole blocks after damage. Work is bounded by the
    output cap: one block yields at most 128 KiB (zstd) or 4 MiB (lz4).

    ``whole``: a zstd frame that declares its content size within the cap is first decoded in
    one call (the common, fast case; ``block_ends`` is then None); any failure falls back to
    the block-by-block decoding.
    """
    if size > limit:
        raise ValueError(f"declared uncompressed size {size} bytes is above the "
                         f"{limit}-byte limit")
    raw = bytes(data)
    if compression == "":
        if len(raw) > size:
            raise ValueError(f"payload holds more than its declared {size} bytes")
        return Decoded(raw, [len(raw)])
    if compression == "zstd":
        if whole:
            try:
                declared = zstandard.frame_content_size(raw)
                if 0 <= declared <= size:
                    out = zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
                    if len(out) <= size:
                        return Decoded(out, None)
            except zstandard.ZstdError:
                pass
        dec: Any = zstandard.ZstdDecompressor().decompressobj()
        ends = _zstd_blocks(raw)
        errors: tuple[type[Exception], ...] = (zstandard.ZstdError,)
    elif compression == "lz4":
        if _lz4 is None:
            raise ValueError("lz4 compression, but the lz4 package is not installed")
        dec = _lz4.LZ4FrameDecompressor()
        ends = _lz4_blocks(raw)
        errors = (RuntimeError,)
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if not ends or ends[-1] < len(raw):
        ends.append(len(raw))
    out = bytearray()
    block_ends: list[int] = []
    start = 0
    error = None
    for end in ends:
        try:
            piece = dec.decompress(raw[start:end])
        except errors as exc:
            error = f"{type(exc).__name__}: {exc}"
            break
        out += piece
        if len(out) > size:
            raise ValueError(f"payload decompresses to more than its declared {size} bytes")
        block_ends.append(len(out))
        start = end
        if getattr(dec, "eof", False) and compression == "lz4" and end < len(raw):
            dec = _lz4.LZ4FrameDecompressor()  # a following frame
    return Decoded(bytes(out), block_ends, error)


def decompress(compression: str, data: bytes | memoryview, size: int,
               partial: bool = False, limit: int = MAX_CHUNK_BYTES) -> bytes:
    """Chunk payload → records (bounded as :func:`decompress_blocks`); ``partial``: the payload
    was cut, return what decodes; otherwise a decoder error raises ValueError."""
    d = decompress_blocks(compression, data, size, limit)
    if d.error and not partial:
        raise ValueError(f"payload does not decompress ({d.error})")
    return d.data


# -- CRC-32 single-bit error location ----------------------------------------------------------
_POLY = 0xEDB88320  # zlib's (reflected) CRC-32 polynomial


def _x(r: int) -> int:
    """The CRC register after one zero input bit (reflected form)."""
    return (r >> 1) ^ _POLY if r & 1 else r >> 1


def _x_inv(r: int) -> int:
    """Inverse of :func:`_x` (the polynomial's top bit tells what was shifted out)."""
    return (((r ^ _POLY) << 1) | 1) & 0xFFFFFFFF if r & 0x80000000 else (r << 1) & 0xFFFFFFFF


def _apply(cols: list[int], v: int) -> int:
    out, i = 0, 0
    while v:
        if v & 1:
            out ^= cols[i]
        v >>= 1
        i += 1
    return out


def _power(cols: list[int], e: int) -> list[int]:
    result = [1 << i for i in range(32)]
    base = cols
    while e:
        if e & 1:
            result = [_apply(base, c) for c in result]
        base = [_apply(base, c) for c in base]
        e >>= 1
    return result


def locate_bit_flip(data: bytes, expected_crc: int) -> tuple[int, int] | None:
    """Where one flipped bit would make ``data`` match ``expected_crc``: (byte, bit) or None.

    CRC-32 is linear: the syndrome ``crc(data) ^ expected`` of a single-bit error at the k-th
    bit from the end is X^k(P) in the register's algebra, so k is a discrete logarithm, found
    with baby-step giant-step in O(sqrt(8 n)) steps (a few ms for a 1 MiB chunk). CRC-32 has
    Hamming distance >= 3 far beyond any chunk size, so a single-bit error is unique; the
    answer is verified by flipping the bit back and recomputing the CRC.
    """
    n_bits = 8 * len(data)
    syndrome = zlib.crc32(data) ^ expected_crc
    if n_bits == 0 or syndrome == 0:
        return None
    m = max(1, math.isqrt(n_bits) + 1)
    baby: dict[int, int] = {}
    r = _POLY
    for j in range(m):
        baby.setdefault(r, j)
        r = _x(r)
    giant = _power([_x_inv(1 << i) for i in range(32)], m)
    g = syndrome
    for i in range((n_bits + m - 1) // m + 1):
        j = baby.get(g)
        if j is not None:
            k = i * m + j
            if k < n_bits:
                step = n_bits - 1 - k
                byte, bit = divmod(step, 8)
                fixed = bytearray(data)
                fixed[byte] ^= 1 << bit
                if zlib.crc32(fixed) == expected_crc:
                    return byte, bit
            return None
        g = _apply(giant, g)
    return None


# -- checked parsing -----------------------------------------------------------------------------
@dataclass
class _Bounds:
    """What a chunk promises about its messages: log times within [start, end]."""

    start_time: int
    end_time: int

    def ok(self, t: int) -> bool:
        return self.start_time <= t <= self.end_time


def _record_end(buf: bytes, p: int, tables: Tables, bounds: _Bounds | None) -> int | None:
    """End of the record at ``p`` if it is a sound record of a chunk, else None (no side
    effects: schemas and channels are parsed into a scratch table)."""
    size = len(buf)
    if p + 9 > size:
        return None
    op, length = _REC.unpack_from(buf, p)
    end = p + 9 + length
    if op not in _INNER_OPS or end > size:
        return None
    if op == OP_MESSAGE:
        if length < 22:
            return None
        cid, _, log_time, _ = _MSG.unpack_from(buf, p + 9)
        ch = tables.channels.get(cid)
        if ch is None or (bounds is not None and not bounds.ok(log_time)):
            return None
        if ch.message_encoding == "cdr" and (length < 26 or buf[p + 31] != 0
                                             or buf[p + 32] > 0x0B):
            return None
        return end
    scratch = Tables()
    return None if add_table_record(op, buf, p + 9, scratch) else end


_INNER_START = re.compile(rb"[\x03\x04\x05]")


def _resync(buf: bytes, start: int, tables: Tables, bounds: _Bounds | None) -> int | None:
    """The next offset after ``start`` where a sound record begins that is followed by another
    sound record or by the end of ``buf`` (two in a row make a false start unlikely)."""
    size = len(buf)
    for m in _INNER_START.finditer(buf, start + 1):
        q = m.start()
        end = _record_end(buf, q, tables, bounds)
        if end is None:
            continue
        if end == size or _record_end(buf, end, tables, bounds) is not None:
            return q
    return None


def parse_checked(buf: bytes, tables: Tables, out: list[RawMessage],
                  wanted: Callable[[int], bool] | None, bounds: _Bounds | None,
                  spans: list[tuple[int, int]] | None = None) -> list[tuple[int, str]]:
    """Parse a chunk's records checking each one; resume at the next sound record boundary
    after a damaged one. Returns the problems found, ``(offset, text)`` (empty: all sound).

    ``spans``, when given, receives the byte range of every message appended to ``out``.
    """
    problems: list[tuple[int, str]] = []
    pos, size = 0, len(buf)
    while pos < size:
        end = _record_end(buf, pos, tables, bounds)
        if end is None:
            nxt = _resync(buf, pos, tables, bounds)
            problems.append((pos, f"damaged record at byte {pos} of the chunk's records; "
                                  + (f"resumed at byte {nxt}" if nxt is not None
                                     else "nothing sound after it")))
            if nxt is None:
                break
            pos = nxt
            continue
        op = buf[pos]
        if op == OP_MESSAGE:
            cid, _, log_time, pub_time = _MSG.unpack_from(buf, pos + 9)
            if wanted is None or wanted(cid):
                out.append((log_time, pub_time, cid, buf[pos + 31: end]))
                if spans is not None:
                    spans.append((pos, end))
        else:
            add_table_record(op, buf, pos + 9, tables)
        pos = end
    return problems


def _keep_before_damage(out: list[RawMessage], spans: list[tuple[int, int]],
                        block_ends: list[int], first_bad: int) -> int:
    """Drop the messages from the start of the compressed block in which damage (first seen at
    output offset ``first_bad``) began; returns how many were dropped."""
    starts = [0] + block_ends[:-1]
    cut = 0
    for a, b in zip(starts, block_ends):
        if a <= first_bad < b or first_bad < a:
            cut = a
            break
    else:
        cut = block_ends[-1] if block_ends else 0
    keep = sum(1 for _, b in spans if b <= cut)
    dropped = len(out) - keep
    del out[keep:]
    return dropped


def read_chunk(buf: bytes | memoryview, body: int, end: int, tables: Tables,
               wanted: Callable[[int], bool] | None, uniform: bool = False,
               side: dict[int, Any] | None = None,
               ) -> tuple[list[RawMessage] | UniformMessages | SplitMessages, str | None]:
    """Parse the chunk record whose body spans ``buf[body:end]`` (``end`` may cut it short).
    ``side``: the messages of these channels set aside as arrays where the chunk is sound
    (:func:`parse_split`).

    Returns the messages and None, or the messages salvaged and what was wrong:

    * CRC matches: parsed fast.
    * no CRC: every record checked, parsing resumes at the next sound record after damage.
    * CRC fails and one flipped bit explains it: that bit's message is dropped, the rest kept.
    * CRC fails otherwise, or the payload does not decompress: uncompressed chunks keep every
      sound record; compressed ones keep what their blocks before the damage decoded to.
    * cut by the end of the file: what its complete blocks hold.
    """
    out: list[RawMessage] = []
    try:
        t_start, t_end, usize, ucrc = _CHUNK_HEAD.unpack_from(buf, body)
        compression, pos = _str(buf, body + 28)
        (rlen,) = _U64.unpack_from(buf, pos)
    except (struct.error, UnicodeDecodeError):
        return out, "chunk header cut or corrupt"
    pos += 8
    cut = pos + rlen > end
    if rlen > RECORD_LIMIT or compression not in _COMPRESSIONS:
        return out, f"corrupt chunk header (compression {compression[:16]!r}, length {rlen})"
    try:
        dec = decompress_blocks(compression, buf[pos: min(pos + rlen, end)], usize)
    except ValueError as exc:
        return out, f"chunk refused: {exc}"
    except Exception as exc:  # any decompressor failure is damage, never a crash mid-read
        return out, f"chunk payload does not decompress ({type(exc).__name__}: {exc})"
    records = dec.data
    bounds = _Bounds(t_start, t_end) if t_start <= t_end else None
    complete = not cut and dec.error is None and len(records) == usize
    if complete and ucrc and zlib.crc32(records) == ucrc:
        if uniform:  # (``uniform``: such a chunk as arrays, see parse_uniform)
            got = parse_uniform(records, tables, wanted)
            if got is not None:
                return got, None
        if side is not None:
            split = parse_split(records, tables, wanted, side)
            if split is not None:
                return split, None
        _, fault = parse_inner(records, tables, out, wanted)
        return out, fault
    if complete and ucrc:
        flip = locate_bit_flip(records, ucrc)
        if flip is not None:
            byte, bit = flip
            fixed = bytearray(records)
            fixed[byte] ^= 1 << bit
            spans: list[tuple[int, int]] = []
            parse_checked(bytes(fixed), tables, out, wanted, bounds, spans)
            hit = [i for i, (a, b) in enumerate(spans) if a <= byte < b]
            for i in reversed(hit):
                del out[i]
            what = "the message holding it dropped" if hit else "it lies outside any message"
            return out, (f"chunk CRC mismatch: one flipped bit at byte {byte} of its records "
                         f"located; {what}, the other {len(out)} messages kept")
    spans = []
    problems = parse_checked(records, tables, out, wanted, bounds, spans)
    dropped = 0
    if compression and (problems or dec.error is not None):
        # Output of a compressed block after damage cannot be trusted: keep whole blocks before.
        first_bad = problems[0][0] if problems else len(records)
        ends = dec.block_ends
        if ends is None:
            ends = decompress_blocks(compression, buf[pos: min(pos + rlen, end)], usize,
                                     whole=False).block_ends or []
        dropped = _keep_before_damage(out, spans, ends, first_bad)
    detail = (f" ({problems[0][1]})" if problems else "") + (
        f"; {dropped} messages of the damaged block(s) dropped" if dropped else "")
    if cut:
        return out, "chunk cut short" + detail
    if dec.error is not None:
        return out, f"chunk payload does not decompress ({dec.error}){detail}"
    if len(records) != usize:
        return out, f"chunk holds {len(records)} bytes, its header says {usize}{detail}"
    if ucrc:
        return out, (f"chunk CRC mismatch, damage not located: kept the {len(out)} messages "
                     f"whose records are sound{detail}")
    return out, (f"damage in a chunk without CRC{detail}" if problems else None)


@dataclass
class ScanState:
    """Progress of a sequential scan: messages seen, the fault that ended it (if any), and the
    damage it read past (``problems``, the first :data:`MAX_PROBLEMS`; ``damaged`` counts all)."""

    messages: int = 0
    footer: bool = False
    fault: ScanFault | None = None
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    damaged: int = 0

    def problem(self, text: str) -> None:
        self.damaged += 1
        if len(self.problems) < MAX_PROBLEMS:
            self.problems.append(text)


_TOP_START = re.compile(rb"[\x03\x04\x05\x06]")


def _top_record_ok(buf: Any, q: int, size: int, tables: Tables) -> int | None:
    """End of a plausible top-level schema/channel/message/chunk record at ``q``, else None."""
    if q + 9 > size:
        return None
    op, length = _REC.unpack_from(buf, q)
    end = q + 9 + length
    if end > size:
        return None
    if op == OP_CHUNK:
        try:
            t0, t1, usize, _ = _CHUNK_HEAD.unpack_from(buf, q + 9)
            comp, p = _str(buf, q + 9 + 28)
            (rlen,) = _U64.unpack_from(buf, p)
        except (struct.error, UnicodeDecodeError):
            return None
        if comp not in _COMPRESSIONS or p + 8 + rlen != end or t0 > t1 or usize > MAX_CHUNK_BYTES:
            return None
        return end
    if length > MAX_RECORD_BYTES:
        return None
    if op == OP_MESSAGE:
        if length < 22 or _MSG.unpack_from(buf, q + 9)[0] not in tables.channels:
            return None
        return end
    scratch = Tables()
    return None if add_table_record(op, buf, q + 9, scratch) else end


def _resync_top(buf: Any, start: int, size: int, tables: Tables) -> int | None:
    """The next offset after ``start`` where a plausible top-level record starts that is
    followed by another (or by a record of any opcode, as summaries and indexes follow)."""
    view = memoryview(buf)
    for m in _TOP_START.finditer(view, start + 1):
        q = m.start()
        end = _top_record_ok(buf, q, size, tables)
        if end is None:
            continue
        if end + 9 <= size:
            op, length = _REC.unpack_from(buf, end)
            if op <= 0x10 and end + 9 + length <= size:
                return q
        elif end == size:
            return q
    return None


def scan(buf: bytes | memoryview, tables: Tables, state: ScanState,
         wanted: Callable[[int], bool] | None, group_size: int = 4096,
         ) -> Iterator[list[RawMessage]]:
    """Read the file ``buf`` record by record from the start: yields groups of messages.

    A clean end (Footer, then the trailing magic) sets ``state.footer``. A damaged chunk is
    salvaged as :func:`read_chunk` does and the scan goes on; a damaged top-level record is
    skipped up to the next plausible record (both named in ``state.problems``). The scan ends
    with ``state.fault`` set at a record cut by the end of the file (also a footer or trailing
    magic cut short) or damage with nothing sound after it, after every complete message before
    it has been yielded.
    """
    size = len(buf)
    pos = len(MAGIC)
    loose: list[RawMessage] = []
    unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
    while True:
        if pos == size:
            state.fault = ScanFault(pos, "file ends without a footer", truncated=True)
            break
        if pos + 9 > size:
            state.fault = ScanFault(pos, "file ends inside a record header", truncated=True)
            break
        op, length = unpack_rec(buf, pos)
        body = pos + 9
        nxt = body + length
        bad = ""
        if op == OP_CHUNK:
            if length > RECORD_LIMIT:
                bad = f"corrupt chunk record (length {length})"
        elif length > MAX_RECORD_BYTES and nxt <= size:
            bad = f"corrupt {op_name(op)} record (length {length})"
        elif op == OP_MESSAGE and length < 22 and nxt <= size:
            bad = f"corrupt message record (length {length})"
        if bad:
            if loose:
                yield loose
                loose = []
            resume = _resync_top(buf, pos, size, tables)
            if resume is None:
                state.fault = ScanFault(pos, bad, truncated=False)
                break
            state.problem(f"damaged at byte {pos} ({bad}); resumed at byte {resume}")
            pos = resume
            continue
        if op == OP_MESSAGE:
            if nxt > size:
                state.fault = ScanFault(pos, "file ends inside a message", truncated=True)
                break
            cid, _, log_time, pub_time = unpack_msg(buf, body)
            if wanted is None or wanted(cid):
                loose.append((log_time, pub_time, cid, bytes(buf[body + 22: nxt])))
                state.messages += 1
                if len(loose) >= group_size:
                    yield loose
                    loose = []
            pos = nxt
            continue
        if loose:
            yield loose
            loose = []
        if op == OP_CHUNK:
            msgs, fault = read_chunk(buf, body, min(nxt, size), tables, wanted)
            state.messages += len(msgs)
            if msgs:
                yield msgs
            if nxt > size:
                state.fault = ScanFault(pos, "file ends inside a chunk" +
                                        (f" ({fault})" if fault else ""), truncated=True)
                break
            if fault:
                state.problem(f"chunk at byte {pos} is damaged ({fault}); kept {len(msgs)} of "
                              "its messages and read on")
        elif nxt > size:
            state.fault = ScanFault(pos, f"file ends inside a {op_name(op)} record",
                                    truncated=True)
            break
        elif op == OP_SCHEMA or op == OP_CHANNEL:
            problem = add_table_record(op, buf, body, tables)
            if problem:
                state.problem(f"damaged at byte {pos} ({problem}); skipped")
        elif op == OP_METADATA:
            try:
                if len(state.metadata) < MAX_PROBLEMS:
                    state.metadata.append(parse_metadata(memoryview(buf)[:nxt], body))
            except (struct.error, UnicodeDecodeError):
                pass
        elif op == OP_FOOTER:
            if nxt + len(MAGIC) > size:
                state.fault = ScanFault(nxt, "file ends inside its trailing magic (cut after "
                                        "the footer)", truncated=True)
            elif bytes(buf[nxt: nxt + len(MAGIC)]) != MAGIC:
                state.fault = ScanFault(nxt, "the trailing magic after the footer is damaged",
                                        truncated=False)
            else:
                state.footer = True
                if nxt + len(MAGIC) != size:
                    state.problem(f"{size - nxt - len(MAGIC)} bytes after the trailing magic")
            break
        pos = nxt
    if loose:
        yield loose


@dataclass
class Summary:
    """What the summary section of a finished file says."""

    tables: Tables
    chunk_indexes: list[ChunkIndexRec]
    counts: dict[int, int] | None
    metadata_offsets: list[int]


def read_summary(buf: bytes | memoryview) -> Summary | None:
    """The summary of a finished file, or None (no footer, no summary, or it is corrupt)."""
    size = len(buf)
    if size < len(MAGIC) * 2 + FOOTER_SIZE or bytes(buf[size - 8:]) != MAGIC:
        return None
    op, length, start, _, _ = _FOOTER.unpack_from(buf, size - 8 - FOOTER_SIZE)
    footer_at = size - 8 - FOOTER_SIZE
    if op != OP_FOOTER or length != 20 or start == 0 or not 8 <= start <= footer_at:
        return None
    tables = Tables()
    chunks: list[ChunkIndexRec] = []
    counts: dict[int, int] | None = None
    meta_offsets: list[int] = []
    pos = start
    view = memoryview(buf)
    try:
        while pos < footer_at:
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            if body + length > footer_at:
                return None
            rec = view[body: body + length]  # each record parsed within its own bounds
            if op == OP_SCHEMA:
                sc = parse_schema(rec, 0)
                tables.schemas[sc.id] = sc
            elif op == OP_CHANNEL:
                ch = parse_channel(rec, 0)
                tables.channels[ch.id] = ch
            elif op == OP_CHUNK_INDEX:
                if len(chunks) >= MAX_CHUNK_INDEXES:
                    return None  # a summary this large is not believed: read sequentially
                chunks.append(parse_chunk_index(rec, 0))
            elif op == OP_STATISTICS:
                counts = parse_statistics(rec, 0)
            elif op == 13:  # metadata index: offset, length, name
                meta_offsets.append(_U64.unpack_from(rec, 0)[0])
            pos = body + length
    except (struct.error, UnicodeDecodeError):
        return None
    finally:
        view.release()
    return Summary(tables, chunks, counts, meta_offsets)
