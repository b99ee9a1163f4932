"""Record topics from the ROS graph into a rosbag2 recording, MCAP or sqlite3 (``vivride record``).

Topics are found in the graph (their types from ``get_topic_names_and_types``) and subscribed raw,
so the CDR bytes are written untouched, with the publishers' offered QoS as channel metadata.
Discovery goes on while recording: topics that appear later are picked up. The subscription QoS
follows rosbag2: reliable only if every publisher offers reliable, transient-local only if every
one does, and a deep history so a burst is not overwritten before it is written.

Stopping (a signal or the duration) drains what DDS has already delivered, then finishes the
file; nothing received is lost. The open chunk is also finished after 1 s, then at doubling
intervals up to ``flush_interval_s`` (5 s by default, at most 300 s), so a recorder that is
killed outright (SIGKILL, power loss) leaves a file from which the reader recovers all but the
last interval (and at least half of what it received, after the first second).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import mcap_io as mi
from . import storage
from .qos import adapt_offers, dump_profiles, from_rclpy, to_rclpy
from .rosrun import Session, drain

#: Subscription history depth: generous, so bursts wait in DDS instead of being dropped.
RECORD_DEPTH = 10_000
#: Messages taken per callback beyond the one delivered (bounded, so discovery and the stop
#: request are still looked at during a flood).
DRAIN_BATCH = 1000
#: Longest interval between chunk flushes, s: what a recorder killed with SIGKILL can lose.
MAX_FLUSH_INTERVAL_S = 300.0
#: The first flush after the recording starts, s (the interval then doubles).
FIRST_FLUSH_S = 1.0


@dataclass
class RecordOptions:
    """What to record: named ``topics`` (None with ``all_topics``), for ``duration_s`` (0 = until
    stopped); hidden topics (a name part starting with ``_``) only when named."""

    topics: Collection[str] | None = None
    all_topics: bool = False
    duration_s: float = 0.0
    discovery_period_s: float = 0.5
    compression: str = "zstd"
    #: "mcap" (a file) or "sqlite3" (a rosbag2 directory with a .db3).
    storage: str = "mcap"
    #: Finish a chunk at least this often (s, 0 < interval <= MAX_FLUSH_INTERVAL_S): a killed
    #: recorder loses at most this much.
    flush_interval_s: float = 5.0

    def __post_init__(self) -> None:
        if not 0 < self.flush_interval_s <= MAX_FLUSH_INTERVAL_S:
            raise ValueError(f"flush_interval_s: must be in (0, {MAX_FLUSH_INTERVAL_S:g}] s, got "
                             f"{self.flush_interval_s!r}")


@dataclass
class RecordResult:
    """Messages per topic, topic types, topics not recorded and why, wall time spent."""

    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    elapsed_s: float = 0.0
    stopped_by: str = ""


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/"))


class Recorder:
    """Subscribes to the wanted topics of ``session.node`` and writes into ``writer``."""

    def __init__(self, session: Session, writer: Any, options: RecordOptions,
                 say: Callable[[str], None]) -> None:
        self.session = session
        self.writer = writer
        self.options = options
        self.say = say
        self.result = RecordResult()
        self._subs: dict[str, Any] = {}
        self._named = None if options.topics is None else {
            session.node.resolve_topic_name(t) for t in options.topics}

    def _wanted(self, topic: str) -> bool:
        if self._named is not None:
            return topic in self._named
        return self.options.all_topics and not _hidden(topic)

    def discover(self) -> None:
        """Subscribe to wanted topics that have appeared (with a publisher) since last time."""
        node = self.session.node
        for topic, types in node.get_topic_names_and_types():
            if topic in self._subs or topic in self.result.skipped or not self._wanted(topic):
                continue
            type_name = mi.normalize_type_name(types[0])
            if len(types) > 1:
                self.say(f"{topic}: several types {types}; recording {type_name}")
            offers = [from_rclpy(i.qos_profile) for i in node.get_publishers_info_by_topic(topic)
                      if mi.normalize_type_name(i.topic_type) == type_name]
            if not offers:
                continue  # only subscribers so far: wait for a publisher (its QoS matters)
            try:
                cls = mi.message_class(type_name)
                self.writer.add_topic(topic, type_name, qos=dump_profiles(offers))
            except (mi.UnknownTypeError, ValueError) as exc:
                self.result.skipped[topic] = str(exc)
                self.say(f"not recording {topic}: {exc}")
                continue
            qos = to_rclpy(adapt_offers(offers, depth=RECORD_DEPTH))
            self.result.counts[topic] = 0
            self.result.types[topic] = type_name
            self._subs[topic] = node.create_subscription(
                cls, topic, self._callback(topic), qos, raw=True)
            self.say(f"recording {topic} ({type_name})")

    def _callback(self, topic: str) -> Callable[[bytes, dict[str, Any]], None]:
        """The subscription callback: writes the message, then drains the subscription.

        rclpy's executor costs a few hundred microseconds per callback; taking the messages
        already queued straight from the subscription handle keeps the recorder up with a
        player running as fast as possible. (If the handle's ``take_message`` is not there,
        the executor delivers them one by one, only slower.)
        """
        write = self.writer.write
        counts = self.result.counts
        subs = self._subs

        def store(data: bytes, info: dict[str, Any]) -> None:
            received = info.get("received_timestamp") or time.time_ns()
            sent = info.get("source_timestamp") or received
            write(topic, data, received, sent)
            counts[topic] += 1

        def on_message(data: bytes, info: dict[str, Any]) -> None:
            store(data, info)
            drain(subs.get(topic), store, True, DRAIN_BATCH)

        return on_message

    def run(self) -> RecordResult:
        """Record until stopped or the duration has passed; drain; return the counts."""
        session, opts = self.session, self.options
        started = time.monotonic()
        end = started + opts.duration_s if opts.duration_s > 0 else float("inf")
        next_discovery = 0.0
        # The first chunk is finished after FIRST_FLUSH_S, and the interval doubles up to
        # flush_interval_s: a recorder killed outright at any time after the first second has
        # at least half of what it received on disk, whatever the flag.
        interval = min(FIRST_FLUSH_S, opts.flush_interval_s)
        next_flush = started + interval
        flushed_at = 0
        while not session.stop.is_set():
            now = time.monotonic()
            if now >= end:
                self.result.stopped_by = "duration"
                break
            if now >= next_discovery:
                self.discover()
                next_discovery = now + opts.discovery_period_s
            if now >= next_flush:
                total = sum(self.result.counts.values())
                if total != flushed_at:
                    self.writer.flush()
                    flushed_at = total
                    interval = min(2 * interval, opts.flush_interval_s)
                next_flush = now + interval
            session.executor.spin_once(timeout_sec=min(0.1, max(0.0, end - now)))
        else:
            self.result.stopped_by = session.signal_name or "stop"
        self.drain()
        self.result.elapsed_s = time.monotonic() - started
        return self.result

    def drain(self, quiet_s: float = 0.3, limit_s: float = 5.0) -> None:
        """Take what DDS has already delivered: spin until nothing arrives for ``quiet_s``."""
        session = self.session
        deadline = time.monotonic() + limit_s
        last_total, quiet_since = -1, time.monotonic()
        while not session.hurry.is_set() and time.monotonic() < deadline:
            session.executor.spin_once(timeout_sec=0.02)
            total = sum(self.result.counts.values())
            if total != last_total:
                last_total, quiet_since = total, time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                break
        for sub in self._subs.values():
            self.session.node.destroy_subscription(sub)
        self._subs.clear()


def record(path: str | Path, session: Session, options: RecordOptions,
           say: Callable[[str], None]) -> RecordResult:
    """Record into ``path`` (created; closed and finished however the recording ends)."""
    extra = {"compression": options.compression} if options.storage == "mcap" else {}
    with storage.open_writer(path, options.storage, **extra) as writer:
        return Recorder(session, writer, options, say).run()
