"""Zero the alignment padding of CDR messages, so that equal messages are equal bytes.

rclpy's ``serialize_message`` leaves the bytes CDR skips for alignment uninitialised: the same
message serialized in two processes (or at two moments) can differ in them. Decoders never read
padding, but files written from the same data then differ, and so do their digests and any
duplicate detection that compares bytes. :func:`zero_padding` walks a message by its type's
``.msg`` definition (looked up as :mod:`~vivride_ros.bag.msgdefs` does) and writes zeros into
every padding byte, as the CDR encoders that zero-initialise their buffer (Fast CDR with a fresh
buffer, the ``rosbags`` library) produce them.

The walk follows plain CDR (XCDR1, what ROS 2 uses on DDS and rosbag2 stores): offsets count from
the end of the 4-byte encapsulation header; a primitive of size s is aligned to min(s, 8); a
string is a uint32 length (NUL included) and its bytes; a sequence a uint32 count and its elements;
a fixed array its elements; a nested message its fields, with no alignment of its own. A message
whose bytes do not fit its definition (or a type with ``wstring``) is returned unchanged: this only
ever removes garbage, it never reinterprets data.
"""

from __future__ import annotations

import functools
import re
import struct

from .msgdefs import _strip_comment, definition_path, normalize_type_name, split_type_name

__all__ = ["zero_padding"]

_SIZES = {"bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
          "int32": 4, "uint32": 4, "float32": 4, "int64": 8, "uint64": 8, "float64": 8}

#: The walk of a type: ops ("p", align, nbytes) primitives, ("s",) a string, ("q", ops) a
#: sequence of elements walked by ``ops`` (``("e", align, size)`` for primitive elements).
_Op = tuple


class _Unsupported(Exception):
    pass


def _merge(ops: list[_Op]) -> list[_Op]:
    """Consecutive primitives as one op where the second needs no alignment after the first."""
    out: list[_Op] = []
    for op in ops:
        if (op[0] == "p" and out and out[-1][0] == "p" and op[1] <= out[-1][1]
                and out[-1][2] % op[1] == 0):
            out[-1] = ("p", out[-1][1], out[-1][2] + op[2])
        else:
            out.append(op)
    return out


@functools.lru_cache(maxsize=None)
def _ops(type_name: str) -> tuple[_Op, ...]:
    """The walk of ``type_name`` (``pkg/msg/Type``) from its ``.msg`` definition."""
    pkg = split_type_name(type_name)[0]
    out: list[_Op] = []
    for raw in definition_path(type_name).read_text(encoding="utf-8").splitlines():
        line = _strip_comment(raw).strip()
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            raise _Unsupported(line)
        ftype, rest = parts
        if re.match(r"\w+\s*=", rest):
            continue  # a constant: NAME=VALUE
        array: int | None = None  # None: one value, -1: a sequence, else a fixed length
        m = re.fullmatch(r"(.+?)\[(<=)?(\d*)\]", ftype)
        if m:
            ftype = m.group(1)
            array = -1 if (m.group(2) or not m.group(3)) else int(m.group(3))
        ftype = re.sub(r"<=\d+$", "", ftype)  # bounded string
        if ftype in _SIZES:
            size = _SIZES[ftype]
            if array == -1:
                out.append(("q", (("e", min(size, 8), size),)))
            elif array is None or array > 0:
                out.append(("p", min(size, 8), size * (1 if array is None else array)))
            continue
        if ftype == "string":
            one: list[_Op] = [("s",)]
        elif ftype == "wstring":
            raise _Unsupported("wstring")
        else:
            one = list(_ops(normalize_type_name(ftype if "/" in ftype else f"{pkg}/{ftype}")))
        if array == -1:
            out.append(("q", tuple(one)))
        else:
            out.extend(one * (1 if array is None else array))
    return tuple(_merge(out))


def _walk(buf: bytearray, pos: int, ops: tuple[_Op, ...], u32: struct.Struct) -> int:
    for op in ops:
        kind = op[0]
        if kind == "p":
            pos = _pad(buf, pos, op[1]) + op[2]
        elif kind == "s":
            pos = _pad(buf, pos, 4)
            (n,) = u32.unpack_from(buf, pos)
            pos += 4 + n
        else:
            pos = _pad(buf, pos, 4)
            (count,) = u32.unpack_from(buf, pos)
            pos += 4
            elem = op[1]
            if elem[0][0] == "e":
                if count:
                    pos = _pad(buf, pos, elem[0][1]) + elem[0][2] * count
            else:
                for _ in range(count):
                    pos = _walk(buf, pos, elem, u32)
        if pos > len(buf):
            raise struct.error("past the end")
    return pos


def _pad(buf: bytearray, pos: int, align: int) -> int:
    """Zero the bytes from ``pos`` to the next multiple of ``align`` after the header."""
    end = 4 + ((pos - 4 + align - 1) // align) * align
    if end > pos:
        if end > len(buf):
            raise struct.error("past the end")
        buf[pos:end] = bytes(end - pos)
    return end


def zero_padding(data: bytes, type_name: str) -> bytes:
    """``data`` (a CDR message of ``type_name``, encapsulation header included) with every
    alignment padding byte zero, and a trailing pad after the last field (at most 7 bytes)
    zero; ``data`` itself when it does not fit the definition (see the module text)."""
    if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
        return data
    try:
        ops = _ops(normalize_type_name(type_name))
    except (_Unsupported, LookupError, ValueError):
        return data
    buf = bytearray(data)
    u32 = struct.Struct("<I" if data[1] == 1 else ">I")
    try:
        end = _walk(buf, 4, ops, u32)
    except (struct.error, MemoryError, OverflowError):
        return data
    if not 0 <= len(buf) - end < 8:
        return data
    buf[end:] = bytes(len(buf) - end)
    return bytes(buf)
