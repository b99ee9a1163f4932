"""Write a :class:`~vivride_ros.scenarios.synth.SynthResult` as a rosbag2-compatible MCAP + truth sidecar."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..ros.env import ensure_ros_environment
from ..bag.mcap_io import BagWriter
from .synth import ACCEL_STAMPED, ACCELERATION_BLOCK, SynthResult

#: Topics the recordings use (the node's default input topics).
BLOCK_TOPIC = "/vivride/acceleration"
IMU_TOPIC = "/vivride/imu"


def accel_topic(sensor_id: str) -> str:
    """The topic of a sensor's geometry_msgs/AccelStamped messages (one topic per sensor: the
    node reads AccelStamped only on a sensor's own ``topic``)."""
    return f"/{sensor_id}/accel"


def _stamp(msg_header, t_s: float) -> None:  # noqa: ANN001
    ns = int(round(t_s * 1e9))
    msg_header.stamp.sec = ns // 1_000_000_000
    msg_header.stamp.nanosec = ns % 1_000_000_000


def write_scenario(res: SynthResult, path: Path, block_s: float = 0.5,
                   start_unix_s: float = 1_767_225_600.0) -> int:
    """Write ``res`` to ``path`` (MCAP) and ``path.with_suffix('.truth.json')``; returns messages.

    AccelerationBlock: blocks of ``block_s`` per sensor, stamped with their first sample, logged
    at their last sample's time (when a DAQ would deliver them); a block whose samples are all
    missing (NaN: dropout, dead sensor) is not written, a partly missing one keeps its NaNs.
    Imu: one message per delivered sample, logged at its stamp; orientation marked unknown
    (orientation_covariance[0] = -1). AccelStamped: likewise, on each sensor's own topic
    (:func:`accel_topic`). A sensor mounted otherwise (``res.axes_ms2``) gets its three axes;
    the others their vertical reading on z. A sensor's clock offset (:class:`ClockOffset`
    faults) moves its stamps (:meth:`SynthResult.stamps_of`), never the log times. Wind
    (``res.wind``): one geometry_msgs/Vector3Stamped or TwistStamped (``twist.linear``) per
    sample on each anemometer's topic, ``frame_id`` its id, logged at its stamp, in log-time
    order with the deck data.
    """
    ensure_ros_environment()
    import heapq

    t = res.t_s + start_unix_s
    stamps = [res.stamps_of(j) + start_unix_s for j in range(len(res.sensor_ids))]
    n_total = 0
    with BagWriter(path) as bag:
        streams = [_deck_messages(res, bag, t, stamps, block_s)]
        if res.wind is not None:
            streams.append(_wind_messages(res.wind, bag, start_unix_s))
        for t_ns, _, topic, m in heapq.merge(*streams, key=lambda item: (item[0], item[1])):
            bag.write_message(topic, m, t_ns)
            n_total += 1
    truth = dict(res.truth)
    truth["bag"] = path.name
    truth["start_unix_s"] = start_unix_s
    truth["sensors"] = [{"id": s, "x_m": float(x)} for s, x in zip(res.sensor_ids, res.x_m)]
    truth["message_type"] = res.message_type
    path.with_suffix(".truth.json").write_text(json.dumps(truth, indent=1, allow_nan=False) + "\n")
    return n_total


