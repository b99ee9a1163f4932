"""ROS 2 message type names, definitions and classes, as rosbag2 stores them in MCAP.

* :func:`normalize_type_name` — ``"sensor_msgs/Imu"`` → ``"sensor_msgs/msg/Imu"``.
* :func:`schema_text` — the ``ros2msg`` schema rosbag2 writes: the type's ``.msg`` text, then every
  (transitive) dependency after a line of 80 ``=`` and ``MSG: pkg/Type``.
* :func:`type_hash` — the ``RIHS01_...`` type description hash from ``share/<pkg>/msg/<Type>.json``.
* :func:`message_class` — the rclpy (rosidl-generated) Python class of a type.

Definitions are looked up in the ament prefixes (``AMENT_PREFIX_PATH``, then this interpreter's
prefix, where the PyPI ROS 2 wheels and vivride_msgs install their ``share/``); nothing here needs
rclpy itself.
"""

from __future__ import annotations

import functools
import importlib
import json
import os
import re
import sys
from pathlib import Path

from ..untrusted import quote

__all__ = [
    "UnknownTypeError",
    "normalize_type_name",
    "split_type_name",
    "message_class",
    "schema_text",
    "type_hash",
    "definition_path",
]

#: The separator rosbag2 writes between the definitions of a ros2msg schema.
SCHEMA_SEPARATOR = "=" * 80

_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 "
    "string wstring".split()
)
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class UnknownTypeError(LookupError):
    """A message type whose definition or Python class is not installed (message names it)."""


def split_type_name(name: str) -> tuple[str, str, str]:
    """``"pkg/msg/Type"`` → ``("pkg", "msg", "Type")``; legacy ``"pkg/Type"`` gets ``"msg"``.

    Raises :class:`ValueError` for anything that is not a ROS 2 interface name.
    """
    parts = name.strip().split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or not all(_NAME_RE.match(p) for p in parts):
        raise ValueError(f"not a ROS 2 message type name: {quote(name)} (expected pkg/msg/Type)")
    return parts[0], parts[1], parts[2]


def normalize_type_name(name: str) -> str:
    """The canonical ``pkg/msg/Type`` form of a type name (legacy names lack ``/msg/``).

    Names that do not parse are returned stripped but otherwise unchanged, so a foreign channel
    keeps its (odd) name in listings instead of failing.
    """
    try:
        return "/".join(split_type_name(name))
    except ValueError:
        return name.strip()


def _prefixes() -> list[Path]:
    paths = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if sys.prefix not in paths:
        paths.append(sys.prefix)
    return [Path(p) for p in paths]


@functools.lru_cache(maxsize=None)
def definition_path(type_name: str, suffix: str = ".msg") -> Path:
    """The installed definition file (``.msg``, ``.srv``, ``.json``...) of a type.

    Raises :class:`UnknownTypeError` naming the type and where it was looked for.
    """
    pkg, kind, name = split_type_name(type_name)
    if kind == "srv" and name.endswith(("_Event", "_Request", "_Response")) and suffix != ".json":
        name = name.rsplit("_", 1)[0]
        suffix = ".srv"
    tried = []
    for prefix in _prefixes():
        path = prefix / "share" / pkg / kind / f"{name}{suffix}"
        if path.is_file():
            return path
        tried.append(str(path.parent))
    raise UnknownTypeError(
        f"message type {pkg}/{kind}/{name}: no {name}{suffix} installed (looked in "
        f"{', '.join(tried) or 'no ament prefix'})"
    )


def _strip_comment(line: str) -> str:
    # '#' inside string constants/defaults is rare in .msg files; rosidl treats the first '#'
    # outside quotes as a comment start. Good enough for dependency discovery.
    quote = None
    for i, ch in enumerate(line):
        if ch in "\"'":
            quote = None if quote == ch else (ch if quote is None else quote)
        elif ch == "#" and quote is None:
            return line[:i]
    return line


def _dependencies(text: str, pkg: str) -> list[str]:
    """Non-primitive field types of a ``.msg`` text, as ``pkg/msg/Type``, in order of use."""
    deps: list[str] = []
    for raw in text.splitlines():
        line = _strip_comment(raw).strip()
        if not line or line == "---":
            continue
        field_type = line.split()[0]
        field_type = re.sub(r"\[.*\]$", "", field_type)  # arrays: T[], T[3], T[<=3]
        field_type = re.sub(r"<=\d+$", "", field_type)  # bounded strings: string<=10
        if field_type in _PRIMITIVES:
            continue
        if "/" not in field_type:
            field_type = f"{pkg}/{field_type}"
        dep = normalize_type_name(field_type)
        if dep not in deps:
            deps.append(dep)
    return deps


