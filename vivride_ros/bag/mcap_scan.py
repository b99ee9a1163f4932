"""Low-level MCAP record parsing for :mod:`vivride_ros.bag.mcap_io`: fast and fault tolerant.

The ``mcap`` package's readers parse through ``BytesIO`` streams and refuse unfinished files; this
module parses records with precompiled :mod:`struct` formats straight from a memory map and stops
cleanly at the first fault, keeping everything before it — including the complete messages of a
chunk cut short (a truncated zstd/lz4 stream is decompressed as far as it goes).

Internally a message is a tuple ``(log_time, publish_time, channel_id, data)``; a *group* is the
list of messages of one chunk (or of a run of unchunked messages), in file order.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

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
#: Records larger than this are taken as corruption (4 GiB, the mcap package's limit).
RECORD_LIMIT = 4 * 2**30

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
    start, end, offset, length = struct.unpack_from("<QQQQ", buf, pos)
    (n,) = _U32.unpack_from(buf, pos + 32)
    ids = frozenset(
        _U16.unpack_from(buf, pos + 36 + i)[0] for i in range(0, n, 10)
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
    out = {}
    for p in range(pos, pos + n, 10):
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


def _stream_prefix(decompressor: object, errors: tuple[type[Exception], ...],
                   data: bytes) -> bytes:
    """What a streaming decompressor makes of a cut payload (b"" when it makes nothing)."""
    try:
        return decompressor.decompress(data)  # type: ignore[attr-defined]
    except errors:
        return b""


def decompress(compression: str, data: bytes | memoryview, size: int,
               partial: bool = False) -> bytes:
    """Chunk payload → records. ``partial``: the payload was cut; return as much as decodes."""
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        if partial:
            return _stream_prefix(zstandard.ZstdDecompressor().decompressobj(),
                                  (zstandard.ZstdError,), bytes(data))
        return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=size)
    if compression == "lz4":
        if _lz4 is None:
            raise ValueError("lz4 compression, but the lz4 package is not installed")
        if partial:
            return _stream_prefix(_lz4.LZ4FrameDecompressor(), (RuntimeError,), bytes(data))
        return _lz4.decompress(bytes(data))
    raise ValueError(f"unsupported chunk compression {compression!r}")


def read_chunk(buf: bytes | memoryview, body: int, end: int, tables: Tables,
               wanted: Callable[[int], bool] | None) -> tuple[list[RawMessage], str | None]:
    """Parse the chunk record whose body spans ``buf[body:end]`` (``end`` may cut it short).

    Returns the messages and None, or the messages salvaged and what was wrong.
    """
    out: list[RawMessage] = []
    try:
        _, _, usize, ucrc = _CHUNK_HEAD.unpack_from(buf, body)
        compression, pos = _str(buf, body + 28)
        (rlen,) = _U64.unpack_from(buf, pos)
    except (struct.error, UnicodeDecodeError):
        return out, "chunk header cut or corrupt"
    pos += 8
    cut = pos + rlen > end
    if usize > RECORD_LIMIT or rlen > RECORD_LIMIT:
        return out, f"corrupt chunk header (sizes {rlen} / {usize} bytes)"
    try:
        records = decompress(compression, buf[pos: min(pos + rlen, end)], usize, partial=cut)
    except Exception as exc:  # any decompressor failure is damage, never a crash mid-read
        return out, f"chunk payload does not decompress ({type(exc).__name__}: {exc})"
    if not cut and ucrc and zlib.crc32(records) != ucrc:
        # The damage cannot be located: none of its messages can be trusted.
        return out, "chunk CRC mismatch, its messages dropped"
    _, fault = parse_inner(records, tables, out, wanted)
    if cut:
        return out, "chunk cut short" + (f" ({fault})" if fault else "")
    if not cut and len(records) != usize:
        return out, f"chunk holds {len(records)} bytes, its header says {usize}"
    return out, fault


@dataclass
class ScanState:
    """Progress of a sequential scan: messages seen, and the fault that ended it (if any)."""

    messages: int = 0
    footer: bool = False
    fault: ScanFault | None = None
    metadata: list[tuple[str, dict[str, str]]] = field(default_factory=list)


def scan(buf: bytes | memoryview, tables: Tables, state: ScanState,
         wanted: Callable[[int], bool] | None, group_size: int = 4096,
         ) -> Iterator[list[RawMessage]]:
    """Read the file ``buf`` record by record from the start: yields groups of messages.

    A clean end (Footer + magic) sets ``state.footer``; anything else — a record cut by the end of
    the file, an absurd length, a chunk that does not decompress — ends the scan with
    ``state.fault`` set, after every complete message before it has been yielded.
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
        if length > RECORD_LIMIT:
            state.fault = ScanFault(pos, f"corrupt {op_name(op)} record (length {length})",
                                    truncated=False)
            break
        if op == OP_MESSAGE:
            if nxt > size:
                state.fault = ScanFault(pos, "file ends inside a message", truncated=True)
                break
            if length < 22:
                state.fault = ScanFault(pos, f"corrupt message record (length {length})",
                                        truncated=False)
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
                state.fault = ScanFault(pos, fault, truncated=False)
                break
        elif nxt > size:
            state.fault = ScanFault(pos, f"file ends inside a {op_name(op)} record",
                                    truncated=True)
            break
        elif op == OP_SCHEMA or op == OP_CHANNEL:
            bad = add_table_record(op, buf, body, tables)
            if bad:
                state.fault = ScanFault(pos, bad, truncated=False)
                break
        elif op == OP_METADATA:
            try:
                state.metadata.append(parse_metadata(buf, body))
            except (struct.error, UnicodeDecodeError):
                pass
        elif op == OP_FOOTER:
            state.footer = True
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
    try:
        while pos < footer_at:
            op, length = _REC.unpack_from(buf, pos)
            body = pos + 9
            if body + length > footer_at:
                return None
            if op == OP_SCHEMA:
                sc = parse_schema(buf, body)
                tables.schemas[sc.id] = sc
            elif op == OP_CHANNEL:
                ch = parse_channel(buf, body)
                tables.channels[ch.id] = ch
            elif op == OP_CHUNK_INDEX:
                chunks.append(parse_chunk_index(buf, body))
            elif op == OP_STATISTICS:
                counts = parse_statistics(buf, body)
            elif op == 13:  # metadata index: offset, length, name
                meta_offsets.append(_U64.unpack_from(buf, body)[0])
            pos = body + length
    except (struct.error, UnicodeDecodeError):
        return None
    return Summary(tables, chunks, counts, meta_offsets)
