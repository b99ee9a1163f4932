"""A hostile sensor stack for soak runs: publishes good deck blocks mixed with every class of
malformed message, as raw CDR, at a fixed total rate (used by bench/bench_soak.py and by
tests/hostile/test_node_hostile.py).

    python bench/soak_stream.py --rate 1000 --duration 600 [--ns /bridge_a]

Good blocks: four sensors (the shipped sensors.yaml) at 50 Hz in 0.5 s blocks, stamped with the
wall clock, a 0.328 Hz lock-in of 0.3 m so the node has a real event to advise on. Everything
else is one of the MALFORMED classes below, cycled. Prints one JSON line of counts at the end.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "hostile"))

import craft  # noqa: E402  (the corpus' CDR writers, made from the message definitions)

SENSORS = ("deck_1", "deck_2", "deck_3", "deck_4")
X_M = (330.0, 825.0, 1155.0, 1361.25)
FS_HZ, BLOCK_S, F_HZ, AMP_M, LENGTH_M = 50.0, 0.5, 0.328, 0.3, 1650.0


def good_block(sensor: int, t_s: float, seq: int) -> bytes:
    n = int(FS_HZ * BLOCK_S)
    psi = math.sin(8 * math.pi * X_M[sensor] / LENGTH_M)
    w = 2 * math.pi * F_HZ
    samples = [-(w * w) * AMP_M * psi * math.sin(w * (t_s + i / FS_HZ)) for i in range(n)]
    return craft.block_cdr(SENSORS[sensor], int(t_s * 1e9), FS_HZ, samples, sequence=seq)


def malformed_classes(now_s: float) -> list[tuple[str, bytes]]:
    """Every malformed message class, as (topic kind "block" or "imu", bytes), stamped near
    ``now_s`` unless the stamp is the fault."""
    t = int(now_s * 1e9)
    z = [0.01] * 25
    classes = [
        ("block", b"\x00\x01\x00\x00" + b"\x01" * 8),                        # cut short
        ("block", b"\x07\x07" + craft.block_cdr("deck_1", t, 50.0, z)[2:]),  # bad encapsulation
        ("block", craft.block_cdr("deck_1", t, 50.0, z)[:40] + struct.pack("<I", 2**31)),  # huge count
        ("block", craft.block_cdr("deck_2", t, 1e9, z)),                     # absurd rate
        ("block", craft.block_cdr("deck_3", t, 0.0, z)),                     # zero rate
        ("block", craft.block_cdr("deck_3", t, float("nan"), z)),            # NaN rate
        ("block", craft.block_cdr("deck_4", t, -50.0, z)),                   # negative rate
        ("block", craft.block_cdr("deck_1", t, 50.0, [float("nan")] * 25)),  # NaN samples
        ("block", craft.block_cdr("deck_2", t, 50.0, [float("inf")] * 25)),  # inf samples
        ("block", craft.block_cdr("ghost", t, 50.0, z)),                     # unknown sensor
        ("block", craft.block_cdr("deck_1", t, 50.0, z, axes=())),           # no axis names
        ("block", craft.block_cdr("deck_1", t, 50.0, z, axes=("x", "y"))),   # no z axis
        ("block", craft.block_cdr("deck_1", t, 50.0, z, axes=("x", "z"))),       # odd count
        ("block", craft.block_cdr("deck_2", t + 30 * 86400 * 10**9, 50.0, z)),  # 30 days ahead
        ("block", craft.block_cdr("deck_3", 10**9, 50.0, z)),                # 1970
        ("block", craft.block_cdr("deck_4", t - 20 * 10**9, 50.0, z)),       # late (reorder)
        ("block", craft.block_cdr("x" * 5000, t, 50.0, z)),                  # huge frame id
        ("block", craft.block_cdr("deck_1", t, 50.0, [1e300] * 25)),         # absurd values
        ("imu", b"\x00\x01\x00\x00" + b"\x00" * 8),                          # 12-byte Imu
        ("imu", craft.imu_cdr("deck_1", t, 9.81)[:-8]),                      # cut Imu
        ("imu", craft.imu_cdr("deck_1", t, 9.81).replace(b"deck_1\x00", b"deck_1\x01")),  # no NUL
        ("imu", craft.imu_cdr("ghost_imu", t, 9.81)),                        # unknown sensor
        ("imu", craft.imu_cdr("deck_2", t, float("nan"))),                   # NaN acceleration
        ("imu", craft.imu_cdr("deck_3", t + 10**15, 9.81)),                  # far future
    ]
    return classes


N_CLASSES = len(malformed_classes(0.0))


def malformed(k: int, now_s: float) -> tuple[str, bytes]:
    """The k-th malformed message (the classes cycled)."""
    return malformed_classes(now_s)[k % N_CLASSES]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=1000.0, help="messages per second, all kinds")
    ap.add_argument("--duration", type=float, default=60.0, help="seconds")
    ap.add_argument("--ns", default="", help="namespace of the node's topics")
    ap.add_argument("--wait", type=float, default=20.0, help="wait up to S s for the node")
    args = ap.parse_args()

    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from rclpy.qos import QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
    from sensor_msgs.msg import Imu
    from vivride_msgs.msg import AccelerationBlock

    rclpy.init()
    node = rclpy.create_node("vivride_soak_stream")
    qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=1000,
                     reliability=QoSReliabilityPolicy.BEST_EFFORT)
    prefix = args.ns.rstrip("/") + "/" if args.ns else ""
    pubs = {"block": node.create_publisher(AccelerationBlock, f"{prefix}vivride/acceleration", qos),
            "imu": node.create_publisher(Imu, f"{prefix}vivride/imu", qos)}
    deadline = time.monotonic() + args.wait
    while time.monotonic() < deadline and not all(p.get_subscription_count() for p in pubs.values()):
        rclpy.spin_once(node, timeout_sec=0.05)
    counts = {"good": 0, "malformed": 0}
    per_block = len(SENSORS) / BLOCK_S  # good messages per second
    bad_rate = max(0.0, args.rate - per_block)
    start = time.monotonic()
    wall0 = time.time()
    next_block = 0.0
    k = bad = 0
    seq = 0
    while (elapsed := time.monotonic() - start) < args.duration:
        if elapsed >= next_block:  # the good stream, on time
            t_block = wall0 + next_block
            for j in range(len(SENSORS)):
                pubs["block"].publish(good_block(j, t_block, seq))
                counts["good"] += 1
            seq += 1
            next_block += BLOCK_S
        due = int(elapsed * bad_rate) - bad
        for _ in range(min(due, 200)):
            kind, data = malformed(k, time.time())
            pubs[kind].publish(data)
            k += 1
            bad += 1
        counts["malformed"] = bad
        time.sleep(0.001)
    print(json.dumps({**counts, "elapsed_s": round(time.monotonic() - start, 2),
                      "classes": N_CLASSES}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
