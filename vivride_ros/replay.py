"""Offline replay: run the node's pipeline over an MCAP recording as fast as the CPU allows.

The same :class:`~vivride_ros.pipeline.Pipeline` as the live node, ticked every
``safety_period_s`` of recording (log) time through the same :class:`StepSchedule`, so live and
offline runs agree by construction.
No DDS; ROS message classes are used only to write the optional output MCAP.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bag.cdr_fast import CdrError, decode_acceleration_block, decode_imu_batch
from .bag.mcap_io import BagMessage, ChannelInfo, ReadReport, list_channels, read_messages
from .pipeline import PipelineOutput, StepSchedule
from .runtime import Runtime, build_pipeline
from .settings import Settings

ACCELERATION_BLOCK = "vivride_msgs/msg/AccelerationBlock"
IMU = "sensor_msgs/msg/Imu"
INPUT_TYPES = (ACCELERATION_BLOCK, IMU)


class NoAccelerometerData(Exception):
    """The recording holds no channel the node can use; the message lists what it holds."""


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


def finite_or_none(x: float) -> float | None:
    """``x`` as a float, or None when it is NaN/inf (JSON has no NaN)."""
    return None if not math.isfinite(x) else float(x)


def input_channels(channels: list[ChannelInfo], topics: Collection[str] | None) -> list[ChannelInfo]:
    """Channels the node consumes: AccelerationBlock or Imu (restricted to ``topics`` if given)."""
    if topics:
        missing = sorted(set(topics) - {c.topic for c in channels})
        if missing:
            raise NoAccelerometerData(f"topic(s) not in the recording: {', '.join(missing)}")
    return [c for c in channels if c.supported and c.type_name in INPUT_TYPES
            and (not topics or c.topic in topics)]


def change_of(out: PipelineOutput) -> AdvisoryChange:
    """The timeline entry of a step whose advisory changed."""
    adv = out.advisory
    assert adv is not None
    return AdvisoryChange(out.time_s, adv.level.name, finite_or_none(adv.min_speed_kmh),
                          finite_or_none(adv.max_speed_kmh), finite_or_none(adv.frequency_hz),
                          finite_or_none(adv.amplitude_m) if math.isfinite(adv.frequency_hz) else None,
                          adv.reason)


def replay(bag: str | Path, settings: Settings, topics: Collection[str] | None = None,
           on_step: Callable[[PipelineOutput], None] | None = None,
           on_message: Callable[[BagMessage], None] | None = None,
           runtime: Runtime | None = None) -> ReplayResult:
    """Replay ``bag`` through the pipeline built from ``settings``.

    Raises :class:`NoAccelerometerData` (naming the channels found) when nothing can be used, and
    :class:`~vivride_ros.bag.mcap_io.BagReadError` when the file is not readable at all. A
    truncated file is processed up to the fault (``result.report`` says where).
    """
    channels = list_channels(bag, report=ReadReport())  # the read below reports any fault
    inputs = input_channels(channels, topics)
    if not inputs:
        found = ", ".join(f"{c.topic} ({c.type_name})" for c in channels) or "no channels"
        raise NoAccelerometerData(
            f"{bag}: no accelerometer channel (vivride_msgs/msg/AccelerationBlock or "
            f"sensor_msgs/msg/Imu) in this recording; it holds: {found}")
    rt = runtime or build_pipeline(settings)
    pipe = rt.pipeline
    period = settings["safety_period_s"]
    res = ReplayResult(input_topics=[c.topic for c in inputs])
    res.report.skipped_channels.update({c.topic: c.why for c in channels if not c.supported})
    imu_pending: list[bytes] = []
    schedule = StepSchedule(period)

    def feed_imu() -> None:
        if not imu_pending:
            return
        try:
            batch = decode_imu_batch(imu_pending)
        except CdrError:
            res.decode_errors += len(imu_pending)
            imu_pending.clear()
            return
        imu_pending.clear()
        ids = np.asarray(batch.frame_ids)
        t = batch.stamp_ns.astype(np.float64) * 1e-9
        for sid in dict.fromkeys(batch.frame_ids):
            sel = ids == sid
            pipe.add_imu_batch(str(sid), t[sel], batch.accel[sel, 2])

    def step(t: float) -> None:
        feed_imu()
        out = pipe.tick(t)
        if out is None:  # a safety step with nothing near a limit
            return
        res.outputs.append(out)
        if out.advisory_changed:
            res.changes.append(change_of(out))
        if on_step is not None:
            on_step(out)

    wanted = [c.topic for c in inputs]
    for msg in _messages(bag, wanted, res.report):
        t = msg.log_time_ns * 1e-9
        if schedule.next_s is None:
            res.start_s = t
        for t_step in schedule.advance(t):
            step(t_step)
        res.messages += 1
        res.end_s = t
        if on_message is not None:
            on_message(msg)
        if msg.type_name == ACCELERATION_BLOCK:
            try:
                b = decode_acceleration_block(msg.data)
            except CdrError:
                res.decode_errors += 1
                continue
            pipe.add_block(b.frame_id, b.stamp_ns * 1e-9, b.sample_rate_hz, b.samples.reshape(-1),
                           b.axis_names, b.sequence)
        else:
            imu_pending.append(msg.data)
    if schedule.next_s is not None:
        step(schedule.next_s)  # the last partial period
    return res


def _messages(bag: str | Path, topics: list[str], report: ReadReport) -> Iterator[BagMessage]:
    yield from read_messages(bag, topics=topics, report=report)