@functools.lru_cache(maxsize=None)
def schema_text(type_name: str) -> str:
    """The ros2msg schema text of ``type_name`` with every dependency appended, rosbag2 style."""
    type_name = normalize_type_name(type_name)
    pkg = split_type_name(type_name)[0]
    main = definition_path(type_name).read_text(encoding="utf-8")
    parts = [main]
    seen = {type_name}
    queue = _dependencies(main, pkg)
    while queue:
        dep = queue.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = definition_path(dep).read_text(encoding="utf-8")
        dpkg, _, dname = split_type_name(dep)
        parts.append(f"\n{SCHEMA_SEPARATOR}\nMSG: {dpkg}/{dname}\n{text}")
        queue.extend(d for d in _dependencies(text, dpkg) if d not in seen)
    return "".join(parts)


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type description hash rosidl generated, or ``""`` when unknown."""
    type_name = normalize_type_name(type_name)
    try:
        path = definition_path(type_name, ".json")
        info = json.loads(path.read_text(encoding="utf-8"))
    except (UnknownTypeError, ValueError, OSError):
        return ""
    for entry in info.get("type_hashes", []):
        if entry.get("type_name") == type_name:
            return str(entry.get("hash_string", ""))
    return ""


#: Interface kinds rosidl generates Python modules for.
_KINDS = ("msg", "srv", "action")


def interface_registered(pkg: str, kind: str, name: str) -> bool:
    """Whether the ament index lists ``pkg`` as a package providing ROS interfaces and among
    them ``kind/name`` (the ``rosidl_interfaces`` resource rosidl installs, which ``ros2
    interface`` and ``rosidl_runtime_py.get_interfaces`` read)."""
    if kind not in _KINDS:
        return False
    try:
        from ament_index_python.packages import PackageNotFoundError
        from ament_index_python.resources import get_resource
    except ImportError:  # pragma: no cover - ament_index_python comes with rclpy
        return False
    try:
        content, _ = get_resource("rosidl_interfaces", pkg)
    except (LookupError, PackageNotFoundError, ValueError, OSError):
        return False
    wanted = {f"{kind}/{name}.idl", f"{kind}/{name}.msg", f"{kind}/{name}.srv",
              f"{kind}/{name}.action"}
    return any(line.strip() in wanted for line in content.splitlines())


@functools.lru_cache(maxsize=None)
def message_class(type_name: str) -> type:
    """The rclpy Python class of a message type, e.g. ``vivride_msgs.msg.AccelerationBlock``.

    Service event/request/response types (``pkg/srv/Name_Event``) resolve to ``Name.Event``...
    Only types that the ament index lists as ROS interfaces (:func:`interface_registered`) are
    imported: a type name read from a file can never import an arbitrary module. Call
    :func:`vivride_ros.ros.env.ensure_ros_environment` first. Raises :class:`UnknownTypeError`
    when the package or type is not installed, or not a registered interface.
    """
    try:
        pkg, kind, name = split_type_name(normalize_type_name(type_name))
    except ValueError as exc:  # a name read from a file: refused like an unknown type
        raise UnknownTypeError(str(exc)) from None
    base = name
    if kind in ("srv", "action") and "_" in name and not interface_registered(pkg, kind, name):
        base = name.rsplit("_", 1)[0]
    if not interface_registered(pkg, kind, base):
        raise UnknownTypeError(
            f"message type {pkg}/{kind}/{name}: not a ROS interface registered in the ament "
            f"index (rosidl_interfaces resource of {pkg}); not loaded")
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError as exc:
        raise UnknownTypeError(
            f"message type {pkg}/{kind}/{name}: Python package {pkg} is not installed ({exc})"
        ) from None
    cls = getattr(module, name, None)
    if cls is None and kind in ("srv", "action") and "_" in name:
        base, member = name.rsplit("_", 1)
        cls = getattr(getattr(module, base, None), member, None)
    if not isinstance(cls, type):
        raise UnknownTypeError(f"message type {pkg}/{kind}/{name}: not found in {pkg}.{kind}")
    return cls
