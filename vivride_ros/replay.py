"""Offline replay: run the node's pipeline over a recording as fast as the CPU allows.

The same :class:`~vivride_ros.pipeline.Pipeline` as the live node, ticked every
``safety_period_s`` of data time through the same :class:`StepSchedule`, so live and offline
runs agree by construction. The recording may be MCAP or rosbag2 sqlite3
(:mod:`vivride_ros.bag.storage`). It reads the topics the node would subscribe to (the sensors'
``topic`` keys and the default input topics, through the same
:class:`~vivride_ros.ingest.InputMap`) and attributes messages to sensors the same way. No DDS;
ROS message classes are used only to write the optional output MCAP.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bag.mcap_io import SideMessages
from .bag.storage import (BagMessage, ChannelInfo, MessageBatch, ReadReport, list_channels,
                          read_batches, read_messages)
from .bag.input_log import CLOCK_STEP_TOPIC, clock_step_time_s
from .ingest import ACCELERATION_BLOCK, INPUT_TYPES, InputMap, resolve_topic
from .mapping import MappingSummary, mapping_counts, summarize
from .decode import DecodedVectors, block_keys, decode_vectors, join_decoded
from .pipeline import PipelineOutput, StepSchedule
from .runtime import Runtime, build_pipeline
from .settings import Settings
from .untrusted import quote



class NoAccelerometerData(Exception):
    """The recording holds no channel the node can use; the message lists what it holds."""


class NoSensorData(NoAccelerometerData):
    """No configured sensor got data: the message names the topics and frame_ids seen, the ids
    configured and the keys that map them."""


@dataclass(frozen=True)
class AdvisoryChange:
    """One advisory change of the timeline (the ``--json`` line)."""

    t: float
    level: str
    min_speed_kmh: float | None
    max_speed_kmh: float | None
    frequency_hz: float | None
    amplitude_m: float | None
    reason: str

    def to_json(self) -> dict[str, Any]:
        return {"t": round(self.t, 3), "level": self.level, "min_speed_kmh": self.min_speed_kmh,
                "max_speed_kmh": self.max_speed_kmh, "frequency_hz": self.frequency_hz,
                "amplitude_m": self.amplitude_m, "reason": self.reason}


@dataclass
class ReplayResult:
    """What a replay produced."""

    outputs: list[PipelineOutput] = field(default_factory=list)
    changes: list[AdvisoryChange] = field(default_factory=list)
    input_topics: list[str] = field(default_factory=list)
    messages: int = 0
    decode_errors: int = 0
    report: ReadReport = field(default_factory=ReadReport)
    start_s: float = math.nan
    end_s: float = math.nan
    #: input refused, by reason (see :func:`rejection_summary`)
    rejected: dict[str, int] = field(default_factory=dict)
    #: the step schedule: its ``gaps`` are the empty stretches skipped
    schedule: StepSchedule | None = None
    #: what the topic / frame_id mapping did: samples per sensor, unmatched input, sensors
    #: without data (:mod:`vivride_ros.mapping`)
    mapping: MappingSummary | None = None
    #: the startup checks' warnings (:attr:`~vivride_ros.runtime.Runtime.warnings`)
    warnings: tuple[str, ...] = ()
    #: the anemometer topics read (issue 25)
    wind_topics: list[str] = field(default_factory=list)

    @property
    def samples_used(self) -> int:
        """Samples that reached a sensor's window (0: nothing in the recording was usable)."""
        return sum(int(h.values.get("samples", 0)) for h in self.outputs[-1].sensor_health
                   ) if self.outputs else 0


def finite_or_none(x: float) -> float | None:
    """``x`` as a float, or None when it is NaN/inf (JSON has no NaN)."""
    return None if not math.isfinite(x) else float(x)


def advisory_amplitude_or_none(frequency_hz: float, amplitude_m: float) -> float | None:
    """An advisory's ``amplitude_m`` for JSON (``replay --json``, ``watch --json``): the
    conservative amplitude its decision used, m, or None when the decision had no motion to
    act on (no frequency: ``no VIV``, where the message carries 0.0)."""
    return finite_or_none(amplitude_m) if math.isfinite(frequency_hz) else None