def _deck_messages(res: SynthResult, bag: BagWriter, t: np.ndarray, stamps: list[np.ndarray],
                   block_s: float) -> Iterator[tuple[int, int, str, Any]]:
    """The deck data as (log time ns, 0, topic, message), in log-time order (``t`` the log
    times, ``stamps`` each sensor's)."""
    from sensor_msgs.msg import Imu
    from vivride_msgs.msg import AccelerationBlock

    if res.message_type == ACCELERATION_BLOCK:
        bag.add_topic(BLOCK_TOPIC, "vivride_msgs/msg/AccelerationBlock")
        per = max(1, int(round(block_s * res.fs_hz)))
        for start in range(0, t.size, per):
            stop = min(start + per, t.size)
            for j, sid in enumerate(res.sensor_ids):
                x = res.accel_ms2[start:stop, j]
                if not np.isfinite(x).any():
                    continue
                m = AccelerationBlock()
                m.header.frame_id = sid
                _stamp(m.header, float(stamps[j][start]))
                m.sample_rate_hz = float(res.fs_hz)
                m.sequence = start // per
                m.axis_names = ["z"]
                m.samples = x.astype(float).tolist()
                yield int(round(float(t[stop - 1]) * 1e9)), 0, BLOCK_TOPIC, m
    else:
        from geometry_msgs.msg import AccelStamped

        stamped = res.message_type == ACCEL_STAMPED
        topics = ([accel_topic(sid) for sid in res.sensor_ids] if stamped
                  else [IMU_TOPIC] * len(res.sensor_ids))
        for topic in dict.fromkeys(topics):
            bag.add_topic(topic, res.message_type)
        axes = res.axes_ms2 or {}
        for i in range(t.size):
            for j, sid in enumerate(res.sensor_ids):
                z = res.accel_ms2[i, j]
                if not np.isfinite(z):
                    continue
                m = AccelStamped() if stamped else Imu()
                m.header.frame_id = sid
                _stamp(m.header, float(stamps[j][i]))
                v = m.accel.linear if stamped else m.linear_acceleration
                if not stamped:
                    m.orientation_covariance[0] = -1.0
                if sid in axes:
                    v.x, v.y, v.z = (float(a) for a in axes[sid][i])
                else:
                    v.z = float(z)
                yield int(round(float(t[i]) * 1e9)), 0, topics[j], m


def _wind_messages(series: Any, bag: BagWriter, start_unix_s: float
                   ) -> Iterator[tuple[int, int, str, Any]]:
    """The anemometers' samples as (log time ns, 1, topic, message), in log-time order."""
    from geometry_msgs.msg import TwistStamped, Vector3Stamped

    from .wind import TWIST_STAMPED

    specs = list(series.spec.anemometers)
    for a in specs:
        bag.add_topic(a.topic_name, a.message_type)
    t = series.t_s + start_unix_s
    for i in range(t.size):
        for a in specs:
            vx, vy, vz = (float(v) for v in series.velocity_mps[a.id][i])
            if a.message_type == TWIST_STAMPED:
                m = TwistStamped()
                vec = m.twist.linear
            else:
                m = Vector3Stamped()
                vec = m.vector
            m.header.frame_id = a.id
            _stamp(m.header, float(t[i]))
            vec.x, vec.y, vec.z = vx, vy, vz
            yield int(round(float(t[i]) * 1e9)), 1, a.topic_name, m


def write_sensors_file(res: SynthResult, path: Path) -> Path:
    """Write the sensors file (``config/sensors.yaml`` format) of ``res``'s sensors, and its
    anemometers when it has wind, to ``path`` (AccelStamped: each sensor's own topic and type). A
    sideways mount is *not* declared (the file a user who missed it would write: the default
    ``vertical_axis: z``)."""
    def extra(s: str) -> str:
        if res.message_type != ACCEL_STAMPED:
            return ""
        return f", topic: {accel_topic(s)}, type: {ACCEL_STAMPED}"
    axes = "[z]" if res.message_type == ACCELERATION_BLOCK else "[x, y, z]"
    text = "sensors:\n" + "".join(
        f"  - {{id: {json.dumps(s)}, x_m: {float(x)!r}, axes: {axes}{extra(s)}}}\n"
        for s, x in zip(res.sensor_ids, res.x_m))
    if res.wind is not None:
        text += "anemometers:\n" + "".join(
            f"  - {{id: {json.dumps(a.id)}, topic: {json.dumps(a.topic_name)}, "
            f"type: {a.message_type}, x_m: {float(a.x_m)!r}, height_m: {float(a.height_m)!r}, "
            f"azimuth_deg: {float(a.azimuth_deg)!r}}}\n" for a in res.wind.spec.anemometers)
    path.write_text(text)
    return path
