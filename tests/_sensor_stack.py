"""A deck sensor stack recorded as a driver stack records it, written by the independent
``rosbags`` library (a helper module, not a test): one topic per sensor, three sensor_msgs/Imu
and one geometry_msgs/AccelStamped, frame_ids unlike the sensor ids, one sensor mounted on its
side and upside down."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Node parameters of the live tests: 1 s updates, a 20 s window, short decision times (a
#: recording of a few minutes goes through every level).
FAST_NODE_YAML = """/**:
  ros__parameters:
    update_period_s: 1.0
    hold_s: 10.0
    estimator:
      window_s: 20.0
      band_lo_hz: 0.2
      onset_min_s: 4.0
      lock_min_s: 4.0
      release_min_s: 4.0
      quiet_min_s: 4.0
      gap_limit_s: 8.0
      min_fill: 0.5
"""

#: (sensor id, topic, frame_id in the messages, type, axis that points up, sign)
STACK = [
    ("deck_1", "/deck_1/imu", "deck_1_imu_link", "sensor_msgs/msg/Imu", "z", 1.0),
    ("deck_2", "/deck_2/imu", "d2_link", "sensor_msgs/msg/Imu", "z", 1.0),
    ("deck_3", "/deck_3/imu", "deck_3_imu_link", "sensor_msgs/msg/Imu", "y", -1.0),
    ("deck_4", "/deck_4/accel", "deck_4_accel_link", "geometry_msgs/msg/AccelStamped", "z", 1.0),
]

#: The sensors file that maps them; deck_1 and deck_3 give only a topic (any frame_id), deck_2
#: also its frame_id, deck_4's type is given, the others' come from the graph or the bag.
SENSORS_YAML = """sensors:
  - {id: deck_1, x_m: 330.0, axes: [x, y, z], topic: /deck_1/imu}
  - {id: deck_2, x_m: 825.0, axes: [x, y, z], topic: /deck_2/imu, frame_id: d2_link}
  - {id: deck_3, x_m: 1155.0, axes: [x, y, z], topic: /deck_3/imu, vertical_axis: y, vertical_sign: -1}
  - {id: deck_4, x_m: 1361.25, axes: [x, y, z], topic: /deck_4/accel, type: geometry_msgs/msg/AccelStamped}
"""


def write_stack(path: Path, t_s: np.ndarray, accel_ms2: np.ndarray, storage: str,
                reliable: bool = True, one_topic: str | None = None) -> int:
    """Write samples ``accel_ms2`` (n, 4; vertical, gravity included) at ``t_s`` (unix s) as the
    stack above, with rosbags (``storage`` "mcap" or "sqlite3"); returns the messages written.

    ``one_topic``: every sensor as sensor_msgs/Imu on this one topic instead (frame_ids kept).
    """
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    Imu = ts.types["sensor_msgs/msg/Imu"]
    AccelStamped = ts.types["geometry_msgs/msg/AccelStamped"]
    Accel = ts.types["geometry_msgs/msg/Accel"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    Vector3 = ts.types["geometry_msgs/msg/Vector3"]
    Quaternion = ts.types["geometry_msgs/msg/Quaternion"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    never = QosTime(0, 0)
    qos = [Qos(QosHistory.KEEP_LAST, 100, QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.VOLATILE, never, never, QosLiveliness.AUTOMATIC, never, False)]
    zeros9 = np.zeros(9)
    unknown = np.array([-1.0] + [0.0] * 8)
    n = 0
    stack = STACK if one_topic is None else [
        (sid, one_topic, frame, "sensor_msgs/msg/Imu", "z", 1.0) for sid, _t, frame, *_ in STACK]
    with Writer(path, version=9, storage_plugin=plugin) as w:
        by_topic = {}
        for _id, topic, _f, type_name, _a, _s in stack:
            if topic not in by_topic:
                by_topic[topic] = w.add_connection(topic, type_name, typestore=ts,
                                                   offered_qos_profiles=qos)
        conns = [by_topic[topic] for _id, topic, *_ in stack]
        for i in range(t_s.size):
            ns = int(round(float(t_s[i]) * 1e9))
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            for j, (_sid, _topic, frame, type_name, axis, sign) in enumerate(stack):
                v = [0.0, 0.0, 0.0]
                v["xyz".index(axis)] = sign * float(accel_ms2[i, j])
                header = Header(stamp=stamp, frame_id=frame)
                if type_name == "sensor_msgs/msg/Imu":
                    msg = Imu(header=header, orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                              orientation_covariance=unknown, angular_velocity=Vector3(x=0.0, y=0.0, z=0.0),
                              angular_velocity_covariance=zeros9,
                              linear_acceleration=Vector3(x=v[0], y=v[1], z=v[2]),
                              linear_acceleration_covariance=zeros9)
                else:
                    msg = AccelStamped(header=header, accel=Accel(
                        linear=Vector3(x=v[0], y=v[1], z=v[2]), angular=Vector3(x=0.0, y=0.0, z=0.0)))
                w.write(conns[j], ns, ts.serialize_cdr(msg, type_name))
                n += 1
    return n
