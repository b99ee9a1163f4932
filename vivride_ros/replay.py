"""Offline replay: run the node's pipeline over an MCAP recording as fast as the CPU allows.

The same :class:`~vivride_ros.pipeline.Pipeline` as the live node, stepped every
``update_period_s`` of recording (log) time, so live and offline runs agree by construction.
No DDS; ROS message classes are used only to write the optional output MCAP.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bag.mcap_io import BagMessage, ChannelInfo, ReadReport, list_channels, read_messages
from .pipeline import PipelineOutput, StepSchedule
from .runtime import Runtime, build_pipeline
from .settings import Settings
from .untrusted import quote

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
    #: input refused, by reason (see :func:`rejection_summary`)
    rejected: dict[str, int] = field(default_factory=dict)
    #: the step schedule: its ``gaps`` are the empty stretches skipped
    schedule: StepSchedule | None = None

    @property
    def samples_used(self) -> int:
        """Samples that reached a sensor's window (0: nothing in the recording was usable)."""
        return sum(int(h.values.get("samples", 0)) for h in self.outputs[-1].sensor_health
                   ) if self.outputs else 0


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
        found = ", ".join(f"{quote(c.topic, 60)[1:-1]} ({quote(c.type_name, 60)[1:-1]})"
                          for c in channels[:20]) or "no channels"
        if len(channels) > 20:
            found += f", and {len(channels) - 20} more"
        raise NoAccelerometerData(
            f"{bag}: no accelerometer channel (vivride_msgs/msg/AccelerationBlock or "
            f"sensor_msgs/msg/Imu) in this recording; it holds: {found}")
    rt = runtime or build_pipeline(settings)
    pipe = rt.pipeline
    res = ReplayResult(input_topics=[c.topic for c in inputs])
    res.report.skipped_channels.update({c.topic: c.why for c in channels if not c.supported})
    imu_pending: list[bytes] = []
    imu_received: list[float] = []
    schedule = pipe.new_schedule()
    res.schedule = schedule

    def feed_imu() -> None:
        if not imu_pending:
            return
        pipe.add_serialized_imu_batch(imu_pending, np.asarray(imu_received))
        imu_pending.clear()
        imu_received.clear()

    def step(t: float) -> None:
        feed_imu()
        out = pipe.step(t)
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
            pipe.add_serialized_block(msg.data, received_s=t)
        else:
            imu_pending.append(msg.data)
            imu_received.append(t)
    if schedule.next_s is not None:
        step(schedule.next_s)  # the last partial period
    c = pipe.counters
    res.decode_errors = c["decode_errors"]
    res.rejected = rejection_summary(pipe, res.outputs[-1] if res.outputs else None)
    return res


def rejection_summary(pipe: Any, last: PipelineOutput | None) -> dict[str, int]:
    """Input the pipeline refused, by reason (only reasons with a count)."""
    c = pipe.counters
    out = {"messages that do not decode": c["decode_errors"],
           "messages stamped outside the plausible window around their log time":
               c["stamp_rejected"],
           "malformed blocks": c["bad_block"],
           "blocks without a z axis": c["no_vertical_axis"]}
    if last is not None:
        out["blocks from sensors not in sensors_file"] = int(
            last.estimator_values.get("unknown_sensor_blocks", 0))
        for key, label in (("rate_mismatch", "blocks at a wrong or implausible sampling rate"),
                           ("nan_dropped", "NaN/inf samples"),
                           ("late_dropped", "samples too late for the window"),
                           ("duplicates", "duplicated samples")):
            out[label] = sum(int(h.values.get(key, 0)) for h in last.sensor_health)
    return {k: v for k, v in out.items() if v}


def _messages(bag: str | Path, topics: list[str], report: ReadReport) -> Iterator[BagMessage]:
    yield from read_messages(bag, topics=topics, report=report)
