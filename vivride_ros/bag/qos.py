"""QoS profiles as rosbag2 stores them: the ``offered_qos_profiles`` channel metadata (YAML).

The stored form is a YAML list of the publishers' offered profiles with rmw's integer enums
(history 1 keep-last / 2 keep-all / 3 unknown; reliability 1 reliable / 2 best effort; durability
1 transient-local / 2 volatile; liveliness 1 automatic) and durations as ``{sec, nsec}``
(``9223372036 s 854775807 ns`` = infinite). :class:`StoredQos` is the rclpy-free model;
:func:`to_rclpy`, :func:`from_rclpy` and :func:`adapt_offers` convert for play and record.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import yaml

from ..untrusted import load_yaml_text

__all__ = [
    "StoredQos",
    "DEFAULT_PLAY_DEPTH",
    "dump_profiles",
    "parse_profiles",
    "from_rclpy",
    "to_rclpy",
    "adapt_offers",
]

INFINITE_NS = 2**63 - 1
DEFAULT_PLAY_DEPTH = 100
#: Largest offered_qos_profiles text parsed, bytes (a real one is ~400 bytes per publisher).
MAX_QOS_TEXT_BYTES = 64 * 1024
#: Most profiles taken from one text, and the deepest history depth believed.
MAX_QOS_PROFILES = 64
MAX_QOS_DEPTH = 100_000

RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2


@dataclass(frozen=True)
class StoredQos:
    """One offered QoS profile (rmw integer enums; durations in ns, ``INFINITE_NS`` = none)."""

    history: int = 3
    depth: int = 0
    reliability: int = RELIABLE
    durability: int = VOLATILE
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: int = 1
    liveliness_lease_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False


def _duration_yaml(ns: int, indent: str) -> str:
    ns = INFINITE_NS if ns <= 0 or ns >= INFINITE_NS else ns
    return f"{indent}  sec: {ns // 1_000_000_000}\n{indent}  nsec: {ns % 1_000_000_000}"


def dump_profiles(profiles: Sequence[StoredQos]) -> str:
    """The ``offered_qos_profiles`` text of ``profiles``, formatted as rosbag2 writes it."""
    out = []
    for p in profiles:
        out.append(
            f"- history: {p.history}\n  depth: {p.depth}\n  reliability: {p.reliability}\n"
            f"  durability: {p.durability}\n  deadline:\n{_duration_yaml(p.deadline_ns, '  ')}\n"
            f"  lifespan:\n{_duration_yaml(p.lifespan_ns, '  ')}\n"
            f"  liveliness: {p.liveliness}\n"
            f"  liveliness_lease_duration:\n{_duration_yaml(p.liveliness_lease_ns, '  ')}\n"
            f"  avoid_ros_namespace_conventions: {'true' if p.avoid_ros_namespace_conventions else 'false'}"
        )
    return "\n".join(out) if out else "[]"


def _ns(value: Any) -> int:
    if isinstance(value, dict):
        ns = int(value.get("sec", 0)) * 1_000_000_000 + int(value.get("nsec", 0))
        return INFINITE_NS if ns >= INFINITE_NS or ns <= 0 else ns
    return INFINITE_NS


#: Policy names as rosbag2 from Jazzy on (metadata version 9) writes them, -> rmw's integers.
_POLICY_NAMES = {
    "history": {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3},
    "reliability": {"system_default": 0, "reliable": 1, "best_effort": 2, "unknown": 3,
                    "best_available": 4},
    "durability": {"system_default": 0, "transient_local": 1, "volatile": 2, "unknown": 3,
                   "best_available": 4},
    "liveliness": {"system_default": 0, "automatic": 1, "manual_by_node": 2,
                   "manual_by_topic": 3, "unknown": 4, "best_available": 5},
}


def _policy(item: dict, name: str, default: int) -> int:
    """An integer policy, or its name as rosbag2 (Jazzy) writes it; ValueError when neither."""
    value = item.get(name, default)
    if isinstance(value, str):
        try:
            return _POLICY_NAMES[name][value.strip().lower()]
        except KeyError:
            raise ValueError(f"{name}: unknown policy {value!r}") from None
    return int(value)


def parse_profiles(text: str | None) -> list[StoredQos]:
    """The profiles in an ``offered_qos_profiles`` text; ``[]`` when it is empty or unreadable.

    Policies may be rmw's integers (rosbag2 up to Iron) or their names (``reliability:
    best_effort``, rosbag2 from Jazzy on). Unreadable metadata is not an error: readers treat it
    as optional, like rosbag2 does.
    """
    if not text or not text.strip():
        return []
    try:
        data = load_yaml_text(text, max_bytes=MAX_QOS_TEXT_BYTES)
    except yaml.YAMLError:
        return []
    if not isinstance(data, list):
        return []
    profiles = []
    for item in data[:MAX_QOS_PROFILES]:
        if not isinstance(item, dict):
            continue
        try:
            profiles.append(StoredQos(
                history=_policy(item, "history", 3),
                depth=min(max(int(item.get("depth", 0)), 0), MAX_QOS_DEPTH),
                reliability=_policy(item, "reliability", RELIABLE),
                durability=_policy(item, "durability", VOLATILE),
                deadline_ns=_ns(item.get("deadline")),
                lifespan_ns=_ns(item.get("lifespan")),
                liveliness=_policy(item, "liveliness", 1),
                liveliness_lease_ns=_ns(item.get("liveliness_lease_duration")),
                avoid_ros_namespace_conventions=bool(item.get("avoid_ros_namespace_conventions", False)),
            ))
        except (TypeError, ValueError, OverflowError):
            continue
    return profiles


def from_rclpy(profile: Any) -> StoredQos:
    """A :class:`StoredQos` from an ``rclpy.qos.QoSProfile`` (e.g. a publisher's offered QoS)."""
    return StoredQos(
        history=int(profile.history),
        depth=int(profile.depth),
        reliability=int(profile.reliability),
        durability=int(profile.durability),
        deadline_ns=int(profile.deadline.nanoseconds),
        lifespan_ns=int(profile.lifespan.nanoseconds),
        liveliness=int(profile.liveliness),
        liveliness_lease_ns=int(profile.liveliness_lease_duration.nanoseconds),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def adapt_offers(profiles: Sequence[StoredQos], depth: int = DEFAULT_PLAY_DEPTH) -> StoredQos:
    """One profile that matches every offer, rosbag2's rule.

    Reliable only if every offer is reliable, transient-local only if every offer is; keep-last
    ``depth`` (at least the largest recorded depth); no deadline, lifespan or manual liveliness.
    No offers → reliable, volatile, keep-last ``depth``.
    """
    if not profiles:
        return StoredQos(history=1, depth=depth, reliability=RELIABLE, durability=VOLATILE)
    reliable = all(p.reliability == RELIABLE for p in profiles)
    transient = all(p.durability == TRANSIENT_LOCAL for p in profiles)
    return StoredQos(
        history=1,
        depth=max([depth] + [p.depth for p in profiles if p.history == 1]),
        reliability=RELIABLE if reliable else BEST_EFFORT,
        durability=TRANSIENT_LOCAL if transient else VOLATILE,
    )


def to_rclpy(stored: StoredQos) -> Any:
    """An ``rclpy.qos.QoSProfile`` for ``stored`` (history keep-last unless keep-all was stored).

    Deadline, lifespan and liveliness are left at their defaults: a replayed stream's timing is
    not the original's, and matching only needs reliability and durability.
    """
    from rclpy.qos import (
        QoSDurabilityPolicy,
        QoSHistoryPolicy,
        QoSProfile,
        QoSReliabilityPolicy,
    )

    keep_all = stored.history == 2
    return QoSProfile(
        history=QoSHistoryPolicy.KEEP_ALL if keep_all else QoSHistoryPolicy.KEEP_LAST,
        depth=max(1, stored.depth or DEFAULT_PLAY_DEPTH),
        reliability=(QoSReliabilityPolicy.BEST_EFFORT if stored.reliability == BEST_EFFORT
                     else QoSReliabilityPolicy.RELIABLE),
        durability=(QoSDurabilityPolicy.TRANSIENT_LOCAL if stored.durability == TRANSIENT_LOCAL
                    else QoSDurabilityPolicy.VOLATILE),
    )
