"""Publish a recording (MCAP or sqlite3) over DDS with its original timing (``vivride play``).

Messages are published as the raw CDR bytes they were recorded as (``Publisher.publish(bytes)``),
each topic with the QoS its recorded publishers offered (rosbag2's rule: reliable / transient-local
only when every offer was; reliable and volatile when the recording does not say; see
:func:`play_qos` for the history depth). With ``clock_hz`` the player
publishes ``rosgraph_msgs/Clock`` on ``/clock`` with the recording's time at that rate of
recording time (at most 1 kHz of wall time; when playing as fast as possible, one tick before a
message whenever a period of recording time has passed), so nodes with ``use_sim_time`` follow.

Reliable publishers are flow-controlled: after half a history depth of messages the player waits
(up to :data:`ACK_TIMEOUT_S`) until the subscribers have acknowledged them, so playing as fast as
possible does not overwrite messages a subscriber has not received yet. The wait is that long
because a sample lost on the wire is repaired only at the writer's next heartbeat (Fast DDS: 3 s),
which matters for a depth-1 transient-local topic flooded beside busy ones.
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

from . import mcap_io as mi
from . import storage
from .input_log import CLOCK_STEP_TOPIC
from .qos import RELIABLE, TRANSIENT_LOCAL, StoredQos, adapt_offers, parse_profiles, to_rclpy
from .rosrun import Session


class PlayError(Exception):
    """The recording cannot be played (the message says why, naming the file)."""


@dataclass
class PlayOptions:
    """How to play: ``rate`` ∞ = as fast as possible; ``clock_hz`` 0 = no /clock."""

    rate: float = 1.0
    loop: bool = False
    clock_hz: float = 0.0
    topics: Collection[str] | None = None
    start_delay_s: float = 0.0
    wait_subscribers_s: float = 10.0


@dataclass
class PlayResult:
    """What was played: messages per topic, passes through the file, read report, flags."""

    counts: dict[str, int] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    passes: int = 0
    clock_messages: int = 0
    elapsed_s: float = 0.0
    interrupted: bool = False
    unmatched: list[str] = field(default_factory=list)
    report: mi.ReadReport = field(default_factory=mi.ReadReport)


@dataclass
class _Out:
    publisher: Any
    reliable: bool
    window: int
    pending: int = 0


#: Publisher history depth of volatile topics. It only buffers (it takes no part in QoS
#: matching): deep enough that playing as fast as possible waits for acknowledgements rarely.
PLAY_DEPTH = 10_000
#: Longest wait for subscribers' acknowledgements before publishing on, s.
ACK_TIMEOUT_S = 5.0


def play_qos(offers: list[StoredQos]) -> StoredQos:
    """The publisher QoS for a topic recorded with ``offers``.

    Reliability and durability as :func:`adapt_offers`; transient-local topics keep the recorded
    depth (a late subscriber gets what the original publisher would have kept, e.g. the last
    advisory), volatile ones get :data:`PLAY_DEPTH`.
    """
    stored = adapt_offers(offers, depth=PLAY_DEPTH)
    if stored.durability == TRANSIENT_LOCAL:
        recorded = max((p.depth for p in offers if p.history == 1 and p.depth > 0), default=1)
        stored = replace(stored, depth=recorded)
    return stored


def playable_channels(path: str | Path, topics: Collection[str] | None,
                      ) -> tuple[list[mi.ChannelInfo], dict[str, str]]:
    """The channels that can be published (CDR, type installed), and why the others cannot."""
    report = mi.ReadReport()
    channels = storage.list_channels(path, report)
    ok, skipped = [], {}
    for ch in channels:
        if topics is not None and ch.topic not in topics:
            continue
        if not ch.supported:
            skipped[ch.topic] = ch.why
            continue
        if ch.topic == CLOCK_STEP_TOPIC and ch.arrival_order:
            skipped[ch.topic] = "the node's steps on its own clock (an input log's record)"
            continue
        try:
            mi.message_class(ch.type_name)
        except mi.UnknownTypeError as exc:
            skipped[ch.topic] = str(exc)
            continue
        ok.append(ch)
    if topics is not None:
        for t in sorted(set(topics) - {c.topic for c in channels}):
            skipped[t] = "not in the recording"
    return ok, skipped


def play(path: str | Path, session: Session, options: PlayOptions,
         progress: Callable[[str], None] | None = None) -> PlayResult:
    """Publish the recording at ``path`` on ``session.node``; stops early on ``session.stop``.

    Raises :class:`PlayError` when no channel can be played, :class:`mi.BagReadError` when the
    file is not readable.
    """
    from rclpy.duration import Duration
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    say = progress or (lambda _text: None)
    channels, skipped = playable_channels(path, options.topics)
    result = PlayResult(skipped=dict(skipped))
    if not channels:
        details = "; ".join(f"{t}: {w}" for t, w in skipped.items()) or "it has no channels"
        raise PlayError(f"{path}: no channel that can be played ({details})")
    node = session.node
    outs: dict[str, _Out] = {}
    for ch in channels:
        stored = play_qos(parse_profiles(ch.qos))
        qos = to_rclpy(stored)
        pub = node.create_publisher(mi.message_class(ch.type_name), ch.topic, qos)
        outs[ch.topic] = _Out(pub, stored.reliability == RELIABLE, max(1, qos.depth // 2))
        result.counts[ch.topic] = 0
        result.types[ch.topic] = ch.type_name
    clock_pub = None
    if options.clock_hz > 0:
        clock_pub = node.create_publisher(
            Clock, "/clock", QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                                        durability=QoSDurabilityPolicy.VOLATILE))

    _wait_for_subscribers(session, outs, options.wait_subscribers_s, result)
    if options.start_delay_s > 0:
        session.stop.wait(options.start_delay_s)

    rate = options.rate if options.rate > 0 else math.inf
    clock_msg = Clock()
    # /clock: a tick whenever recording time has advanced a period (before the message due
    # then), and while waiting every period of recording time, at most every millisecond wall.
    period_ns = int(1e9 / options.clock_hz) if clock_pub is not None else 0
    tick_ns = max(1_000_000, int(period_ns / max(rate, 1.0))) if rate != math.inf else 0
    sleep_s = tick_ns / 1e9 if clock_pub is not None else 0.05
    ack_timeout = Duration(seconds=ACK_TIMEOUT_S)
    started = time.monotonic()

    def publish_clock(t_ns: int) -> None:
        clock_msg.clock.sec, clock_msg.clock.nanosec = divmod(t_ns, 1_000_000_000)
        clock_pub.publish(clock_msg)
        result.clock_messages += 1

    while not session.stop.is_set():
        result.passes += 1
        say(f"playing {path} (pass {result.passes})" if options.loop else f"playing {path}")
        first_ns = wall0 = None
        last_clock = last_tick = -(2**62)
        report = mi.ReadReport()
        for m in storage.read_messages(path, topics=outs.keys(), report=report):
            if session.stop.is_set():
                break
            if first_ns is None:
                first_ns, wall0 = m.log_time_ns, time.monotonic_ns()
            if rate != math.inf:
                target = wall0 + (m.log_time_ns - first_ns) / rate
                while not session.stop.is_set():
                    now = time.monotonic_ns()
                    if now >= target:
                        break
                    if clock_pub is not None and now - last_tick >= tick_ns:
                        last_clock = min(first_ns + int((now - wall0) * rate), m.log_time_ns)
                        publish_clock(last_clock)
                        last_tick = now
                    time.sleep(min(sleep_s, (target - now) / 1e9))
                if session.stop.is_set():
                    break
            if clock_pub is not None and m.log_time_ns - last_clock >= period_ns:
                publish_clock(m.log_time_ns)
                last_clock = m.log_time_ns
            out = outs[m.topic]
            out.publisher.publish(m.data)
            result.counts[m.topic] += 1
            if out.reliable:
                out.pending += 1
                if out.pending >= out.window:
                    out.publisher.wait_for_all_acked(ack_timeout)
                    out.pending = 0
        result.report.messages += report.messages
        result.report.truncated = result.report.truncated or report.truncated
        result.report.error = result.report.error or report.error
        result.report.skipped_channels.update(report.skipped_channels)
        if not options.loop or report.messages == 0:
            break
    # Let reliable delivery finish before the publishers go away.
    for out in outs.values():
        if out.reliable and not session.hurry.is_set():
            out.publisher.wait_for_all_acked(Duration(seconds=5.0))
    result.interrupted = session.stop.is_set()
    result.elapsed_s = time.monotonic() - started
    return result


def _wait_for_subscribers(session: Session, outs: dict[str, _Out], timeout_s: float,
                          result: PlayResult) -> None:
    """Wait up to ``timeout_s`` until every topic has a matched subscription."""
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    while not session.stop.is_set() and time.monotonic() < deadline:
        missing = [t for t, o in outs.items() if o.publisher.get_subscription_count() == 0]
        if not missing:
            # Matching is seen before the reliable handshake completes; give it a moment.
            session.stop.wait(0.2)
            return
        session.executor.spin_once(timeout_sec=0.05)
    result.unmatched = [t for t, o in outs.items() if o.publisher.get_subscription_count() == 0]
