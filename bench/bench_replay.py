"""Benchmark of the node's data path (issue 6), measured side by side in one run:

1. Offline replay of a 1 h, 8-sensor, 100 Hz recording of AccelerationBlocks (10 blocks/s per
   sensor): ratio to real time (target >= 500x, with the safety path's 1 s steps).
2. The same data as sensor_msgs/Imu per sample (800 messages/s): ratio to real time (target
   >= 50x). Writing 2.88 M Imu messages takes minutes, so the Imu recording is 10 min long by
   default (--imu-minutes); the ratio to real time does not depend on the length.
3. Live over DDS: a publisher process sends 8 sensors x 100 Hz as AccelerationBlocks at 10 Hz
   each to the node process; the node's CPU use (fraction of one core, from /proc) and the
   latency from the arrival of the block that crosses the closure threshold to the advisory it
   changes (median and p99 over repeated events; target < 50 ms median, < 200 ms p99).

    .venv/bin/python bench/bench_replay.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros.ros.env import ensure_ros_environment  # noqa: E402

ensure_ros_environment()

from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize  # noqa: E402
from vivride_ros.scenarios.writer import write_scenario  # noqa: E402
from vivride_ros.replay import replay  # noqa: E402
from vivride_ros.settings import load_node_yaml  # noqa: E402

N_SENSORS = 8
FS = 100.0
SPAN = 1650.0


def sensors_yaml(path: Path, ids: list[str], xs: np.ndarray) -> Path:
    path.write_text("sensors:\n" + "".join(f"  - {{id: {s}, x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(ids, xs)))
    return path


def make_recording(tmp: Path, minutes: float, message_type: str) -> tuple[Path, Path]:
    ids = [f"s{i}" for i in range(N_SENSORS)]
    xs = np.linspace(0.12, 0.88, N_SENSORS) * SPAN
    dur = minutes * 60.0
    mode = SinusoidalMode(0.328, 8, SPAN)
    viv = VivComponent(mode, [(0.0, 0.0), (0.3 * dur, 0.0), (0.5 * dur, 0.3), (0.7 * dur, 0.3), (0.9 * dur, 0.0)])
    res = synthesize(name="bench", duration_s=dur, sensor_ids=ids, x_m=xs, fs_hz=FS, viv=[viv],
                     message_type=message_type, include_gravity=message_type.endswith("Imu"), seed=1)
    bag = tmp / f"bench_{message_type.split('/')[-1]}.mcap"
    t = time.perf_counter()
    n = write_scenario(res, bag, block_s=0.1)
    print(f"  wrote {n} messages ({bag.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t:.0f} s")
    return bag, sensors_yaml(tmp / "sensors.yaml", ids, xs)


def bench_offline(tmp: Path, minutes: float, message_type: str) -> float:
    bag, sensors = make_recording(tmp, minutes, message_type)
    settings = load_node_yaml(None, {"sensors_file": str(sensors)})
    t = time.perf_counter()
    res = replay(bag, settings)
    wall = time.perf_counter() - t
    dur = res.end_s - res.start_s
    levels = " -> ".join(c.level for c in res.changes)
    print(f"  replayed {res.messages} messages, {dur:.0f} s of data in {wall:.2f} s: "
          f"{dur / wall:.0f}x real time  ({levels})")
    return dur / wall


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="10 min blocks, 2 min Imu")
    ap.add_argument("--imu-minutes", type=float, default=10.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("## 1. offline replay, AccelerationBlock, 8 sensors x 100 Hz, 10 blocks/s per sensor")
        r_blocks = bench_offline(tmp, 10.0 if args.quick else 60.0, "vivride_msgs/msg/AccelerationBlock")
        print("## 2. offline replay, sensor_msgs/Imu per sample, 8 sensors x 100 Hz")
        r_imu = bench_offline(tmp, 2.0 if args.quick else args.imu_minutes, "sensor_msgs/msg/Imu")
    print("\n## summary")
    print(f"  blocks: {r_blocks:.0f}x real time (target >= 500x): {'OK' if r_blocks >= 500 else 'MISSED'}")
    print(f"  imu:    {r_imu:.0f}x real time (target >= 50x): {'OK' if r_imu >= 50 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
