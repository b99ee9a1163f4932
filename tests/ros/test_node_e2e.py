"""The live node end to end over DDS in separate processes on loopback: player -> node -> subscriber.

The recording is played at 40x with /clock and the node runs on sim time, so a 23 min event takes
about 35 s; that run (tests/_lockin_live.py) is the one tests/dashboard/test_browser.py watches in
a browser when both files run in one session. Oracle for the advisory sequence: the truth
sidecar (via the offline replay test) and the offline replay itself — live and offline must give
the same sequence of levels.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest

from _lockin_live import BAG
from conftest import run, vivride_cmd
from vivride_ros.bag.mcap_io import read_messages
from vivride_ros.replay import replay
from vivride_ros.settings import load_node_yaml


def _collapse(levels: list[str]) -> list[str]:
    return [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(vivride_cmd(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop(p: subprocess.Popen[str], sig: int = signal.SIGINT, timeout: float = 20) -> tuple[str, str]:
    if p.poll() is None:
        p.send_signal(sig)
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        return p.communicate(timeout=10)


def _wait_for_line(p: subprocess.Popen[str], timeout: float) -> str:
    """First stdout line of ``p`` within ``timeout`` s (the process keeps running)."""
    import selectors

    sel = selectors.DefaultSelector()
    assert p.stdout is not None
    sel.register(p.stdout, selectors.EVENT_READ)
    if sel.select(timeout):
        return p.stdout.readline()
    return ""


@pytest.fixture(scope="module")
def live_run(lockin_live) -> dict:  # noqa: ANN001
    """The session's live run of BAG (tests/_lockin_live.py: the node namespaced as one bridge of
    several, the sensor stack on a global topic, its input log on; a watch from the start, and a
    late subscriber after the play); shared with tests/dashboard/test_browser.py."""
    return lockin_live.get()


@pytest.fixture(scope="module")
def input_replay(live_run: dict):  # noqa: ANN201
    """The offline replay of what the node received (its input log), run once."""
    return replay(live_run["node_input"], load_node_yaml())


def test_expected_advisory_sequence_arrives_and_matches_offline_replay(live_run: dict,
                                                                       input_replay) -> None:
    live = _collapse([m["level"] for m in live_run["watch"]])
    offline = _collapse([c.level for c in replay(BAG, load_node_yaml()).changes])
    assert offline == ["NORMAL", "SPEED_LIMIT", "CLOSURE", "SPEED_LIMIT", "NORMAL"]
    # What the node received (its input log) replays to what it published, whatever best effort
    # dropped; when it received every message, that is the recording's own sequence.
    assert live == _collapse([c.level for c in input_replay.changes]), live_run["node_err"][-2000:]
    sent = sum(1 for _ in read_messages(BAG, topics=["/vivride/acceleration"]))
    received = sum(1 for _ in read_messages(live_run["node_input"]))
    assert received >= 0.99 * sent, (received, sent)
    if received == sent:
        assert live == offline, live_run["node_err"][-2000:]
    assert all(m["bridge"] == "paper suspension bridge" for m in live_run["watch"])


def test_watch_json_gives_the_advisories_as_replay_json_does(live_run: dict, input_replay) -> None:
    """The same keys mean the same in both (issue 23: watch gave amplitude_m 0.0 for NORMAL
    where replay gives null). Oracle: `vivride replay --json` of what the node received."""
    keys = ("level", "min_speed_kmh", "max_speed_kmh", "frequency_hz", "amplitude_m", "reason")
    offline = [{k: c.to_json()[k] for k in keys} for c in input_replay.changes]
    live = [{k: m[k] for k in keys} for m in live_run["watch"] if not m["stale_data"]]
    live = [m for i, m in enumerate(live)  # the changes of level and band, as replay lists them
            if i == 0 or [m[k] for k in keys[:3]] != [live[i - 1][k] for k in keys[:3]]]
    assert live == offline, live_run["node_err"][-2000:]
    assert any(m["level"] == "NORMAL" and m["amplitude_m"] is None for m in live)


def test_late_subscriber_gets_the_current_advisory_at_once(live_run: dict) -> None:
    late = live_run["late"]
    assert late.returncode == 0, late.stderr
    (msg,) = [json.loads(x) for x in late.stdout.splitlines()]
    assert msg["level"] == "NORMAL"
    assert live_run["late_s"] < 15  # discovery (~1-2 s) + start-up, not the 2 s republish period


def test_node_stops_cleanly_and_persists_its_advisory(live_run: dict) -> None:
    assert live_run["node_rc"] == 0, live_run["node_err"][-2000:]

    def strict(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    state = json.loads(Path(live_run["state"]).read_text(), parse_constant=strict)  # no NaN
    assert state["current"]["level"] == "NORMAL"
    assert sorted(p.name for p in Path(live_run["state"]).parent.iterdir()) == ["advisory_state.json"]


def test_restarted_node_publishes_its_last_advisory_at_once(tmp_path: Path) -> None:
    state = tmp_path / "state.json"
    state.write_text(json.dumps({"current": {"level": "CLOSURE", "min_speed_kmh": float("nan"),
                                             "max_speed_kmh": float("nan"), "reason": "VIV 0.328 Hz, 0.30 m",
                                             "frequency_hz": 0.328, "amplitude_m": 0.3,
                                             "closure_amplitude_m": 0.122, "vehicle_limits": []},
                                 "since_s": 100.0}))
    node = _start("node", "--ros-args", "-p", f"state_file:={state}")
    try:
        late = run(vivride_cmd("watch", "--json", "--count", "1", "--duration", "20"), timeout=40)
    finally:
        _stop(node)
    assert late.returncode == 0, late.stderr
    (msg,) = [json.loads(x) for x in late.stdout.splitlines()]
    assert msg["level"] == "CLOSURE" and msg["stale_data"] is True  # held, not yet confirmed


@pytest.mark.beside  # (judges nothing against the wall clock)
@pytest.mark.parametrize(("param", "value"), [("ovtv_limit", "-1.0"), ("comfort_method", "magic"),
                                               ("sensors_file", "/nonexistent/sensors.yaml"),
                                               ("vehicles", "[sedan, hovercraft]")])
def test_bad_parameters_stop_the_node_with_a_message_naming_them(param: str, value: str) -> None:
    res = run(vivride_cmd("node", "--ros-args", "-p", f"{param}:={value}"), timeout=60)
    assert res.returncode == 2
    text = res.stdout + res.stderr
    assert "refusing to start" in text and (param in text or "hovercraft" in text), text
    assert "Traceback" not in text


@pytest.mark.beside  # (judges nothing against the wall clock)
def test_node_lists_its_parameters() -> None:
    res = run(vivride_cmd("node", "--list-parameters"), timeout=60)
    assert res.returncode == 0
    assert "ovtv_limit = 0.315 [0.01..5]" in res.stdout and "estimator.window_s" in res.stdout


def test_bad_input_is_reported_on_diagnostics_and_the_node_keeps_running(ros_context) -> None:
    import math

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from vivride_msgs.msg import AccelerationBlock, VivState

    from vivride_ros.ros.node import OUTPUT_QOS

    node = _start("node", "--ros-args", "-p", "update_period_s:=1.0")
    me = rclpy.create_node("bad_input_probe", context=ros_context)
    statuses: dict[str, tuple[int, str, dict]] = {}
    states: list[VivState] = []
    me.create_subscription(DiagnosticArray, "/diagnostics", lambda m: statuses.update(
        {s.name: (s.level[0], s.message, {kv.key: kv.value for kv in s.values}) for s in m.status}), OUTPUT_QOS)
    me.create_subscription(VivState, "vivride/viv_state", states.append, OUTPUT_QOS)
    pub = me.create_publisher(AccelerationBlock, "vivride/acceleration", qos_profile_sensor_data)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(me)
    try:
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)

        def block(sid: str, t0: float, fs: float, samples: list[float]) -> AccelerationBlock:
            m = AccelerationBlock()
            m.header.frame_id = sid
            m.header.stamp.sec = int(t0)
            m.header.stamp.nanosec = int((t0 % 1) * 1e9)
            m.sample_rate_hz = fs
            m.axis_names = ["z"]
            m.samples = samples
            return m

        t0 = time.time() - 20.0  # stamps near the node's (wall) clock: it refuses implausible ones
        for k in range(40):  # 20 s of data time, sent quickly; bad blocks mixed in
            t = t0 + 0.5 * k
            pub.publish(block("deck_1", t, 50.0, [0.001 * math.sin(k + i) for i in range(25)]))
            if k % 4 == 0:
                pub.publish(block("ghost", t, 50.0, [0.0] * 25))                  # unknown sensor
                pub.publish(block("deck_2", t, 50.0, [math.nan] * 25))           # NaN samples
                pub.publish(block("deck_3", t, 0.0, [0.0] * 25))                 # zero sample rate
                pub.publish(block("deck_1", t - 30.0, 50.0, [0.0] * 25))         # time backwards
            end = time.monotonic() + 0.05
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.01)

        def reported() -> bool:  # every class of bad input counted on /diagnostics, states on
            def counts(suffix: str) -> dict:
                return next((v[2] for k, v in statuses.items() if k.endswith(suffix)), {})
            d1, d2, d3 = counts("/sensor/deck_1"), counts("/sensor/deck_2"), counts("/sensor/deck_3")
            return (len(states) >= 10 and int(d2.get("nan_dropped", 0)) > 0
                    and int(d3.get("rate_mismatch", 0)) > 0
                    and int(d1.get("late_dropped", 0)) + int(d1.get("out_of_order", 0)) > 0
                    and any(k.endswith("/estimator") and "ghost" in v[1] for k, v in statuses.items()))

        end = time.monotonic() + 5  # (was a fixed 5 s: now until all is reported, at most 5 s)
        while time.monotonic() < end and not reported():
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 0.5  # (what else the node sent by then)
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        ex.shutdown()
        me.destroy_node()
        out, err = _stop(node)
    est = next(v for k, v in statuses.items() if k.endswith("/estimator"))
    assert est[0] in (1, 3) and "ghost" in est[1], est
    s2 = next(v for k, v in statuses.items() if k.endswith("/sensor/deck_2"))
    assert int(s2[2]["nan_dropped"]) > 0 and s2[0] != 0
    s3 = next(v for k, v in statuses.items() if k.endswith("/sensor/deck_3"))
    assert int(s3[2]["rate_mismatch"]) > 0 and s3[0] != 0
    s1 = next(v for k, v in statuses.items() if k.endswith("/sensor/deck_1"))
    assert int(s1[2]["late_dropped"]) + int(s1[2]["out_of_order"]) > 0
    assert len(states) >= 10  # kept publishing through it all
    assert node.returncode == 0, err[-2000:]


def test_sigterm_stops_the_node_even_while_sim_time_stands_still() -> None:
    """No /clock: no timer is ever due, the executor waits; SIGTERM must still end it cleanly."""
    node = _start("node", "--ros-args", "-p", "use_sim_time:=true")
    # Wait for the node's start line (its signal handling is in place by then): a fixed sleep
    # sent SIGTERM to a node still importing on a loaded machine.
    assert node.stderr is not None
    started = ""
    for line in node.stderr:  # ends at EOF if the node dies
        started += line
        if "vivride node for bridge" in line:
            break
    assert node.poll() is None and "vivride node for bridge" in started, started[-2000:]
    time.sleep(2.0)  # the executor is waiting on timers that never come due
    t0 = time.monotonic()
    node.send_signal(signal.SIGTERM)
    out = err = ""
    try:
        out, err = node.communicate(timeout=10)
    finally:
        if node.poll() is None:
            node.kill()
    assert node.returncode == 0 and time.monotonic() - t0 < 10, (out + err)[-3000:]
