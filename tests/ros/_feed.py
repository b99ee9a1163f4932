"""Input for nodes under test, fed to their subscription callbacks (no DDS in between)."""

from __future__ import annotations

from typing import Any

import numpy as np


def feed_quiet(node: Any, t_start: float, seconds: int, topic: str = "/vivride/acceleration") -> None:
    """Quiet deck (1 mm/s^2 noise) from the 4 shipped sensors, 1 s blocks at 20 Hz, into the
    node's block subscription callback on ``topic``; the node steps on the data every
    update_period_s."""
    from rclpy.serialization import serialize_message
    from vivride_msgs.msg import AccelerationBlock

    rng = np.random.default_rng(int(t_start) % 1000)
    for k in range(seconds):
        for sid in ("deck_1", "deck_2", "deck_3", "deck_4"):
            m = AccelerationBlock()
            m.header.frame_id = sid
            t = t_start + k
            m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
            m.sample_rate_hz = 20.0
            m.axis_names = ["z"]
            m.samples = (1e-3 * rng.standard_normal(20)).tolist()
            node._on_block(topic, serialize_message(m))
