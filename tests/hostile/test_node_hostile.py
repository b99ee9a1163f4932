"""The live node under hostile input, over DDS in separate processes (issue 13, items 1, 4, 5,
9 and the soak): nothing kills it, silences it or stops its data-driven updates, and everything
refused is counted and named on /diagnostics."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

import craft
from conftest import ROOT, stop, vivride_cmd

SENSORS = {"deck_1": 330.0, "deck_2": 825.0, "deck_3": 1155.0, "deck_4": 1361.25}


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(vivride_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


_stop = stop


class _Probe:
    """An rclpy node in this process: publishes raw bytes, records what the node says."""

    def __init__(self, ctx: Any, n_pub_depth: int = 2000) -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSDurabilityPolicy, QoSHistoryPolicy, QoSProfile, QoSReliabilityPolicy
        from sensor_msgs.msg import Imu
        from vivride_msgs.msg import AccelerationBlock, Advisory

        from vivride_ros.ros.node import ADVISORY_QOS, OUTPUT_QOS

        self.node = rclpy.create_node("hostile_probe", context=ctx)
        qos = QoSProfile(history=QoSHistoryPolicy.KEEP_LAST, depth=n_pub_depth,
                         reliability=QoSReliabilityPolicy.BEST_EFFORT,
                         durability=QoSDurabilityPolicy.VOLATILE)
        self.block = self.node.create_publisher(AccelerationBlock, "vivride/acceleration", qos)
        self.imu = self.node.create_publisher(Imu, "vivride/imu", qos)
        self.diags: list[tuple[float, dict[str, tuple[int, str, dict[str, str]]]]] = []
        self.advisories: list[tuple[float, Any]] = []
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, OUTPUT_QOS)
        self.node.create_subscription(Advisory, "vivride/advisory",
                                      lambda m: self.advisories.append((time.time(), m)),
                                      ADVISORY_QOS)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)

    def _on_diag(self, m: Any) -> None:
        self.diags.append((time.time(), {s.name.rsplit("/", 1)[-1] if "/sensor/" not in s.name
                                         else s.name.rsplit("/", 1)[-1]:
                                         (s.level[0], s.message, {kv.key: kv.value for kv in s.values})
                                         for s in m.status}))

    def wait_for_node(self, timeout: float = 30.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and (self.block.get_subscription_count() == 0
                                               or self.imu.get_subscription_count() == 0):
            self.ex.spin_once(timeout_sec=0.1)
        assert self.block.get_subscription_count(), "the node never subscribed"
        self.spin(1.5)  # matching is seen here before the node's side has matched us

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()


def _good(sid: str, t_s: float, k: int) -> bytes:
    return craft.block_cdr(sid, int(t_s * 1e9), 50.0, [0.001 * ((k + i) % 5) for i in range(25)],
                           sequence=k)


@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory: pytest.TempPathFactory, ros_env: None) -> dict[str, Any]:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    tmp = tmp_path_factory.mktemp("hostile")
    state = tmp / "state.json"
    state.write_text('{"current":"CLOSURE"}')  # readable part: CLOSURE; the schema: invalid
    node = _start("node", "--ros-args", "-p", "update_period_s:=1.0", "-p", f"state_file:={state}")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    probe = _Probe(ctx)
    out: dict[str, Any] = {"state": state, "tmp": tmp}
    try:
        probe.wait_for_node()
        wall0 = time.time()
        # 1. blocks at 1e9 Hz from a configured sensor that has not sent data yet
        for _ in range(3):
            probe.block.publish(craft.block_cdr("deck_2", int(wall0 * 1e9), 1e9, [0.0] * 100))
        k = 0
        for phase in ("before", "after"):
            if phase == "after":
                out["injected_at"] = time.time()
                # 5. one block stamped 30 days ahead, from an unknown and from a known sensor
                future = int((time.time() + 30 * 86400) * 1e9)
                probe.block.publish(craft.block_cdr("ghost", future, 50.0, [0.0] * 25))
                probe.block.publish(craft.block_cdr("deck_3", future, 50.0, [0.0] * 25))
                # malformed bytes: counted, not dropped unseen by rmw
                probe.block.publish(b"\x00\x01\x00\x00" + b"\x01" * 8)
                probe.imu.publish(b"\x00\x01\x00\x00" + b"\x00" * 8)
                probe.block.publish(craft.block_cdr("deck_1", int(time.time() * 1e9), 50.0,
                                                    [0.1] * 25, axes=()))
            for _ in range(9):  # 4.5 s of data per phase, in real time
                t = time.time()
                for sid in SENSORS:
                    probe.block.publish(_good(sid, t - 0.5, k))
                k += 1
                probe.spin(0.5)
        probe.spin(2.0)
        out["alive"] = node.poll() is None
    finally:
        probe.close()
        rclpy.shutdown(context=ctx)
        out["log"] = _stop(node)
    out["rc"] = node.returncode
    out["diags"] = probe.diags
    out["advisories"] = probe.advisories
    return out


def test_hostile_messages_do_not_kill_the_node(hostile_run: dict[str, Any]) -> None:
    assert hostile_run["alive"] and hostile_run["rc"] == 0, hostile_run["log"][-3000:]


def test_data_driven_updates_go_on_after_a_future_stamped_block(hostile_run: dict[str, Any]
                                                               ) -> None:
    t_inj = hostile_run["injected_at"]
    after = [d for t, d in hostile_run["diags"] if t > t_inj + 0.5]
    data_steps = [d for d in after if d["node"][2]["clock_steps"] == "0"]
    # one update per second of data: 4.5 s of data after the injection
    assert len(data_steps) >= 3, [d["node"][1] for d in after]
    assert all("no input data" not in d["node"][1] for d in data_steps)
    node = after[-1]["node"]
    # the known sensor's future block is refused by its stamp; the unknown one is refused as
    # not configured (counted on the estimator's status) before its stamp is judged
    assert int(node[2]["stamp_rejected"]) >= 1
    assert "deck_3" in node[2]["stamp_rejected_ids"].split(",")
    assert node[0] == 1 and "stamped outside the plausible window" in node[1]


def test_malformed_messages_are_counted_live(hostile_run: dict[str, Any]) -> None:
    last = hostile_run["diags"][-1][1]
    assert int(last["node"][2]["decode_errors"]) == 3, last["estimator"][1]  # the 12-byte block, the 12-byte Imu,
    assert "do not decode" in last["estimator"][1]     # and the block without axis names
    d2 = last["deck_2"][2]
    assert int(d2["rate_mismatch"]) == 3 and d2["fs_hz"] == "50" and int(d2["samples"]) > 0, d2


def test_a_corrupt_state_file_starts_the_node_with_its_salvaged_level(hostile_run: dict[str, Any]
                                                                       ) -> None:
    state = hostile_run["state"]
    moved = sorted(Path(hostile_run["tmp"]).glob("state.json.corrupt-*"))
    assert len(moved) == 1 and moved[0].read_text() == '{"current":"CLOSURE"}'
    levels = {m.level_name for _, m in hostile_run["advisories"]}
    assert levels == {"CLOSURE"}, levels  # the most restrictive level the file supports
    assert all(m.stale_data for _, m in hostile_run["advisories"])
    assert "invalid" in hostile_run["log"] and "corrupt-" in hostile_run["log"]
    last = hostile_run["diags"][-1][1]["node"]
    assert "state file was invalid" in last[1]
    assert not state.exists() or json.loads(state.read_text())  # rewritten strictly if at all


def test_64_sensors_blocks_arriving_together_are_all_kept(tmp_path: Path, ros_env: None) -> None:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    sensors = tmp_path / "sensors64.yaml"
    sensors.write_text("sensors:\n" + "".join(
        f"  - {{id: s{i:02d}, x_m: {10.0 + 25.0 * i}, axes: [z], fs_hz: 50.0}}\n" for i in range(64)))
    node = _start("node", "--ros-args", "-p", f"sensors_file:={sensors}", "-p", "update_period_s:=1.0")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    probe = _Probe(ctx)
    bursts = 10
    try:
        probe.wait_for_node()
        t0 = time.time() - bursts * 0.5
        for b in range(bursts):
            for i in range(64):  # 64 sensors' blocks at once, as a DAQ delivers them
                probe.block.publish(_good(f"s{i:02d}", t0 + 0.5 * b, b))
            probe.spin(0.5)
        probe.spin(4.0)  # the clock-driven update after the data stops counts the last burst
    finally:
        probe.close()
        rclpy.shutdown(context=ctx)
        log = _stop(node)
    last = probe.diags[-1][1]
    samples = [int(last[f"s{i:02d}"][2]["samples"]) for i in range(64)]
    assert min(samples) > 0, log[-2000:]  # every sensor usable (51 of 64 were)
    assert sum(samples) >= 0.99 * 64 * bursts * 25, (sum(samples), samples)
    assert last["node"][2]["sensor_queue_depth"] == "1024"


def test_a_short_soak_of_every_malformed_class_keeps_the_node_on_time(tmp_path: Path,
                                                                      ros_env: None) -> None:
    """20 s of 1000 msg/s, every class of bench/soak_stream.py; the 10 min run is
    bench/bench_soak.py. Checked here: alive, and advisories and diagnostics throughout."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    state = tmp_path / "state.json"
    state.write_text(json.dumps({"current": {"level": "SPEED_LIMIT", "min_speed_kmh": 40.0,
                                             "max_speed_kmh": 60.0, "reason": "restored",
                                             "vehicle_limits": []}, "since_s": 1.0}))
    node = _start("node", "--ros-args", "-p", f"state_file:={state}", "-p", "update_period_s:=1.0")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    probe = _Probe(ctx)
    stream = None
    try:
        probe.wait_for_node()
        t_start = time.time()
        stream = subprocess.Popen([sys.executable, str(ROOT / "bench" / "soak_stream.py"),
                                   "--rate", "1000", "--duration", "20"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        while stream.poll() is None and time.time() - t_start < 90:
            probe.spin(0.2)
        t_end = time.time()
        s_out, s_err = stream.communicate(timeout=30)
        probe.spin(1.0)
        alive = node.poll() is None
    finally:
        if stream is not None and stream.poll() is None:
            stream.kill()
        probe.close()
        rclpy.shutdown(context=ctx)
        log = _stop(node)
    assert stream.returncode == 0, s_err[-2000:]
    sent = json.loads(s_out.strip().splitlines()[-1])
    assert sent["good"] + sent["malformed"] >= 12_000
    assert alive and node.returncode == 0, log[-3000:]
    # every 5 s window of the run holds advisories and diagnostics (none went silent)
    for a in range(int(t_start) + 2, int(t_end) - 5, 5):
        assert any(a <= t < a + 5 for t, _ in probe.advisories), (a, log[-2000:])
        assert any(a <= t < a + 5 for t, _ in probe.diags), a
    last = probe.diags[-1][1]
    assert int(last["node"][2]["decode_errors"]) > 1000
    assert int(last["node"][2]["stamp_rejected"]) > 100
    assert all(int(last[s][2]["samples"]) > 0 for s in SENSORS)


def test_a_full_disk_leaves_no_temporary_state_file(tmp_path: Path) -> None:
    """The node runs with RLIMIT_FSIZE below the state file's size (EFBIG on write, as a full
    disk gives ENOSPC); stopping it persists the state: the write fails and is logged, the old
    state stays, and no 0-byte temporary file is left (the old node left one per write)."""
    import resource

    state = tmp_path / "state.json"
    state.write_text(json.dumps({"current": {"level": "CLOSURE", "min_speed_kmh": math.nan,
                                             "max_speed_kmh": math.nan, "reason": "x" * 200},
                                 "since_s": 5.0}))  # NaN as the old node wrote it
    before = state.read_text()

    def small_files() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (64, 64))

    node = subprocess.Popen(vivride_cmd("node", "--ros-args", "-p", f"state_file:={state}"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=small_files)
    time.sleep(5.0)
    log = _stop(node)
    assert node.returncode == 0, log[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.json"], log[-2000:]
    assert state.read_text() == before
    assert "cannot write" in log
