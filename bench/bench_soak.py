"""The live node soaked in hostile input: 10 minutes of 1000 msg/s, every malformed class.

Three processes over DDS on loopback, as in the field: the node (wall clock, the shipped
parameters, a state file holding a SPEED_LIMIT), ``bench/soak_stream.py`` (four good 50 Hz
sensors carrying a 0.3 m lock-in, plus every class of malformed message to make up the rate),
and this script, which subscribes to the advisory and /diagnostics and samples the node's RSS
and CPU every 5 s.

Printed: messages sent; the advisory and diagnostics inter-arrival times (median, p99, max;
the advisory is due every advisory_period_s = 2 s, diagnostics with every update); the
advisory levels seen; the node's RSS at start, max and end and its CPU share; what /diagnostics
counted as refused. Targets: node alive and exiting 0, no gap over twice its period, RSS flat.

Run: ``.venv/bin/python bench/bench_soak.py [--duration 600] [--rate 1000]``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def _cpu_s(pid: int) -> float:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except OSError:
        return float("nan")


def _stats(times: list[float]) -> str:
    gaps = sorted(b - a for a, b in zip(times, times[1:]))
    if not gaps:
        return "no messages"
    p99 = gaps[min(len(gaps) - 1, int(0.99 * len(gaps)))]
    return (f"{len(times)} msgs, period median {statistics.median(gaps):.3f} s, p99 {p99:.3f} s, "
            f"max {gaps[-1]:.3f} s")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    args = ap.parse_args()

    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from vivride_msgs.msg import Advisory

    from vivride_ros.ros.node import ADVISORY_QOS, OUTPUT_QOS

    tmp = Path(tempfile.mkdtemp(prefix="vivride_soak_"))
    state = tmp / "state.json"
    state.write_text(json.dumps({"current": {"level": "SPEED_LIMIT", "min_speed_kmh": 40.0,
                                             "max_speed_kmh": 60.0, "reason": "restored",
                                             "vehicle_limits": []}, "since_s": 1.0}))
    vivride = str(Path(sys.executable).parent / "vivride")
    node = subprocess.Popen([vivride, "node", "--ros-args", "-p", f"state_file:={state}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    rclpy.init()
    me = rclpy.create_node("vivride_soak_probe")
    adv_t: list[float] = []
    levels: dict[str, int] = {}
    diag_t: list[float] = []
    last_diag: dict[str, dict[str, str]] = {}

    def on_adv(m: Advisory) -> None:
        adv_t.append(time.monotonic())
        levels[m.level_name] = levels.get(m.level_name, 0) + 1

    def on_diag(m: DiagnosticArray) -> None:
        diag_t.append(time.monotonic())
        for s in m.status:
            last_diag[s.name.rsplit("/", 1)[-1]] = {kv.key: kv.value for kv in s.values}

    me.create_subscription(Advisory, "vivride/advisory", on_adv, ADVISORY_QOS)
    me.create_subscription(DiagnosticArray, "/diagnostics", on_diag, OUTPUT_QOS)
    ex = SingleThreadedExecutor()
    ex.add_node(me)
    time.sleep(3.0)
    stream = subprocess.Popen([sys.executable, str(ROOT / "bench" / "soak_stream.py"), "--rate",
                               str(args.rate), "--duration", str(args.duration)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    rss: list[float] = []
    cpu0, t0 = _cpu_s(node.pid), time.monotonic()
    next_sample = t0
    while stream.poll() is None:
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() >= next_sample:
            rss.append(_rss_mb(node.pid))
            next_sample += 5.0
    wall = time.monotonic() - t0
    cpu = _cpu_s(node.pid) - cpu0
    s_out, s_err = stream.communicate()
    end = time.monotonic() + 3.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    alive = node.poll() is None
    node.send_signal(signal.SIGINT)
    try:
        log, _ = node.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        node.kill()
        log, _ = node.communicate()
    me.destroy_node()
    rclpy.shutdown()
    sent = json.loads(s_out.strip().splitlines()[-1]) if s_out.strip() else {"error": s_err[-500:]}
    print(f"soak: {wall:.0f} s at {args.rate:g} msg/s; sent {sent}")
    print(f"node alive at the end: {alive}; exit status {node.returncode}")
    print(f"advisory:    {_stats(adv_t)}; levels {levels}")
    print(f"diagnostics: {_stats(diag_t)}")
    finite = [r for r in rss if r == r]
    if finite:
        print(f"node RSS: start {finite[0]:.0f} MB, max {max(finite):.0f} MB, end {finite[-1]:.0f} MB; "
              f"CPU {100 * cpu / wall:.0f} % of one core")
    node_d = last_diag.get("node", {})
    print(f"refused (node status): decode_errors {node_d.get('decode_errors')}, stamp_rejected "
          f"{node_d.get('stamp_rejected')} from {node_d.get('stamp_rejected_ids')}")
    for sid in ("deck_1", "deck_2", "deck_3", "deck_4"):
        d = last_diag.get(sid, {})
        print(f"  {sid}: samples {d.get('samples')}, fs_hz {d.get('fs_hz')}, nan_dropped "
              f"{d.get('nan_dropped')}, rate_mismatch {d.get('rate_mismatch')}, late_dropped "
              f"{d.get('late_dropped')}")
    if "Traceback" in log:
        print(log[-3000:])
    return 0 if alive and node.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