def input_channels(channels: list[ChannelInfo], inputs: InputMap) -> tuple[list[ChannelInfo], dict[str, str]]:
    """The channels the node reads (an input topic of ``inputs`` with an input type) and the
    input topics skipped with the reason (a type other than the one configured)."""
    used, skipped = [], {}
    for c in channels:
        entry = inputs.topics.get(c.topic)
        if entry is None or not c.supported or c.type_name not in INPUT_TYPES:
            continue
        if entry.type_name is not None and entry.type_name != c.type_name:
            skipped[c.topic] = (f"recorded as {c.type_name}, but the sensors read it as "
                                f"{entry.type_name}")
            continue
        inputs.set_type(c.topic, c.type_name)
        used.append(c)
    return used, skipped


def wind_channels(channels: list[ChannelInfo], wind: Any) -> tuple[list[ChannelInfo], dict[str, str]]:
    """The anemometer channels the node reads (an anemometer's topic with a wind type; the wind
    branch ``wind`` of the pipeline, None: none) and those skipped with the reason."""
    from .wind.config import WIND_TYPES

    used: list[ChannelInfo] = []
    skipped: dict[str, str] = {}
    if wind is None:
        return used, skipped
    for c in channels:
        a = wind.input.by_topic.get(c.topic)
        if a is None or not c.supported:
            continue
        if c.type_name not in WIND_TYPES or (a.type_name is not None and a.type_name != c.type_name):
            skipped[c.topic] = (f"recorded as {c.type_name}, but anemometer {a.config.id!r} reads "
                                f"{a.type_name or ' or '.join(WIND_TYPES)}")
            continue
        wind.input.set_type(c.topic, c.type_name)
        used.append(c)
    return used, skipped


def change_of(out: PipelineOutput) -> AdvisoryChange:
    """The timeline entry of a step whose advisory changed."""
    adv = out.advisory
    assert adv is not None
    return AdvisoryChange(out.time_s, adv.level.name, finite_or_none(adv.min_speed_kmh),
                          finite_or_none(adv.max_speed_kmh), finite_or_none(adv.frequency_hz),
                          advisory_amplitude_or_none(adv.frequency_hz, adv.amplitude_m),
                          adv.reason)


def replay_runtime(settings: Settings, topics: Collection[str] | None = None,
                   namespace: str = "/") -> Runtime:
    """The pipeline :func:`replay` runs (its ``topics`` and ``namespace`` as there), built
    before the replay for a caller that needs it first, e.g. for the bridge name of its
    outputs. Raises :class:`~vivride_ros.config.ConfigError` as :func:`build_pipeline`."""
    return build_pipeline(settings, resolve=lambda name: resolve_topic(name, namespace),
                          default_topics=None if not topics else dict.fromkeys(topics))


