"""Dashboard benchmark (issue 12), measured in one run, with the page open in headless Chromium.

Part 1 — CPU: a `vivride node` gets 8 sensors x 100 Hz as AccelerationBlocks at 10 Hz each, in
real time, from this process (a VIV event grows through the thresholds, so advisories change); a
`vivride dashboard` watches the node with the page open. Printed: the dashboard's CPU use as a
fraction of one core (utime + stime from /proc over the run; target < 10 %), beside the node's.
The node runs with update_period_s = 1 s (default 5 s): five times the dashboard's default input.

Part 2 — 24 h of data: a second dashboard gets 24 h of VIV states (5 s updates, 17 280
messages, with VIV events and advisory changes) on /day and 1 h on /hour, as fast as it takes
them. Printed: rows held by the server and by the page (bounded and decimated) against the rows
sent; time to load and draw the page; event-loop long tasks while 10 new rows a second stream in;
and click-to-next-frame latency of a plot range button on the 24 h panel beside the 1 h panel
(ratio ~1 means the 24 h history costs the page nothing noticeable).

    .venv/bin/python bench/bench_dashboard.py [--seconds 240]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "tests" / "dashboard"))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

from vivride_ros.ros.env import ensure_ros_environment  # noqa: E402

ensure_ros_environment()

import rclpy  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from vivride_msgs.msg import AccelerationBlock, Advisory, VivMode, VivState  # noqa: E402

from bench_live import FS, N, SPAN, block_msg, cpu_s  # noqa: E402
from vivride_ros.ros.node import ADVISORY_QOS, OUTPUT_QOS  # noqa: E402
from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize  # noqa: E402

VIVRIDE = str(ROOT / ".venv" / "bin" / "vivride")


def start_dashboard(*args: str) -> tuple[subprocess.Popen, str]:
    p = subprocess.Popen([VIVRIDE, "dashboard", "--port", "0", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.DEVNULL, text=True)
    line = p.stdout.readline()
    return p, line[line.index("http://"):].split()[0]


def spin_for(node: object, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def part_cpu(me: object, browser: object, seconds: float) -> None:
    ids = [f"s{i}" for i in range(N)]
    xs = np.linspace(0.12, 0.88, N) * SPAN
    viv = VivComponent(SinusoidalMode(0.328, 8, SPAN),
                       [(0, 0.0), (0.3 * seconds, 0.0), (0.75 * seconds, 0.3), (seconds, 0.3)])
    res = synthesize(name="bench", duration_s=seconds, sensor_ids=ids, x_m=xs, fs_hz=FS, viv=[viv], seed=3)
    tmp = Path(tempfile.mkdtemp())
    sensors = tmp / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(f"  - {{id: {s}, x_m: {x:.2f}, axes: [z]}}\n" for s, x in zip(ids, xs)))
    node = subprocess.Popen([VIVRIDE, "node", "--ros-args", "-p", "update_period_s:=1.0",
                             "-p", f"sensors_file:={sensors}", "-p", f"state_file:={tmp / 'state.json'}"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    dash, url = start_dashboard()
    page = browser.new_page()
    page.goto(url)
    pub = me.create_publisher(AccelerationBlock, "vivride/acceleration", qos_profile_sensor_data)
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(me, timeout_sec=0.1)
    per = int(FS / 10)
    t_wall0 = time.time()
    start = time.monotonic()
    cpu_d0, cpu_n0 = cpu_s(dash.pid), cpu_s(node.pid)
    for b, i0 in enumerate(range(0, res.t_s.size - per + 1, per)):
        due = start + res.t_s[i0 + per - 1]
        while (wait := due - time.monotonic()) > 0:
            rclpy.spin_once(me, timeout_sec=min(wait, 0.05))
        for j, sid in enumerate(ids):
            pub.publish(block_msg(sid, t_wall0 + res.t_s[i0], b, res.accel_ms2[i0:i0 + per, j]))
    wall = time.monotonic() - start
    cpu_d, cpu_n = cpu_s(dash.pid) - cpu_d0, cpu_s(node.pid) - cpu_n0
    levels = [e["level"] for e in page.evaluate("window.vivride.levelLog") if e["level"]]
    rows = page.evaluate("(window.vivride.histories['/'] || {rows: []}).rows.length")
    page.close()
    for p in (dash, node):
        p.send_signal(2)
        p.wait(timeout=20)
    print(f"\n## dashboard CPU: 8 sensors x 100 Hz into the node, page open, {wall:.0f} s")
    print(f"  dashboard: {cpu_d / wall * 100:.1f} % of one core (target < 10 %)")
    print(f"  node:      {cpu_n / wall * 100:.1f} % of one core (same run; ratio dashboard/node "
          f"{cpu_d / max(cpu_n, 1e-9):.2f})")
    print(f"  page: levels shown {levels}, {rows} trend rows")


def _state(t: float, amp: float, f: float) -> VivState:
    s = VivState()
    s.header.stamp.sec, s.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
    s.bridge, s.is_viv, s.dominant_index, s.window_s, s.sensors_ok = "day", amp > 0.03, 0, 90.0, 8
    s.modes = [VivMode(track_id=1, state=2 if amp > 0.03 else 0, frequency_hz=f, amplitude_m=amp,
                       amplitude_std_m=0.003, bridge_mode_index=7),
               VivMode(track_id=2, state=0, frequency_hz=0.121, amplitude_m=0.01, amplitude_std_m=0.001,
                       bridge_mode_index=2)]
    return s


def _advisory(t: float, level: int, bridge: str) -> Advisory:
    a = Advisory()
    a.header.stamp.sec = int(t)
    a.bridge, a.level, a.level_name = bridge, level, ["NORMAL", "SPEED_LIMIT", "CLOSURE"][level]
    a.min_speed_kmh, a.max_speed_kmh = ((40.0, 80.0), (55.0, 80.0), (math.nan, math.nan))[level]
    a.reason, a.since.sec = f"synthetic level {level}", int(t)
    a.frequency_hz, a.amplitude_m, a.closure_amplitude_m = 0.328, 0.1, 0.122
    return a


def feed(me: object, ns: str, hours: float, t0: float, pace_per_s: float = 800.0) -> int:
    """`hours` of 5 s VIV states (a VIV event every 3 h) and the advisory changes, paced."""
    bridge = ns.strip("/")
    pub_s = me.create_publisher(VivState, f"{ns}/vivride/viv_state", OUTPUT_QOS)
    pub_a = me.create_publisher(Advisory, f"{ns}/vivride/advisory", ADVISORY_QOS)
    deadline = time.monotonic() + 20
    while (pub_s.get_subscription_count() == 0 or pub_a.get_subscription_count() == 0) and time.monotonic() < deadline:
        rclpy.spin_once(me, timeout_sec=0.1)
    n = int(hours * 3600 / 5)
    level = -1
    start = time.monotonic()
    for k in range(n):
        t = t0 + 5.0 * k
        phase = (t - t0) % 10800.0
        amp = 0.3 * math.sin(math.pi * phase / 3600.0) if phase < 3600 else 0.01
        lv = 2 if amp > 0.2 else 1 if amp > 0.1 else 0
        if lv != level:
            pub_a.publish(_advisory(t, lv, bridge))
            level = lv
        s = _state(t, max(amp, 0.01), 0.328 + 0.002 * math.sin(k / 50))
        s.bridge = bridge
        pub_s.publish(s)
        while time.monotonic() < start + (k + 1) / pace_per_s:
            rclpy.spin_once(me, timeout_sec=0.0005)
    return n


def part_day(me: object, browser: object) -> None:
    from _browser import wait_for

    dash, url = start_dashboard("--ns", "/day", "/hour")
    t0 = 1_767_225_600.0
    time.sleep(2.0)
    sent_day = feed(me, "/day", 24.0, t0)
    sent_hour = feed(me, "/hour", 1.0, t0 + 23 * 3600)
    spin_for(me, 2.0)
    with urllib.request.urlopen(url + "api/state", timeout=10) as r:
        state = json.loads(r.read())
    held = {b["ns"]: b["history"] for b in state["bridges"]}
    page = browser.new_page()
    page.add_init_script("""window.__long = []; new PerformanceObserver(l => { for (const e of l.getEntries())
        window.__long.push(e.duration); }).observe({entryTypes: ['longtask']});""")
    t_open = time.monotonic()
    page.goto(url)
    wait_for(page, "window.vivride.plots['/day'] && window.vivride.plots['/hour']", 60)
    load_s = time.monotonic() - t_open
    page_rows = page.evaluate("({day: window.vivride.histories['/day'].rows.length, hour: window.vivride.histories['/hour'].rows.length})")
    page.evaluate("window.__long = []")
    # 20 s of live rows at 10 per second into /day while clicking range buttons on both panels.
    pub_s = me.create_publisher(VivState, "/day/vivride/viv_state", OUTPUT_QOS)
    spin_for(me, 1.0)
    click = """async (sel) => { const b = document.querySelector(sel); const t0 = performance.now(); b.click();
        await new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r))); return performance.now() - t0; }"""
    lat: dict[str, list[float]] = {"/day": [], "/hour": []}
    t_last = t0 + 24 * 3600.0
    end = time.monotonic() + 20.0
    k = 0
    while time.monotonic() < end:
        for _ in range(2):
            k += 1
            s = _state(t_last + 5.0 * k, 0.05, 0.328)
            s.bridge = "day"
            pub_s.publish(s)
        rclpy.spin_once(me, timeout_sec=0.05)
        for ns in ("/day", "/hour"):
            button = ["1 h", "24 h"][k % 4 // 2]
            sel = f'.panel[data-ns="{ns}"] .trend-head button[data-range="{ 3600 if button == "1 h" else 86400}"]'
            lat[ns].append(page.evaluate(click, sel))
        time.sleep(0.1)
    long_tasks = page.evaluate("window.__long")
    page_rows_after = page.evaluate("window.vivride.histories['/day'].rows.length")
    page.close()
    dash.send_signal(2)
    dash.wait(timeout=20)
    d, h = lat["/day"], lat["/hour"]
    print("\n## 24 h of data (5 s updates) on the page")
    print(f"  sent: /day {sent_day} states, /hour {sent_hour}; held by the server: /day {held['/day']['rows']} rows "
          f"(bound {held['/day']['max_rows']}, {held['/day']['seq']} received), /hour {held['/hour']['rows']} rows")
    print(f"  held by the page: /day {page_rows['day']} rows at load, {page_rows_after} after 20 s of live rows; "
          f"/hour {page_rows['hour']}")
    print(f"  page load to both plots drawn: {load_s:.2f} s")
    print(f"  long tasks (> 50 ms) while streaming and clicking: {len(long_tasks)}, "
          f"max {max(long_tasks) if long_tasks else 0:.0f} ms")
    print(f"  click -> next frame, range button: 24 h panel median {statistics.median(d):.1f} ms (max {max(d):.1f}), "
          f"1 h panel median {statistics.median(h):.1f} ms (max {max(h):.1f}); ratio 24 h / 1 h "
          f"{statistics.median(d) / statistics.median(h):.2f}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=240.0)
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from _browser import chromium

    rclpy.init()
    me = rclpy.create_node("vivride_bench_dashboard")
    try:
        with chromium() as browser:
            part_cpu(me, browser, args.seconds)
            part_day(me, browser)
    finally:
        me.destroy_node()
        rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
