"""Read / decode throughput of the MCAP layer on the issue's replay sizes.

A 1 h, 8-sensor, 100 Hz recording as AccelerationBlocks (10 Hz blocks of 10 samples: 288 000
messages) and as sensor_msgs/Imu per sample (2 880 000 messages) is written to a temporary
directory, then read back with each method:

* ``read``       — :func:`vivride_ros.bag.mcap_io.read_messages` (raw CDR, log-time order)
* ``read+fast``  — the same plus :func:`decode_acceleration_block` / :func:`decode_imu`
* ``read+batch`` — Imu: plus :func:`decode_imu_batch` on batches of 10 000
* ``read+rclpy`` — plus rclpy ``deserialize_message`` (on the first ``--sample`` messages)
* ``mcap``       — the ``mcap`` package's reader, and with mcap_ros2's decoder (first sample)

Run: ``.venv/bin/python bench/bench_mcap.py [--minutes 60] [--sample 100000] [--json]``.
The replay budgets are 288 000 blocks in 18 s (200x) and 2.88 M Imu in 72 s (50x) — for the
whole replay, of which reading is a part.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from itertools import islice
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vivride_ros.ros.env import ensure_ros_environment  # noqa: E402

ensure_ros_environment()

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402
from vivride_msgs.msg import AccelerationBlock  # noqa: E402

from vivride_ros.bag import mcap_io as mi  # noqa: E402

SENSORS, FS, BLOCK = 8, 100, 10
T0 = 1_767_225_600 * 10**9


def write_blocks(path: Path, seconds: int) -> int:
    """AccelerationBlocks of every sensor, stamps and samples patched into one template."""
    tmpl = AccelerationBlock(sample_rate_hz=float(FS), axis_names=["z"])
    tmpl.header.frame_id = "S0"
    tmpl.samples = [0.0] * BLOCK
    base = bytearray(serialize_message(tmpl))
    samples_at = len(base) - 8 * BLOCK
    n = 0
    with mi.BagWriter(path) as w:
        w.add_topic("/vivride/acceleration", mi.ACCELERATION_BLOCK)
        for k in range(seconds * FS // BLOCK):
            t = T0 + k * BLOCK * 10**9 // FS
            for s in range(SENSORS):
                base[17] = 0x30 + s  # frame id S0..S7
                struct.pack_into("<iI", base, 4, t // 10**9, t % 10**9)
                struct.pack_into(f"<{BLOCK}d", base, samples_at, *[0.01 * s] * BLOCK)
                w.write("/vivride/acceleration", bytes(base), t + (BLOCK - 1) * 10**9 // FS)
                n += 1
    return n


def write_imus(path: Path, seconds: int) -> int:
    """One Imu per sample and sensor, patched into one template."""
    tmpl = Imu()
    tmpl.header.frame_id = "S0"
    base = bytearray(serialize_message(tmpl))
    acc_at = len(base) - 96
    n = 0
    with mi.BagWriter(path) as w:
        w.add_topic("/vivride/imu", mi.IMU)
        for i in range(seconds * FS):
            t = T0 + i * 10**9 // FS
            for s in range(SENSORS):
                base[17] = 0x30 + s
                struct.pack_into("<iI", base, 4, t // 10**9, t % 10**9)
                struct.pack_into("<3d", base, acc_at, 0.0, 0.0, 9.81 + 0.001 * s)
                w.write("/vivride/imu", bytes(base), t)
                n += 1
    return n


def timed(fn: Callable[[], int]) -> tuple[int, float]:
    t = time.perf_counter()
    n = fn()
    return n, time.perf_counter() - t


def consume(it: Iterable[object], each: Callable[[object], object] | None = None) -> int:
    n = 0
    if each is None:
        for _ in it:
            n += 1
    else:
        for m in it:
            each(m)
            n += 1
    return n


def batched_imu(path: Path, size: int = 10_000) -> int:
    n, batch = 0, []
    for m in mi.read_messages(path):
        batch.append(m.data)
        if len(batch) == size:
            mi.decode_imu_batch(batch)
            n += len(batch)
            batch = []
    if batch:
        mi.decode_imu_batch(batch)
        n += len(batch)
    return n


def mcap_reader(path: Path, decode: bool, limit: int | None) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        it = reader.iter_decoded_messages() if decode else reader.iter_messages()
        return consume(islice(it, limit))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="recording length (default 60)")
    ap.add_argument("--sample", type=int, default=100_000,
                    help="messages decoded with rclpy / mcap_ros2 (slow paths; default 100000)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args()
    seconds = int(args.minutes * 60)
    rows: list[dict[str, object]] = []

    def row(kind: str, method: str, n: int, dt: float) -> None:
        rows.append({"type": kind, "method": method, "messages": n, "seconds": round(dt, 3),
                     "msg_per_s": round(n / dt) if dt > 0 else None})
        if not args.json:
            print(f"{kind:<18} {method:<12} {n:>9} msgs {dt:8.2f} s {n / dt:>12,.0f} msg/s",
                  flush=True)

    with tempfile.TemporaryDirectory() as tmp:
        blocks, imus = Path(tmp) / "blocks.mcap", Path(tmp) / "imu.mcap"
        n, dt = timed(lambda: write_blocks(blocks, seconds))
        row("AccelerationBlock", "write", n, dt)
        row("AccelerationBlock", "read", *timed(lambda: consume(mi.read_messages(blocks))))
        row("AccelerationBlock", "read+fast", *timed(lambda: consume(
            mi.read_messages(blocks), lambda m: mi.decode_acceleration_block(m.data))))
        row("AccelerationBlock", "read+rclpy", *timed(lambda: consume(
            islice(mi.read_messages(blocks), args.sample),
            lambda m: deserialize_message(m.data, AccelerationBlock))))
        row("AccelerationBlock", "mcap", *timed(lambda: mcap_reader(blocks, False, None)))
        row("AccelerationBlock", "mcap_ros2", *timed(lambda: mcap_reader(blocks, True,
                                                                         args.sample)))
        n, dt = timed(lambda: write_imus(imus, seconds))
        row("Imu", "write", n, dt)
        row("Imu", "read", *timed(lambda: consume(mi.read_messages(imus))))
        row("Imu", "read+fast", *timed(lambda: consume(
            mi.read_messages(imus), lambda m: mi.decode_imu(m.data))))
        row("Imu", "read+batch", *timed(lambda: batched_imu(imus)))
        row("Imu", "read+rclpy", *timed(lambda: consume(
            islice(mi.read_messages(imus), args.sample),
            lambda m: deserialize_message(m.data, Imu))))
        row("Imu", "mcap", *timed(lambda: mcap_reader(imus, False, None)))
        row("Imu", "mcap_ros2", *timed(lambda: mcap_reader(imus, True, args.sample)))
        sizes = {"blocks_bytes": blocks.stat().st_size, "imu_bytes": imus.stat().st_size}
    if args.json:
        print(json.dumps({"minutes": args.minutes, **sizes, "rows": rows}))
    else:
        print(f"file sizes: blocks {sizes['blocks_bytes'] / 1e6:.1f} MB, "
              f"Imu {sizes['imu_bytes'] / 1e6:.1f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
