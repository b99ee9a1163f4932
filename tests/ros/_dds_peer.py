"""A separate process for the DDS exchange test: `pub` publishes one of every vivride message,
`sub` prints every message it receives as `TYPE field=value` lines, then exits."""

from __future__ import annotations

import sys
import time

from vivride_ros.ros.env import ensure_ros_environment

ensure_ros_environment()

import rclpy  # noqa: E402
from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy  # noqa: E402
from vivride_msgs import msg as vm  # noqa: E402

TYPES = ["AccelerationBlock", "VivMode", "VivState", "VehicleComfort", "ComfortEstimate",
         "VehicleLimit", "Advisory"]
QOS = QoSProfile(depth=10, reliability=QoSReliabilityPolicy.RELIABLE,
                 durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)


def sample(name: str) -> object:
    m = getattr(vm, name)()
    if name == "AccelerationBlock":
        m.header.frame_id = "S1"
        m.sample_rate_hz = 50.0
        m.axis_names = ["z"]
        m.samples = [0.125, -0.25, 0.5]
    elif name == "VivMode":
        m.track_id = 7
        m.state = vm.VivMode.LOCKED
        m.frequency_hz = 0.328
    elif name == "VivState":
        m.bridge = "demo"
        m.modes = [vm.VivMode(track_id=3, frequency_hz=0.381)]
    elif name == "VehicleComfort":
        m.vehicle = "sedan"
        m.ovtv = 0.2
    elif name == "ComfortEstimate":
        m.entries = [vm.VehicleComfort(vehicle="motor_bus", msi_percent=3.5)]
    elif name == "VehicleLimit":
        m.vehicle = "mini_van"
        m.min_speed_kmh = 50.0
    elif name == "Advisory":
        m.level = vm.Advisory.SPEED_LIMIT
        m.reason = "test"
    return m


def main() -> int:
    role, timeout = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node(f"vivride_dds_{role}")
    got: dict[str, object] = {}
    if role == "pub":
        pubs = {t: node.create_publisher(getattr(vm, t), f"test/{t}", QOS) for t in TYPES}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
            rclpy.spin_once(node, timeout_sec=0.05)
        for t, p in pubs.items():
            p.publish(sample(t))
        end = time.monotonic() + 2.0  # let reliable delivery finish
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    else:
        for t in TYPES:
            node.create_subscription(getattr(vm, t), f"test/{t}",
                                     lambda m, t=t: got.setdefault(t, m), QOS)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and len(got) < len(TYPES):
            rclpy.spin_once(node, timeout_sec=0.05)
        for t in TYPES:
            if t in got:
                print(t, repr(got[t]), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if role == "pub" or len(got) == len(TYPES) else 1


if __name__ == "__main__":
    sys.exit(main())
