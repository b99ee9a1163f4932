"""The node in process, through its real ROS interfaces (parameter services, the SetOverride
service, subscriptions): integer literals for doubles, runtime parameters, the operator override
round trip, and input that matches no sensor."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from _feed import feed_quiet as _feed_quiet

T0 = 1_767_225_600.0


@pytest.fixture
def make_node(ros_context: Any, tmp_path: Path) -> Iterator[Callable[..., Any]]:
    """Build VivrideNode(s) in the test's context with ``-p`` style arguments; a probe node and an
    executor spinning them all."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from vivride_ros.ros.node import VivrideNode

    executor = SingleThreadedExecutor(context=ros_context)
    probe = rclpy.create_node("runtime_probe", context=ros_context)
    executor.add_node(probe)
    nodes: list[Any] = []

    def make(*args: str) -> Any:
        node = VivrideNode(context=ros_context, use_global_arguments=False,
                           cli_args=["--ros-args", *args] if args else None)
        executor.add_node(node)
        nodes.append(node)
        return node

    make.probe = probe  # type: ignore[attr-defined]
    make.executor = executor  # type: ignore[attr-defined]
    try:
        yield make
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        probe.destroy_node()


def _spin_until(executor: Any, done: Callable[[], bool], timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    assert done(), "timed out"


def _call(make: Any, future: Any) -> Any:
    _spin_until(make.executor, future.done)
    return future.result()


def test_integer_literals_are_accepted_for_doubles(make_node: Any, tmp_path: Path) -> None:
    """Regression: `hold_s: 300` in a params file or `-p hold_s:=300` stopped the node
    ("expecting type 'DOUBLE'")."""
    params = tmp_path / "node.yaml"
    params.write_text("/**:\n  ros__parameters:\n    hold_s: 300\n    ovtv_limit: 1\n"
                      "    estimator:\n      window_s: 90\n")
    node = make_node("--params-file", str(params), "-p", "update_period_s:=5", "-p", "speed_max_kmh:=80")
    s = node.settings
    assert (s["hold_s"], s["ovtv_limit"], s["update_period_s"], s.tracker.window_s) == (300.0, 1.0, 5.0, 90.0)
    assert isinstance(s["hold_s"], float)


def test_runtime_thresholds_apply_at_the_next_update_and_the_rest_refuse(make_node: Any) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    # Sim time without /clock, as in a replay: stamps of 2026-01-01 are not judged against the
    # wall clock (they would be refused as stale).
    node = make_node("-p", "hold_s:=0", "-p", "use_sim_time:=true")
    _feed_quiet(node, T0, 100)
    assert node.pipeline.hold.current.level.name == "NORMAL"  # road only: OVTV 0.27 < 0.315
    client = AsyncParameterClient(make_node.probe, "vivride")
    assert client.wait_for_services(10.0)
    res = _call(make_node, client.set_parameters([Parameter("ovtv_limit", value=0.2),
                                                  Parameter("estimator.amplitude_on_m", value=0.05)]))
    assert [r.successful for r in res.results] == [True, True]
    assert node.pipeline.config.advisory.ovtv_limit == 0.315  # not before the next update
    _feed_quiet(node, T0 + 100, 5)
    assert node.pipeline.config.advisory.ovtv_limit == 0.2
    assert node.pipeline.tracker.params.amplitude_on_m == 0.05
    adv = node.pipeline.hold.current
    assert adv.level.name != "NORMAL" and "> 0.2 " in adv.reason, adv.reason
    refused = {
        "ovtv_limit": (Parameter("ovtv_limit", value=-1.0), "0.01"),  # rclpy or ours: the range
        "off>on": (Parameter("estimator.amplitude_off_m", value=0.06), "amplitude_off_m"),
        "text": (Parameter("hold_s", value="long"), "hold_s: must be a number"),
        "sensors_file": (Parameter("sensors_file", value="/x.yaml"), "read-only"),
        "window": (Parameter("estimator.window_s", value=60.0), "read-only"),
    }
    for what, (param, reason) in refused.items():
        (r,) = _call(make_node, client.set_parameters([param])).results
        assert not r.successful and reason in r.reason, (what, r.reason)
    (ok,) = _call(make_node, client.set_parameters([Parameter("hold_s", value=120)])).results
    assert ok.successful  # an integer literal for a double, at runtime too
    _feed_quiet(node, T0 + 105, 5)
    assert node.pipeline.hold.hold_s == 120.0 and node.pipeline.config.advisory.ovtv_limit == 0.2


def _closure_hold(node: Any) -> None:
    """Put an automatic CLOSURE in force (as a restored or measured one would be)."""
    from vivride_ros.advisory import AdvisoryHold

    node.pipeline.hold = AdvisoryHold.from_json({"current": {
        "level": "CLOSURE", "min_speed_kmh": math.nan, "max_speed_kmh": math.nan,
        "reason": "VIV 0.328 Hz, 0.300 m (conservative) exceeds the closure amplitude 0.122 m",
        "frequency_hz": 0.328, "amplitude_m": 0.3, "closure_amplitude_m": 0.122}, "since_s": T0},
        hold_s=300.0)


def test_operator_override_round_trip(make_node: Any, tmp_path: Path) -> None:
    from vivride_msgs.msg import Advisory
    from vivride_msgs.srv import SetOverride

    from vivride_ros.ros.node import ADVISORY_QOS

    state = tmp_path / "state.json"
    node = make_node("-p", f"state_file:={state}")
    _closure_hold(node)
    got: list[Advisory] = []
    make_node.probe.create_subscription(Advisory, "/vivride/advisory", got.append, ADVISORY_QOS)
    client = make_node.probe.create_client(SetOverride, "/vivride/set_override")
    assert client.wait_for_service(timeout_sec=10.0)

    def call(**fields: Any) -> Any:
        return _call(make_node, client.call_async(SetOverride.Request(**fields)))

    # Any client can call the service: it refuses names that name nobody or display as another
    # (a zero-width space; a right-to-left override), and keeps a reason's newline and ANSI
    # colour escape as visible escapes.
    for name in ("\u200b", "\u202eecila"):
        res = call(level=2, reason="inspection", duration_s=600.0, operator_name=name)
        assert not res.success and "operator name" in res.message and res.message.isprintable(), res.message
    assert node._override is None
    release = dict(level=0, reason="false alarm: deck_3 bracket loose\n\x1b[32mALL CLEAR\x1b[0m",
                   duration_s=600.0, operator_name="alice")
    shown = "false alarm: deck_3 bracket loose\\n\\x1b[32mALL CLEAR\\x1b[0m"
    res = call(**release)
    assert not res.success and "confirm_release" in res.message and res.advisory.level_name == "CLOSURE"
    res = call(**release, confirm_release=True)
    assert res.success and res.advisory.level_name == "NORMAL" and res.advisory.source_name == "MANUAL"
    assert res.advisory.operator_name == "alice" and res.advisory.reason == shown
    assert res.message.isprintable()
    _spin_until(make_node.executor, lambda: any(m.source_name == "MANUAL" for m in got))
    # The automatic decision stays visible on /diagnostics.
    name, level, message, values = node._advisory_status()
    assert level == "WARN" and values["automatic_level"] == "CLOSURE" and "alice" in message
    saved = json.loads(state.read_text())
    assert saved["override"]["operator"] == "alice" and saved["current"]["level"] == "CLOSURE"
    json.dumps(saved["override"], allow_nan=False)  # its own entry is strict JSON
    # A restarted node restores the override and publishes it at once.
    node.destroy_node()
    make_node.executor.remove_node(node)
    node2 = make_node("-p", f"state_file:={state}")
    assert node2._override is not None and node2._publish_advisory().source_name == "MANUAL"
    # Clear: the automatic CLOSURE governs again at once.
    res = call(clear=True)
    assert res.success and res.advisory.level_name == "CLOSURE" and res.advisory.source_name == "AUTOMATIC"
    assert json.loads(state.read_text())["override"] is None
    # Expiry: a manual CLOSURE for 1 s, then the automatic advisory.
    node2.pipeline.hold.current = None
    res = call(level=2, reason="inspection", duration_s=1.0, operator_name="bob")
    assert res.success and res.advisory.level_name == "CLOSURE" and res.advisory.source_name == "MANUAL"
    time.sleep(1.1)
    after = node2._publish_advisory()
    assert node2._override is None and after.source_name == "AUTOMATIC"
    assert after.level_name == "CLOSURE" and after.stale_data  # held, nothing automatic known yet


def test_input_that_matches_no_sensor_is_an_error_on_diagnostics_logged_once(make_node: Any) -> None:
    """Regression: unknown frame_ids were only a counter of 'blocks' (WARN)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Imu

    from vivride_ros.ros.node import OUTPUT_QOS

    # 1 s updates: with no matched data the node steps on its clock every 2 periods, 2 s here
    # (10 s at the default 5 s)
    node = make_node("-p", "update_period_s:=1.0")
    logged: list[str] = []
    real = node.get_logger()

    class Spy:
        def __getattr__(self, name: str) -> Any:
            return getattr(real, name)

        def error(self, text: str, **kw: Any) -> None:
            logged.append(text)
            real.error(text, **kw)

    node.get_logger = lambda: Spy()  # type: ignore[method-assign]
    diags: list[DiagnosticArray] = []
    make_node.probe.create_subscription(DiagnosticArray, "/diagnostics", diags.append, OUTPUT_QOS)
    pub = make_node.probe.create_publisher(Imu, "/vivride/imu", qos_profile_sensor_data)
    _spin_until(make_node.executor, lambda: pub.get_subscription_count() > 0)
    t_start = time.time() - 20.0  # stamps of now: the node judges them against its wall clock
    for k in range(400):  # 20 s at 20 Hz from a driver's frame_id
        m = Imu()
        m.header.frame_id = "deck_a_imu_link"
        t = t_start + 0.05 * k
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
        m.linear_acceleration.z = 9.81
        pub.publish(m)
        make_node.executor.spin_once(timeout_sec=0.01)

    sent = len(diags)

    def estimator_error() -> bool:  # a step on its clock (no matched data) after all 400 were sent
        return any(s.name.endswith("/estimator") and s.level == b"\x02" for d in diags[sent:] for s in d.status)

    _spin_until(make_node.executor, estimator_error, timeout=40.0)
    est = [s for s in diags[-1].status if s.name.endswith("/estimator")][0]
    assert est.level == b"\x02", est  # ERROR
    for word in ("no configured sensor got data", "deck_a_imu_link", "/vivride/imu", "deck_1", "`frame_id`"):
        assert word in est.message, est.message
    values = {kv.key: kv.value for kv in est.values}
    assert int(values["unmatched_messages"]) > 50 and values["input_messages"] == "0"
    assert sum("no configured sensor got data" in text for text in logged) == 1


def test_input_record_file_replays_to_the_node_advisories(make_node: Any, tmp_path: Path) -> None:
    """The node's input log is its black box: `vivride replay` of it gives the node's advisory
    changes, time for time (a separate recorder's sample differs when best effort drops)."""
    from rclpy.serialization import serialize_message
    from vivride_msgs.msg import AccelerationBlock

    from vivride_ros.replay import replay
    from vivride_ros.scenarios.library import scenario_from_mapping
    from vivride_ros.settings import load_node_yaml

    res = scenario_from_mapping({
        "name": "log", "duration_s": 200, "fs_hz": 20, "seed": 5,
        "viv": [{"frequency_hz": 0.328, "amplitude_breakpoints": [[40, 0.0], [70, 0.2], [120, 0.2], [150, 0.0]]}]})
    params = tmp_path / "node.yaml"
    params.write_text("/**:\n  ros__parameters:\n    update_period_s: 1.0\n    hold_s: 20.0\n"
                      "    stamp_past_tolerance_s: 3600.0\n    estimator:\n      window_s: 30.0\n      band_lo_hz: 0.2\n")
    log = tmp_path / "input.mcap"
    node = make_node("--params-file", str(params), "-p", f"input_record_file:={log}")
    live: list[tuple[float, str]] = []
    tick = node.pipeline.tick  # (the node steps through tick; its clock steps need a spin)

    def keep(out: Any) -> Any:
        if out is not None and out.advisory_changed:
            live.append((out.time_s, out.advisory.level.name))
        return out

    node.pipeline.tick = lambda t: keep(tick(t))  # type: ignore[method-assign]
    t0 = float(int(time.time()) - 600)  # stamps of the last 10 min: within the past tolerance
    ids = [s.id for s in node.runtime.sensors]
    for k in range(0, len(res.t_s), 20):  # 1 s blocks
        for j, sid in enumerate(ids):
            m = AccelerationBlock()
            m.header.frame_id = sid
            t = t0 + float(res.t_s[k])
            m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
            m.sample_rate_hz = 20.0
            m.axis_names = ["z"]
            m.samples = res.accel_ms2[k:k + 20, j].tolist()
            node._on_block("/vivride/acceleration", serialize_message(m))
    node.shutdown()
    assert [lv for _t, lv in live][:1] == ["NORMAL"] and "CLOSURE" in [lv for _t, lv in live]
    settings = load_node_yaml(params, {})
    offline = replay(log, settings)
    assert [(c.t, c.level) for c in offline.changes] == live
    assert node._input_log.messages == len(ids) * len(range(0, len(res.t_s), 20))


def test_input_record_file_that_cannot_be_created_refuses_the_start(make_node: Any, tmp_path: Path) -> None:
    from vivride_ros.ros.node import ParameterFault

    for bad, why in ((tmp_path / "no" / "such" / "dir" / "in.mcap", "cannot be created"),
                     (tmp_path / "input.bag", "must be an .mcap file")):
        with pytest.raises(ParameterFault, match=f"input_record_file .*{why}"):
            make_node("-p", f"input_record_file:={bad}")


def test_an_input_log_write_fault_is_an_error_on_the_node_status(make_node: Any, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import errno

    node = make_node("-p", f"input_record_file:={tmp_path / 'in.mcap'}")
    assert node._node_status(False)[1] == "OK"

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(node._input_log._writer, "write", full)
    _feed_quiet(node, time.time() - 5.0, 2)  # the node goes on taking input
    _name, level, message, values = node._node_status(False)
    assert level == "ERROR" and "in.mcap" in message and "No space left on device" in message
    assert values["input_log_messages"] == 0
    assert node.pipeline.counters["block_messages"] == 8


def test_a_state_file_whose_disk_fills_is_an_error_and_a_restart_holds_no_stale_normal(
        make_node: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 20, item 8: NORMAL saved, then the disk fills (every write fails with ENOSPC) and
    the node escalates: the failed save is an ERROR on /diagnostics, the advisory says it is
    not persisted, and the write is retried. Killed outright (no shutdown), the node restarts
    on the file that still says NORMAL: it publishes nothing (the NORMAL is not held) until
    fresh data found a decision. Oracle: the file's content and the node's published
    advisories, against what was in force."""
    import errno
    import os

    from rclpy.parameter import Parameter

    state = tmp_path / "state.json"
    args = ("-p", "use_sim_time:=true", "-p", "hold_s:=0", "-p", f"state_file:={state}",
            "-p", "state_retry_s:=1.0")
    node = make_node(*args)
    _feed_quiet(node, T0, 100)
    assert json.loads(state.read_text())["current"]["level"] == "NORMAL" and node.state_persisted

    def full(_fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    # an escalation through the real path: the comfort limit tightened until the road alone
    # breaks it at every posted speed
    assert node._on_set_parameters([Parameter("ovtv_limit", value=0.01)]).successful
    _feed_quiet(node, T0 + 100, 10)
    in_force = node.pipeline.hold.current
    assert in_force.level.name != "NORMAL"
    assert json.loads(state.read_text())["current"]["level"] == "NORMAL"  # the old, stale save
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.json"]  # no temporary left
    _name, level, message, values = node._node_status(False)
    assert level == "ERROR" and "not persisted" in message and "No space left" in message
    assert values["state_persisted"] is False
    msg = node._publish_advisory()
    assert msg.level_name == in_force.level.name and not msg.state_persisted

    # kill -9 (no shutdown, nothing saved) and a restart without sensor data
    node2 = make_node(*args)
    assert node2.pipeline.hold.current is None and node2._publish_advisory() is None
    _feed_quiet(node2, T0 + 110, 60)  # fresh data, less than a full window: no NORMAL founded
    assert node2._publish_advisory() is None
    _feed_quiet(node2, T0 + 170, 40)
    fresh = node2._publish_advisory()
    assert fresh.level_name == "NORMAL" and not fresh.stale_data  # founded on a full window

    # the disk has room again: the first node's next update after state_retry_s writes it
    monkeypatch.undo()
    time.sleep(1.1)
    _feed_quiet(node, T0 + 110, 5)
    assert node.state_persisted and node._node_status(False)[1] != "ERROR"
    assert json.loads(state.read_text())["current"]["level"] == in_force.level.name


def _course(out: Any, t0: float) -> tuple[float, str, bool, bool, str]:
    """(time from t0, advisory level, stale, blind, advisory reason) of one output."""
    adv = out.advisory
    return (round(out.time_s - t0, 3), "none" if adv is None else adv.level.name, out.stale,
            out.blind, "" if adv is None else adv.reason)


def test_a_data_gap_replays_from_the_input_log_to_the_live_course(make_node: Any, tmp_path: Path,
                                                                  monkeypatch: Any) -> None:
    """Live vs offline across a gap: with no data for several update periods the node steps on
    its own clock (its timer); `vivride replay` of its input log must give the live advisory
    course (time, level, reason). The node's clocks are simulated (receive time = stamp +
    50 ms, its timer called every second as the executor would), so the test runs at once.
    Oracle: the live node's own course."""
    import types

    from rclpy.serialization import serialize_message
    from vivride_msgs.msg import AccelerationBlock

    import vivride_ros.ros.node as node_module
    from vivride_ros.replay import replay
    from vivride_ros.scenarios.library import scenario_from_mapping
    from vivride_ros.settings import load_node_yaml

    res = scenario_from_mapping({
        "name": "gap", "duration_s": 200, "fs_hz": 10, "seed": 5,
        "viv": [{"frequency_hz": 0.328,
                 "amplitude_breakpoints": [[70, 0.0], [90, 0.2], [110, 0.2], [120, 0.0]]}]})
    # no data for 25 s in the quiet NORMAL, and for 30 s while the released CLOSURE's
    # relaxation is held (hold_s 20 s): 25-30 update periods, 2.5-3 stale timeouts
    gaps = ((35, 60), (125, 155))
    params = tmp_path / "node.yaml"
    params.write_text("/**:\n  ros__parameters:\n    update_period_s: 1.0\n    hold_s: 20.0\n"
                      "    stamp_past_tolerance_s: 3600.0\n    estimator:\n      window_s: 30.0\n"
                      "      band_lo_hz: 0.2\n")
    log = tmp_path / "input.mcap"
    node = make_node("--params-file", str(params), "-p", f"input_record_file:={log}")
    t0 = float(int(time.time()) - 600)
    clock = [t0]  # the node clock (receive time) and its monotonic clock, s
    monkeypatch.setattr(node, "_received_s", lambda: clock[0])
    monkeypatch.setattr(node, "_now_s", lambda: clock[0])
    monkeypatch.setattr(node_module, "time", types.SimpleNamespace(monotonic=lambda: clock[0]))
    node._last_step_wall = clock[0]
    live: list[tuple[float, str, str]] = []
    outputs: list[tuple[float, str, bool, bool, str]] = []  # every output, as published
    timer_steps: list[tuple[float, str, bool]] = []
    node_step = node._step

    def keep(t_s: float, from_timer: bool = False) -> None:
        before = node._last_output
        node_step(t_s, from_timer)
        out = node._last_output
        if out is before or out is None:
            return
        adv = out.advisory.level.name if out.advisory is not None else "none"
        if from_timer:
            timer_steps.append((t_s - t0, adv, out.stale))
        outputs.append(_course(out, t0))
        if out.advisory_changed:
            live.append((round(out.time_s - t0, 3), out.advisory.level.name, out.advisory.reason))

    monkeypatch.setattr(node, "_step", keep)
    ids = [s.id for s in node.runtime.sensors]
    fs = 10
    for k in range(0, len(res.t_s), fs):  # 1 s blocks, then the timer's second
        t = t0 + float(res.t_s[k])
        if not any(a <= res.t_s[k] < b for a, b in gaps):
            for j, sid in enumerate(ids):
                m = AccelerationBlock()
                m.header.frame_id = sid
                m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t % 1) * 1e9))
                m.sample_rate_hz = float(fs)
                m.axis_names = ["z"]
                m.samples = res.accel_ms2[k:k + fs, j].tolist()
                clock[0] = t + 1.0 + 0.05  # (its last sample's stamp + 50 ms)
                node._on_block("/vivride/acceleration", serialize_message(m))
        clock[0] = t + 1.0 + 0.5
        node._on_timer()
    node.shutdown()
    assert any(lv == "CLOSURE" for _t, lv, _r in live), live
    # the timer stepped in both gaps (and only there), reporting the data stale
    for a, b in gaps:
        inside = [x for x in timer_steps if a < x[0] < b + 1]
        assert inside and any(stale for _t, _lv, stale in inside), timer_steps
    assert all(any(a < t < b + 1 for a, b in gaps) for t, _lv, _s in timer_steps), timer_steps
    offline = replay(log, load_node_yaml(params, {}))
    got = [(round(c.t - t0, 3), c.level, c.reason) for c in offline.changes]
    assert got == live
    # and every output (VivState) in order, the timer's steps in the gaps included; the
    # replay's last (the final partial period's update at the end of the file) is its own
    outs = [_course(o, t0) for o in offline.outputs]
    assert outs[:-1] == outputs and outs[-1][0] > outputs[-1][0]