def replay(bag: str | Path, settings: Settings, topics: Collection[str] | None = None,
           on_step: Callable[[PipelineOutput], None] | None = None,
           on_message: Callable[[BagMessage], None] | None = None,
           runtime: Runtime | None = None, namespace: str = "/",
           channels: list[ChannelInfo] | None = None,
           messages: Callable[[list[str], ReadReport], Iterable[BagMessage | MessageBatch]] | None = None,
           first_step_s: Callable[[float], float] | None = None) -> ReplayResult:
    """Replay ``bag`` through the pipeline built from ``settings``.

    Reads the topics the node would subscribe to in ``namespace``; ``topics`` replaces the
    default input topics (``block_topic``/``imu_topic``) of the sensors without ``topic``, as a
    remapping would. Raises :class:`NoAccelerometerData` (naming the channels found) when no
    input topic is in the recording, :class:`NoSensorData` when messages were read but none
    belonged to a configured sensor, and :class:`~vivride_ros.bag.mcap_io.BagReadError` when the
    file is not readable at all. A truncated file is processed up to the fault
    (``result.report`` says where).

    For several files read as one stream (``vivride catalog``): ``channels`` replaces the
    listing of ``bag`` (which then only names the stream in messages), ``messages(topics,
    report)`` yields the stream's messages of those topics in log-time order (single messages or
    :class:`MessageBatch` runs of them), and
    ``first_step_s(t)`` gives the first step time of the schedule from the first data time
    ``t`` (a time of the sequential replay's grid; None: ``t + safety_period_s``).
    """
    if channels is None:
        channels = list_channels(bag, report=ReadReport())  # the read below reports any fault
    rt = runtime or replay_runtime(settings, topics, namespace)
    pipe = rt.pipeline
    inputs, wrong_type = input_channels(channels, pipe.inputs)
    accel = [c for c in channels if c.supported and c.type_name in INPUT_TYPES]
    if not inputs:
        raise _no_input(bag, channels, accel, wrong_type, pipe.inputs)
    winds, wrong_wind = wind_channels(channels, pipe.wind)
    res = ReplayResult(input_topics=[c.topic for c in inputs], warnings=rt.warnings,
                       wind_topics=[c.topic for c in winds])
    res.report.skipped_channels.update({c.topic: c.why for c in channels if not c.supported})
    res.report.skipped_channels.update(wrong_type)
    res.report.skipped_channels.update(wrong_wind)
    # the node's input log is read as it was written: its log times go back where the node's
    # clock did, and the pipeline restarts there as the node did
    file_order = bool(inputs) and all(c.arrival_order for c in inputs)
    run = _Run(pipe, res, on_step, first_step_s, file_order,
               # anemometer topic -> type: their messages go to the wind branch as they come
               # (as live), never to the step schedule
               {c.topic: c.type_name for c in winds})
    wanted = [c.topic for c in inputs] + [c.topic for c in winds]
    # ... and the node's steps on its own clock (no data for two update periods) are records
    # of their own there: taken at the same point of the stream, as the node took them
    if file_order and any(c.topic == CLOCK_STEP_TOPIC and c.arrival_order for c in channels):
        wanted.append(CLOCK_STEP_TOPIC)
    if messages is not None:
        stream = messages(wanted, res.report)
    elif on_message is not None:  # (the callback takes messages one by one)
        stream = _messages(bag, wanted, res.report, file_order)
    else:  # chunks of uniform messages as arrays (the same messages in the same order)
        if run.wind_types and not file_order:
            # the anemometers' messages set aside by the reader (no object per message), taken
            # into the wind branch before each step: where the stream is read here in log-time
            # order
            run.side = SideMessages(run.wind_types)
            pipe.wind.source = run.take_side  # type: ignore[union-attr]
        stream = read_batches(bag, topics=wanted, report=res.report, file_order=file_order,
                              side=run.side)
    for msg in stream:
        if msg.topic == CLOCK_STEP_TOPIC:
            run.clock_steps(msg)
        elif type(msg) is MessageBatch:
            run.take_batch(msg)
        else:
            if on_message is not None:
                res.messages, res.end_s = run.count + 1, msg.log_time_ns * 1e-9
                on_message(msg)
            run.take_message(msg)
    run.finish()
    if pipe.inputs.unmatched_messages and not pipe.inputs.matched_messages:
        others = [f"{c.topic} ({c.type_name})" for c in accel if c not in inputs]
        raise NoSensorData(f"{bag}: no configured sensor got data: "
                           + pipe.inputs.unmatched_text(others))
    res.decode_errors = pipe.counters["decode_errors"]
    res.rejected = rejection_summary(pipe, res.outputs[-1] if res.outputs else None)
    full = next((o for o in reversed(res.outputs) if o.full_update), None)
    res.mapping = summarize(mapping_counts(pipe.inputs, full.sensor_health if full else ()),
                            pipe.inputs, set(res.input_topics),
                            [f"{ch.topic} ({ch.type_name})" for ch in accel if ch not in inputs])
    return res


def _no_input(bag: str | Path, channels: list[ChannelInfo], accel: list[ChannelInfo],
              wrong_type: dict[str, str], inputs: InputMap) -> NoAccelerometerData:
    """The error of a recording with none of the sensors' input topics: what it holds."""
    found = ", ".join(f"{quote(c.topic, 60)[1:-1]} ({quote(c.type_name, 60)[1:-1]})"
                      for c in channels[:20]) or "no channels"
    if len(channels) > 20:
        found += f", and {len(channels) - 20} more"
    if not accel:
        return NoAccelerometerData(
            f"{bag}: no accelerometer channel ({', '.join(INPUT_TYPES)}) in this recording; "
            f"it holds: {found}")
    why = "; ".join(f"{t}: {w}" for t, w in wrong_type.items())
    return NoAccelerometerData(
        f"{bag}: none of the sensors' input topics is in this recording"
        f"{' (' + why + ')' if why else ''}; it holds: {found}; "
        + inputs.unmatched_text([f"{c.topic} ({c.type_name})" for c in accel]))


