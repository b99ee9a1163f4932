"""Recordings made for the play/record tests (a helper module, not a test)."""

from __future__ import annotations

from pathlib import Path

T0_NS = 1_765_000_000_000_000_000


def make_bag(path: Path, blocks: int, period_s: float, sensors: int = 4) -> dict[str, int]:
    """A recording like a deck stack's: ``sensors`` AccelerationBlock streams, one Imu stream and
    a transient-local advisory topic; returns messages per topic."""
    from vivride_msgs.msg import AccelerationBlock, Advisory
    from sensor_msgs.msg import Imu

    from vivride_ros.bag import mcap_io as mi
    from vivride_ros.bag.qos import StoredQos

    step = int(period_s * 1e9)
    latched = [StoredQos(history=1, depth=1, reliability=1, durability=1)]
    with mi.BagWriter(path) as w:
        w.add_topic("/vivride/advisory", "vivride_msgs/msg/Advisory", qos=latched)
        for k in range(blocks):
            t = T0_NS + k * step
            for s in range(sensors):
                b = AccelerationBlock()
                b.header.frame_id = f"S{s}"
                b.header.stamp.sec, b.header.stamp.nanosec = divmod(t, 1_000_000_000)
                b.sample_rate_hz = 100.0
                b.sequence = k
                b.axis_names = ["z"]
                b.samples = [0.01 * (k + i) + s for i in range(10)]
                w.write_message("/deck/accel", b, t + s)
            imu = Imu()
            imu.header.frame_id = "IMU0"
            imu.linear_acceleration.z = 9.81 + 0.001 * k
            w.write_message("/deck/imu", imu, t + 7)
            if k % max(1, blocks // 3) == 0:
                w.write_message("/vivride/advisory", Advisory(level=k % 3, reason=f"k={k}"), t + 9)
        return w.counts
