"""Live benchmark of the node over DDS (issue 6), measured in one run:

A publisher (this process) sends 8 sensors x 100 Hz as AccelerationBlocks at 10 Hz each, in real
time with wall-clock stamps, to a `vivride node` process; a VIV event grows through the
thresholds so the advisory changes. Printed:

* the node's CPU use as a fraction of one core (utime + stime from /proc over the run; target
  < 10 % with the safety step);
* latency from sending the block that completes a step to receiving the VivState that step
  publishes (every full update, and every safety step that re-estimated a component near a
  limit; the advisory is published in the same callback), and to receiving each changed
  Advisory: median and p99 (targets < 50 ms median, < 200 ms p99).

The node runs with its defaults: a full update every 5 s and the safety step every 1 s
(`--update-period`, `--safety-period` to change them).

    .venv/bin/python bench/bench_live.py [--seconds 240]
"""

from __future__ import annotations

import argparse
import os
import subprocess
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

import rclpy  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from vivride_msgs.msg import AccelerationBlock, Advisory, VivState  # noqa: E402

from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize  # noqa: E402
from vivride_ros.ros.node import ADVISORY_QOS, OUTPUT_QOS  # noqa: E402

N, FS, SPAN = 8, 100.0, 1650.0


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def block_msg(sensor_id: str, t0_s: float, sequence: int, samples: np.ndarray) -> AccelerationBlock:
    """One z-axis AccelerationBlock at FS stamped ``t0_s`` (wall-clock seconds)."""
    m = AccelerationBlock()
    m.header.frame_id = sensor_id
    m.header.stamp.sec = int(t0_s)
    m.header.stamp.nanosec = int(round((t0_s - int(t0_s)) * 1e9)) % 1_000_000_000
    m.sample_rate_hz = FS
    m.sequence = sequence
    m.axis_names = ["z"]
    m.samples = samples.tolist()
    return m


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=240.0)
    ap.add_argument("--update-period", type=float, default=5.0)
    ap.add_argument("--safety-period", type=float, default=1.0)
    args = ap.parse_args()
    dur = args.seconds
    ids = [f"s{i}" for i in range(N)]
    xs = np.linspace(0.12, 0.88, N) * SPAN
    viv = VivComponent(SinusoidalMode(0.328, 8, SPAN), [(0, 0.0), (0.3 * dur, 0.0), (0.75 * dur, 0.3), (dur, 0.3)])
    res = synthesize(name="live", duration_s=dur, sensor_ids=ids, x_m=xs, fs_hz=FS, viv=[viv], seed=3)
    tmp = Path(tempfile.mkdtemp())
    sensors = tmp / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(f"  - {{id: {s}, x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(ids, xs)))
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    node = subprocess.Popen([str(ROOT / ".venv/bin/vivride"), "node", "--ros-args",
                             "-p", f"update_period_s:={args.update_period}",
                             "-p", f"safety_period_s:={args.safety_period}",
                             "-p", f"sensors_file:={sensors}"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rclpy.init()
    me = rclpy.create_node("vivride_bench_live")
    pub = me.create_publisher(AccelerationBlock, "vivride/acceleration", qos_profile_sensor_data)
    sent: dict[int, float] = {}  # block end time (ns) -> send wall time
    ends: list[int] = []
    lat_state: list[float] = []
    seen: set[int] = set()
    done = False  # after the last block only the clock-driven staleness steps publish
    lat_adv: list[tuple[str, float]] = []

    def on_state(msg: VivState) -> None:
        key = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        # Only the first VivState for a block's data time: the one its arrival triggered (a
        # later one with the same stamp is the clock-driven staleness step after data stopped).
        if key in sent and key not in seen and not done:
            seen.add(key)
            lat_state.append(time.monotonic() - sent[key])

    def on_adv(msg: Advisory) -> None:
        t = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        i = int(np.searchsorted(ends, t))
        if i < len(ends) and ends[i] in sent and not any(x[0] == f"{t}" for x in lat_adv):
            lat_adv.append((f"{t}", time.monotonic() - sent[ends[i]]))
            print(f"  advisory {msg.level_name} {msg.reason[:70]}", flush=True)

    me.create_subscription(VivState, "vivride/viv_state", on_state, OUTPUT_QOS)
    me.create_subscription(Advisory, "vivride/advisory", on_adv, ADVISORY_QOS)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(me, timeout_sec=0.1)
    if pub.get_subscription_count() == 0:
        print("node did not come up:", node.stderr.read().decode()[-2000:] if node.poll() is not None else "")
        return 1
    per = int(FS / 10)
    t_wall0 = time.time()
    start = time.monotonic()
    cpu0 = cpu_s(node.pid)
    for b, i0 in enumerate(range(0, res.t_s.size - per + 1, per)):
        due = start + res.t_s[i0 + per - 1]
        while True:
            wait = due - time.monotonic()
            if wait <= 0:
                break
            rclpy.spin_once(me, timeout_sec=min(wait, 0.05))
        end_ns = int(round((t_wall0 + res.t_s[i0 + per - 1]) * 1e9))
        for j, sid in enumerate(ids):
            m = block_msg(sid, t_wall0 + res.t_s[i0], b, res.accel_ms2[i0:i0 + per, j])
            if j == N - 1:
                sent[end_ns] = time.monotonic()
                ends.append(end_ns)
            pub.publish(m)
    wall = time.monotonic() - start
    cpu = cpu_s(node.pid) - cpu0
    end = time.monotonic() + 0.5  # let the last data-driven update arrive
    while time.monotonic() < end:
        rclpy.spin_once(me, timeout_sec=0.05)
    done = True
    end = time.monotonic() + 3
    while time.monotonic() < end:
        rclpy.spin_once(me, timeout_sec=0.05)
    node.send_signal(2)
    node.wait(timeout=20)
    me.destroy_node()
    rclpy.shutdown()
    ls = np.array(lat_state) * 1000
    la = np.array([x for _, x in lat_adv]) * 1000
    print(f"\n## live: 8 sensors x 100 Hz, 10 blocks/s each, {wall:.0f} s, update every "
          f"{args.update_period:g} s, safety step every {args.safety_period:g} s")
    print(f"  node CPU: {cpu / wall * 100:.1f} % of one core (target < 10 %)")
    if ls.size:
        print(f"  block -> VivState latency over {ls.size} updates: median {np.median(ls):.1f} ms, "
              f"p99 {np.percentile(ls, 99):.1f} ms, max {ls.max():.1f} ms (targets 50 / 200 ms)")
    if la.size:
        print(f"  block -> changed Advisory latency over {la.size} changes: median {np.median(la):.1f} ms, "
              f"max {la.max():.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