@dataclass
class _PendingVectors:
    """One topic's Imu/AccelStamped messages of MessageBatches not yet added: decoded once
    (their data times, and clock estimates, were computed from them as they came), added
    together at the next step, each still judged on its own (one bad message is one counted
    message, as live)."""

    type_name: str
    parts: list[DecodedVectors] = field(default_factory=list)
    received: list[np.ndarray] = field(default_factory=list)

    def add(self, part: DecodedVectors, received_s: np.ndarray) -> None:
        self.parts.append(part)
        self.received.append(received_s)

    def take(self) -> tuple[DecodedVectors, np.ndarray] | None:
        """The messages held, joined, with their log times (None: none); empty afterwards."""
        if not self.parts:
            return None
        dec = join_decoded(self.parts)
        log_s = np.concatenate([np.asarray(r, dtype=float).reshape(-1) for r in self.received])
        self.parts, self.received = [], []
        return dec, log_s


class _Run:
    """One replay's state between the messages of the stream: the pipeline, its step
    schedule, the vector messages held until the next step and the result being built. Each
    kind of input has its method, taken as the node's subscription callbacks take it."""

    def __init__(self, pipe: Any, res: ReplayResult,
                 on_step: Callable[[PipelineOutput], None] | None,
                 first_step_s: Callable[[float], float] | None, file_order: bool,
                 wind_types: dict[str, str]) -> None:
        self.pipe = pipe
        self.res = res
        self.on_step = on_step
        self.first_step_s = first_step_s
        self.file_order = file_order
        self.wind_types = wind_types
        self.schedule = res.schedule = pipe.new_schedule()
        self.pending: dict[str, _PendingVectors] = {}
        self.side: SideMessages | None = None
        self.count = 0  # messages read
        self.last_s = math.nan  # the newest log time read, s

    # -- the schedule ---------------------------------------------------------------------------
    def feed_vectors(self) -> None:
        """The vector messages held, into the pipeline (their stamps fed the clock estimate
        when their data times were computed)."""
        for topic, held in self.pending.items():
            taken = held.take()
            if taken is not None:
                self.pipe.add_serialized_vector_batch(taken[0], topic, held.type_name, taken[1],
                                                      feed_clock=False)

    def advance(self, data_t: float) -> None:
        """The schedule at a message whose data time is ``data_t``."""
        schedule = self.schedule
        if (self.first_step_s is not None and schedule.next_s is None
                and math.isfinite(data_t)):
            schedule.next_s = self.first_step_s(data_t)  # a slice: on the archive's step grid
        # (the schedule has nothing due before its next step time: skip the call then)
        if not (schedule.next_s is not None and data_t < schedule.next_s):
            for t_step in schedule.advance(data_t):
                self.step(t_step)

    def step(self, t: float, full: bool = False) -> None:
        """A step of the schedule at ``t`` (``full``: a full update, else a tick)."""
        self.feed_vectors()
        # (the wind branch takes the set-aside messages at its update: side_source; here only
        # when they pile up, which bounds them; the exact count only past its cheap bound)
        side = self.side
        if side is not None and side.held_at_most > SIDE_MAX_HELD and side.held > SIDE_MAX_HELD:
            self.take_side()
        out = self.pipe.step(t) if full else self.pipe.tick(t)
        if out is None:  # a safety step with nothing near a limit
            return
        self.res.outputs.append(out)
        if out.advisory_changed:
            self.res.changes.append(change_of(out))
        if self.on_step is not None:
            self.on_step(out)

    # -- the inputs -----------------------------------------------------------------------------
    def take_side(self) -> None:
        """The anemometer messages the reader set aside (``side``) before the message being
        taken, into the wind branch: their runs at once, in arrival order, as the node takes
        what its subscriptions queued (each still judged on its own)."""
        for topic, runs in self.side.take().items():  # type: ignore[union-attr]
            for log_ns, datas in runs:
                self.pipe.add_serialized_wind_batch(datas, topic, self.wind_types[topic],
                                                    log_ns * 1e-9)

    def clock_steps(self, msg: BagMessage | MessageBatch) -> None:
        """The node's steps on its clock (``_on_timer``) recorded in its input log."""
        if type(msg) is MessageBatch:
            for row in msg.data:
                self.clock_step(row.tobytes())
        else:
            self.clock_step(msg.data)

    def clock_step(self, data: bytes) -> None:
        """The node's step on its clock: its clock read (going back restarts the estimation),
        then a full update at that time."""
        t_s = clock_step_time_s(data)
        if t_s is None:
            return
        if self.pipe.clock_goes_back(t_s):
            self.feed_vectors()  # what arrived before the clock went back, into the old time
        if t_s > 0:
            self.pipe.note_receive_time(t_s)
        self.step(t_s, full=True)

    def take_batch(self, b: MessageBatch) -> None:
        """A batch's messages, each as :meth:`take_message` takes it: a block through the same
        ``add_serialized_block``; Imu/AccelStamped messages decoded at once and held up to each
        message that makes a step due (the stamp of each that would be taken, as live:
        computed for all at once by :meth:`Pipeline.vector_data_times`)."""
        if self.count == 0:
            self.res.start_s = int(b.log_time_ns[0]) * 1e-9
        self.count += len(b.log_time_ns)
        self.last_s = int(b.log_time_ns[-1]) * 1e-9
        pipe = self.pipe
        if b.topic in self.wind_types:
            pipe.add_serialized_wind_batch(b.data, b.topic, b.type_name, b.log_time_ns * 1e-9)
            return
        rows = b.data
        n, size = rows.shape
        ts = b.log_time_ns * 1e-9  # the same float as log_time_ns * 1e-9 of one message
        if self.file_order and not b.publish_time_ns.all():  # (an input log: NaN, none known)
            ts = np.where(b.publish_time_ns == 0, np.nan, ts)
        if pipe.clock_goes_back(float(ts[0])):  # (a batch's log times never go back inside it)
            self.feed_vectors()  # what arrived before the clock went back, into the old time
        if b.type_name == ACCELERATION_BLOCK:
            self.take_blocks(b.topic, rows, ts)
            return
        held = self.pending.get(b.topic)
        if held is None:
            held = self.pending[b.topic] = _PendingVectors(b.type_name)
        dec = decode_vectors(rows, b.type_name)
        data_t = pipe.vector_data_times(dec, b.topic, b.type_name, ts, feed_clock=True)
        pos = 0
        while pos < n:
            nxt = self.schedule.next_s
            due = ~np.isnan(data_t[pos:]) if nxt is None else data_t[pos:] >= nxt
            k = int(np.argmax(due))
            if not due[k]:
                break
            j = pos + k + 1
            held.add(dec.rows(pos, j), ts[pos:j])
            self.advance(float(data_t[j - 1]))
            pos = j
        if pos < n:
            held.add(dec.rows(pos, n), ts[pos:])

    def take_blocks(self, topic: str, rows: np.ndarray, ts: np.ndarray) -> None:
        """A chunk's AccelerationBlocks (rows, log times in s: NaN none), each as
        :meth:`take_message` takes one, stepping where its data time makes a step due. Where
        every block's layout was planned before they are judged at once
        (:meth:`Pipeline.plan_block_rows`) and taken one by one; a chunk's first blocks of
        layouts not planned yet go one by one through ``add_serialized_block`` (which learns
        and plans them), then the rest is tried at once again."""
        pipe = self.pipe
        n, size = rows.shape
        pos, retry = 0, True
        while pos < n:
            planned = pipe.plan_block_rows(rows[pos:], topic, ts[pos:])
            if planned is not None:  # (the usual chunk: layouts seen, clocks fed at once)
                take = pipe.take_planned_block
                for i in range(n - pos):
                    data_t = take(planned, i)
                    if data_t is not None:
                        self.advance(data_t)
                return
            # one by one: up to the second block of every layout of the chunk (the first
            # teaches the layout, the second its plan), once; else all
            stop = n
            keyed = block_keys(rows[pos:]) if retry else None
            if keyed is not None:
                order = np.argsort(keyed[1], kind="stable")  # each key's rows, in order
                counts = np.bincount(keyed[1])
                starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
                second = order[starts + np.minimum(counts, 2) - 1]
                stop = pos + int(second.max()) + 1
            retry = False
            raw, add_block = rows[pos:stop].tobytes(), pipe.add_serialized_block
            for i, t in enumerate(ts[pos:stop].tolist()):
                data_t = add_block(raw[i * size:(i + 1) * size], topic,
                                   received_s=None if t != t else t)
                if data_t is not None:
                    self.advance(data_t)
            pos = stop

    def take_message(self, msg: BagMessage) -> None:
        """One message (not of a batch): ingested, then a step on its data time (its newest
        sample's stamp), exactly as the node's subscription callbacks do."""
        t = msg.log_time_ns * 1e-9
        if self.count == 0:
            self.res.start_s = t
        self.count += 1
        self.last_s = t
        pipe = self.pipe
        if self.wind_types and msg.topic in self.wind_types:
            pipe.add_serialized_wind(msg.data, msg.topic, msg.type_name, t)
            return
        # the log time of a recording made by `vivride record` is the receive time, not the
        # data's (in the node's input log, a message written with publish time 0 had none: the
        # node's clock had not started)
        received = None if self.file_order and msg.publish_time_ns == 0 else t
        if pipe.clock_goes_back(received):
            self.feed_vectors()  # what arrived before the clock went back, into the old time
        if msg.type_name == ACCELERATION_BLOCK:
            data_t = pipe.add_serialized_block(msg.data, msg.topic, received_s=received)
        else:
            # as live: added at once (after the messages of chunks before it), and only a
            # message that is taken drives the schedule, with its stamp corrected for its
            # sensor's clock
            held = self.pending.get(msg.topic)
            if held is not None and held.parts:
                self.feed_vectors()
            data_t = pipe.add_serialized_vector(msg.data, msg.topic, msg.type_name,
                                                received_s=received)
        if data_t is not None:
            self.advance(data_t)

    def finish(self) -> None:
        """The end of the stream: the anemometers' last messages, the last partial period."""
        res, side = self.res, self.side
        if self.count:
            res.messages, res.end_s = self.count, self.last_s
        if side is not None:
            self.pipe.wind.source = None
            self.take_side()  # what came after the last step
        if side is not None and side.count:  # (log-time order: the first and the last message)
            assert side.first_ns is not None and side.last_ns is not None
            first, last = side.first_ns * 1e-9, side.last_ns * 1e-9
            res.start_s = min(res.start_s, first) if self.count else first
            res.end_s = max(res.end_s, last) if self.count else last
            res.messages = self.count + side.count
        if self.schedule.next_s is not None:
            self.step(self.schedule.next_s, full=True)  # the last partial period: all data
        elif res.messages:  # no data time ever taken (all refused): one update reports why
            self.step(res.end_s, full=True)


