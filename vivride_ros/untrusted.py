"""Reading untrusted input with bounded work: regular files only, size caps, YAML with limits,
and short quotes of bad values in error messages.

Every file the project reads from the user or from a recording (configuration YAML, the state
file, rosbag2 ``metadata.yaml``, MCAP files, QoS metadata text) goes through these helpers, so
that a FIFO, a device, a huge file, a YAML "billion laughs" or a 20 000-deep list is refused with
a message instead of hanging, exhausting memory or raising a RecursionError deep inside a parser.

* :func:`open_regular` / :func:`read_regular`: open without blocking, refuse anything that is not
  a regular file, read at most ``max_bytes``.
* :func:`load_yaml_text`: PyYAML's safe loader with a size cap (:data:`MAX_YAML_BYTES`), a nesting
  limit (:data:`MAX_YAML_DEPTH`), a limit on the size after alias expansion
  (:data:`MAX_YAML_NODES`, which stops "billion laughs"), recursive aliases refused, and duplicate
  mapping keys refused.
* :func:`quote`: ``repr`` of a value cut to :data:`QUOTE_CHARS` characters, without walking a
  huge or deeply shared structure.
* :func:`printable`: a text from outside (an operator's reason, a name in a message) with every
  character that could change how a terminal or a page shows it (controls, ANSI escapes, bidi
  overrides, zero-width characters, line separators) written as a visible escape (``\\n``,
  ``\\x1b``, ``\\u202e``), so it prints on one line and reads as typed; :func:`name_problem`
  says why a text cannot be a person's name (it must show a letter or digit and hold none of
  those characters).
"""

from __future__ import annotations

import os
import reprlib
import stat
import unicodedata
from pathlib import Path
from typing import Any

import yaml

__all__ = [
    "MAX_YAML_BYTES",
    "MAX_YAML_DEPTH",
    "MAX_YAML_NODES",
    "QUOTE_CHARS",
    "FileRefused",
    "YamlLimitError",
    "open_regular",
    "read_regular",
    "load_yaml_text",
    "quote",
    "printable",
    "name_problem",
]

#: Largest YAML text read (configuration files, metadata.yaml, QoS metadata), bytes.
MAX_YAML_BYTES = 1 << 20
#: Deepest nesting of YAML collections (after alias expansion). The project's files need < 10.
MAX_YAML_DEPTH = 32
#: Most YAML nodes after alias expansion (scalars + collections). The shipped files have < 2000.
MAX_YAML_NODES = 200_000
#: Characters of a bad value quoted in an error message.
QUOTE_CHARS = 40


class FileRefused(OSError):
    """A path that is not a readable regular file, or a file larger than allowed."""


class YamlLimitError(yaml.YAMLError):
    """YAML text that exceeds a limit (size, depth, expansion) or holds a duplicate key."""


_REPR = reprlib.Repr()
_REPR.maxlevel = 2
_REPR.maxstring = QUOTE_CHARS
_REPR.maxother = QUOTE_CHARS
_REPR.maxlong = QUOTE_CHARS
_REPR.maxlist = _REPR.maxtuple = _REPR.maxdict = _REPR.maxset = 4


def quote(value: Any, limit: int = QUOTE_CHARS) -> str:
    """A short ``repr`` of ``value`` for an error message (at most about ``limit`` characters).

    Never walks more than a few elements of a container, so a value built from YAML aliases
    (exponentially large when expanded) costs nothing to quote.
    """
    try:
        text = _REPR.repr(value)
    except Exception:  # a value whose repr fails must not turn an error message into a crash
        text = f"<{type(value).__name__}>"
    if len(text) > limit + 3:
        text = text[:limit] + "..."
    return text


