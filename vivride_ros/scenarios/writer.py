"""Write a :class:`~vivride_ros.scenarios.synth.SynthResult` as a rosbag2-compatible MCAP + truth sidecar."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..ros.env import ensure_ros_environment
from ..bag.mcap_io import BagWriter
from .synth import ACCELERATION_BLOCK, SynthResult

#: Topics the recordings use (the node's default input topics).
BLOCK_TOPIC = "/vivride/acceleration"
IMU_TOPIC = "/vivride/imu"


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
    (orientation_covariance[0] = -1). A sensor's clock offset (:class:`ClockOffset` faults)
    moves its stamps (:meth:`SynthResult.stamps_of`), never the log times.
    """
    ensure_ros_environment()
    from sensor_msgs.msg import Imu
    from vivride_msgs.msg import AccelerationBlock

    t = res.t_s + start_unix_s
    stamps = [res.stamps_of(j) + start_unix_s for j in range(len(res.sensor_ids))]
    n_total = 0
    with BagWriter(path) as bag:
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
                    bag.write_message(BLOCK_TOPIC, m, int(round(float(t[stop - 1]) * 1e9)))
                    n_total += 1
        else:
            bag.add_topic(IMU_TOPIC, "sensor_msgs/msg/Imu")
            for i in range(t.size):
                for j, sid in enumerate(res.sensor_ids):
                    z = res.accel_ms2[i, j]
                    if not np.isfinite(z):
                        continue
                    m = Imu()
                    m.header.frame_id = sid
                    _stamp(m.header, float(stamps[j][i]))
                    m.orientation_covariance[0] = -1.0
                    m.linear_acceleration.z = float(z)
                    bag.write_message(IMU_TOPIC, m, int(round(float(t[i]) * 1e9)))
                    n_total += 1
    truth = dict(res.truth)
    truth["bag"] = path.name
    truth["start_unix_s"] = start_unix_s
    truth["sensors"] = [{"id": s, "x_m": float(x)} for s, x in zip(res.sensor_ids, res.x_m)]
    truth["message_type"] = res.message_type
    path.with_suffix(".truth.json").write_text(json.dumps(truth, indent=1, allow_nan=False) + "\n")
    return n_total


def write_sensors_file(res: SynthResult, path: Path) -> Path:
    """Write the sensors file (``config/sensors.yaml`` format) of ``res``'s sensors to ``path``."""
    path.write_text("sensors:\n" + "".join(
        f"  - {{id: {json.dumps(s)}, x_m: {float(x)!r}, axes: [z]}}\n"
        for s, x in zip(res.sensor_ids, res.x_m)))
    return path