#: Anemometer messages the reader may hold back (all topics) before the replay hands them to the
#: wind branch at the next step rather than at its next update (a bound on what is held).
SIDE_MAX_HELD = 16384


def rejection_summary(pipe: Any, last: PipelineOutput | None) -> dict[str, int]:
    """Input the pipeline refused, by reason (only reasons with a count)."""
    c = pipe.counters
    out = {"messages that do not decode": c["decode_errors"],
           "messages stamped outside the plausible window around their log time":
               c["stamp_rejected"],
           "malformed messages": c["malformed_messages"],
           "blocks without their sensor's vertical axis": c["no_vertical_axis_messages"],
           "messages for sensor ids not in sensors_file": c["unknown_id_messages"]}
    if last is not None:
        for key, label in (("rate_mismatch", "blocks at a wrong or implausible sampling rate"),
                           ("nan_dropped", "NaN/inf samples"),
                           ("late_dropped", "samples too late for the window"),
                           ("duplicates", "duplicated samples")):
            out[label] = sum(int(h.values.get(key, 0)) for h in last.sensor_health)
    return {k: v for k, v in out.items() if v}


def _messages(bag: str | Path, topics: list[str], report: ReadReport,
              file_order: bool = False) -> Iterator[BagMessage]:
    if not file_order:
        yield from read_messages(bag, topics=topics, report=report)
        return
    for m in read_batches(bag, topics=topics, report=report, file_order=True):
        yield from (m.messages() if type(m) is MessageBatch else (m,))