#: Unicode general categories that do not show as themselves: controls (C0, C1, DEL; the ESC of
#: ANSI colour codes), format characters (bidi embeddings, overrides and isolates U+202A-202E and
#: U+2066-2069, the marks U+200E/U+200F/U+061C, zero-width space/joiners U+200B-200D, word
#: joiner U+2060, BOM U+FEFF, soft hyphen), lone surrogates, private use, unassigned code
#: points, and line/paragraph separators (U+2028, U+2029).
_HIDDEN_CATEGORIES = frozenset({"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"})
_SHORT_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _hidden(ch: str) -> bool:
    return unicodedata.category(ch) in _HIDDEN_CATEGORIES


def _escape(ch: str) -> str:
    short = _SHORT_ESCAPES.get(ch)
    if short is not None:
        return short
    cp = ord(ch)
    return f"\\x{cp:02x}" if cp < 0x100 else f"\\u{cp:04x}" if cp < 0x10000 else f"\\U{cp:08x}"


def printable(text: Any) -> str:
    """``text`` with every hidden character (see :data:`_HIDDEN_CATEGORIES`) as a visible escape.

    A newline becomes the two characters ``\\n``, ESC ``\\x1b``, U+202E ``\\u202e``: the result
    prints on one line, cannot colour a terminal or reorder the text around it, and is valid
    UTF-8 (a lone surrogate from undecodable input is escaped too). Backslashes are kept as
    they are, so the function is idempotent (``printable(printable(s)) == printable(s)``).
    Plain text is returned unchanged (one scan, O(len)).
    """
    s = text if isinstance(text, str) else str(text)
    if s.isprintable() and s.isascii():
        return s
    return "".join(_escape(ch) if _hidden(ch) else ch for ch in s)


def _char_name(ch: str) -> str:
    cp = ord(ch)
    if 0xDC80 <= cp <= 0xDCFF:  # how Python's surrogateescape carries an undecodable byte
        return f"the byte 0x{cp - 0xDC00:02x}, not UTF-8"
    return f"U+{cp:04X} {unicodedata.name(ch, 'control or unassigned')}"


def name_problem(name: Any, max_chars: int = 200) -> str | None:
    """Why ``name`` cannot name a person (an operator), or None when it can.

    A name must be a string of at most ``max_chars`` characters (after stripping surrounding
    white space) that shows at least one letter or digit (Unicode categories L*, N*) and holds no
    hidden character (controls, bidi, zero-width, separators: :func:`printable` would escape
    them). The reason quotes the name escaped, so the message itself is safe to print.
    """
    if not isinstance(name, str):
        return f"must be text, got {type(name).__name__}"
    s = name.strip()
    if not s:
        return "is empty"
    if len(s) > max_chars:
        return f"is longer than {max_chars} characters"
    hidden = sorted({ch for ch in s if _hidden(ch)})
    if hidden:
        which = ", ".join(_char_name(ch) for ch in hidden[:3])
        more = ", ..." if len(hidden) > 3 else ""
        return (f'"{printable(s)[:QUOTE_CHARS]}" holds character(s) that do not show as '
                f"themselves ({which}{more})")
    if not any(unicodedata.category(ch)[0] in "LN" for ch in s):
        return f'"{s[:QUOTE_CHARS]}" shows no letter or digit'
    return None


def open_regular(path: str | os.PathLike[str]) -> int:
    """Open ``path`` read-only and return the descriptor; refuse FIFOs, devices, directories.

    The open does not block (O_NONBLOCK), so a FIFO without a writer cannot hang the caller;
    the type is checked on the opened descriptor, so a file swapped in between cannot slip by.
    Raises :class:`FileRefused` (or FileNotFoundError / PermissionError) with the path named.
    """
    p = os.fspath(path)
    fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a directory" if stat.S_ISDIR(st.st_mode) else
                    "a FIFO" if stat.S_ISFIFO(st.st_mode) else
                    "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode) else
                    "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise FileRefused(f"{p}: {kind}, not a regular file; refused")
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def read_regular(path: str | os.PathLike[str], max_bytes: int) -> bytes:
    """The bytes of the regular file ``path``; :class:`FileRefused` when it exceeds ``max_bytes``."""
    fd = open_regular(path)
    with os.fdopen(fd, "rb") as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise FileRefused(f"{os.fspath(path)}: larger than {max_bytes} bytes; refused")
    return data


class _LimitedLoader(yaml.SafeLoader):
    """SafeLoader that bounds the composer's nesting and refuses duplicate mapping keys."""

    max_depth = MAX_YAML_DEPTH

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:  # noqa: D102
        self._depth += 1
        try:
            if self._depth > self.max_depth:
                mark = self.peek_event().start_mark
                raise YamlLimitError(
                    f"nesting deeper than {self.max_depth} levels (line {mark.line + 1})")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:  # noqa: D102
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            if isinstance(key_node, yaml.ScalarNode):
                key = self.construct_object(key_node)
                try:
                    if key in seen:
                        raise YamlLimitError(
                            f"duplicate key {quote(key)} (line {key_node.start_mark.line + 1}, "
                            f"first at line {seen[key].start_mark.line + 1})")
                    seen[key] = key_node
                except TypeError:  # unhashable: the base constructor reports it
                    pass
        return super().construct_mapping(node, deep=deep)


def _check_expanded(root: Any, max_depth: int, max_nodes: int) -> None:
    """Refuse a node graph whose alias expansion is too large, too deep, or recursive.

    Iterative post-order walk over the composed graph, with sizes and depths memoised per node
    object (an alias is the same object), so the check costs O(distinct nodes).
    """
    size: dict[int, int] = {}
    depth: dict[int, int] = {}
    on_path: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if done:
            on_path.discard(key)
            kids = _children(node)
            n = 1 + sum(size[id(k)] for k in kids)
            d = 1 + max((depth[id(k)] for k in kids), default=0)
            if n > max_nodes:
                raise YamlLimitError(
                    f"more than {max_nodes} nodes once aliases are expanded (a 'billion laughs' "
                    "document?)")
            if d > max_depth:
                raise YamlLimitError(
                    f"nesting deeper than {max_depth} levels once aliases are expanded")
            size[key], depth[key] = n, d
            continue
        if key in size:
            continue
        if key in on_path:
            raise YamlLimitError("recursive alias (a node that contains itself)")
        on_path.add(key)
        stack.append((node, True))
        for kid in _children(node):
            if id(kid) in on_path:
                raise YamlLimitError("recursive alias (a node that contains itself)")
            if id(kid) not in size:
                stack.append((kid, False))


def _children(node: Any) -> list[Any]:
    if isinstance(node, yaml.SequenceNode):
        return list(node.value)
    if isinstance(node, yaml.MappingNode):
        return [n for pair in node.value for n in pair]
    return []


def load_yaml_text(text: str | bytes, *, max_bytes: int = MAX_YAML_BYTES,
                   max_depth: int = MAX_YAML_DEPTH, max_nodes: int = MAX_YAML_NODES) -> Any:
    """Parse one YAML document with the limits above (None for an empty document).

    Raises :class:`YamlLimitError` for a limit or a duplicate key and :class:`yaml.YAMLError`
    for bad syntax (both are ``yaml.YAMLError``); never RecursionError or MemoryError from a
    document within ``max_bytes``.
    """
    raw = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    if len(raw) > max_bytes:
        raise YamlLimitError(f"{len(raw)} bytes, more than the {max_bytes} allowed")
    if isinstance(text, bytes):
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise YamlLimitError(f"not UTF-8 text (byte {exc.start})") from None
    loader = _LimitedLoader(text)
    loader.max_depth = max_depth
    try:
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            _check_expanded(node, max_depth, max_nodes)
            return loader.construct_document(node)
        except RecursionError:  # pragma: no cover - the depth limit is far below the stack
            raise YamlLimitError(f"nesting deeper than {max_depth} levels") from None
    finally:
        loader.dispose()


def load_yaml_file(path: str | os.PathLike[str], max_bytes: int = MAX_YAML_BYTES) -> Any:
    """:func:`load_yaml_text` of a regular file (FileRefused / OSError / yaml.YAMLError)."""
    return load_yaml_text(read_regular(Path(path), max_bytes), max_bytes=max_bytes)
