"""A running node fed the same recording twice with `vivride play --clock` (issue 20, item 5):
the node clock goes back between the passes. Player -> node over DDS, the node on sim time.

Oracles: a fresh run (the offline replay: the pipeline a fresh node runs, step for step) of
what the node received after its clock went back, holding the advisory in force then, for the
second pass; the node's own input
log replayed offline for the whole run (what it received, in arrival order, with the jump);
the jump the test makes. (A fresh run of the recording itself is the oracle only when the node
kept up with /clock: on a loaded machine its sim clock lags the data and some stamps are
refused, live as in the replay of what it received.)
"""

from __future__ import annotations

import re
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from _sensor_stack import FAST_NODE_YAML
from conftest import stop, vivride_cmd
from vivride_ros.advisory import AdvisoryHold
from vivride_ros.replay import replay
from vivride_ros.runtime import build_pipeline
from vivride_ros.scenarios.library import scenario_from_mapping
from vivride_ros.scenarios.writer import write_scenario
from vivride_ros.settings import load_node_yaml

#: On a loaded machine the node's sim clock lags /clock at 20x (its callbacks run late), so
#: stamps look seconds ahead of it: a wide future tolerance keeps them (what is measured here is
#: the jump, not that lag; the oracle is what the node received anyway).
FAST = FAST_NODE_YAML + "    stamp_future_tolerance_s: 30.0\n"


def _changes(advisories: list[tuple[float, str]]) -> list[tuple[float, str]]:
    return [a for i, a in enumerate(advisories) if i == 0 or advisories[i - 1][1] != a[1]]


@pytest.fixture(scope="module")
def twice(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from vivride_msgs.msg import Advisory

    d = tmp_path_factory.mktemp("jump")
    params = d / "fast.yaml"
    params.write_text(FAST)
    # a lock-in to 1.6x the closure amplitude, then quiet again: 115 s (offline: NORMAL at 8 s,
    # CLOSURE at 35 s, NORMAL again at 92 s; each pass takes about 6 s at 20x)
    sc = scenario_from_mapping({
        "name": "jump", "duration_s": 115, "fs_hz": 10, "seed": 4,
        "viv": [{"frequency_hz": 0.328,
                 "amplitude_breakpoints": [[20, 0.0], [50, 0.2], [70, 0.2], [90, 0.0]]}]})
    bag = d / "jump.mcap"
    write_scenario(sc, bag, block_s=1.0)
    log = d / "node_input.mcap"
    node = subprocess.Popen(vivride_cmd("node", "--ros-args", "-p", "use_sim_time:=true",
                                        "--params-file", str(params),
                                        "-p", f"input_record_file:={log}"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    probe = rclpy.create_node("clock_jump_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(probe)
    advisories: list[tuple[float, str]] = []
    errors: list[tuple[str, str]] = []
    keep = QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE,
                      durability=QoSDurabilityPolicy.TRANSIENT_LOCAL)
    probe.create_subscription(Advisory, "/vivride/advisory", lambda m: advisories.append(
        (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m.level_name)), keep)
    probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: errors.extend(
        (s.name, s.message) for s in m.status if s.level == b"\x02"),
        QoSProfile(depth=1000, reliability=QoSReliabilityPolicy.RELIABLE))
    try:
        for _pass in range(2):
            play = subprocess.Popen(vivride_cmd("play", str(bag), "--clock", "--rate", "20",
                                                "--wait-subscribers", "20", "--quiet"),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            deadline = time.monotonic() + 90
            while play.poll() is None and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.05)
            out, err = play.communicate(timeout=30)
            assert play.returncode == 0, err
        end = time.monotonic() + 3.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        probe.destroy_node()
        rclpy.shutdown(context=ctx)
        node_log = stop(node)
    settings = load_node_yaml(params)
    received = replay(log, settings)
    # the oracle of the second pass: a fresh pipeline fed what the node received after the
    # jump, holding the advisory in force at the jump (NORMAL when the first pass ended quiet)
    before = next((received.outputs[i - 1] for i in range(1, len(received.outputs))
                   if received.outputs[i].time_s < received.outputs[i - 1].time_s - 10.0), None)
    held = None if before is None else before.advisory  # (None: no restart where it went back)
    fresh = build_pipeline(settings)
    fresh.pipeline.hold = AdvisoryHold(hold_s=settings["hold_s"], current=held)
    second = replay(_after_the_jump(log, d / "second_pass.mcap"), settings, runtime=fresh)
    return {"advisories": advisories, "errors": errors, "log": node_log, "received": received,
            "second": second, "held": None if held is None else held.level.name}


def _after_the_jump(log: Path, out: Path) -> Path:
    """What the node received after its clock went back, as a recording of its own (in
    arrival order, receive times as log times): what a fresh node would have been fed."""
    from vivride_ros.bag.mcap_io import BagWriter, list_channels
    from vivride_ros.bag.storage import read_batches

    msgs = []
    for m in read_batches(log, file_order=True):
        msgs.extend(m.messages() if hasattr(m, "messages") else [m])
    k = next(i for i in range(1, len(msgs)) if msgs[i].log_time_ns < msgs[i - 1].log_time_ns - 10**9)
    with BagWriter(out) as w:
        for c in list_channels(log):
            w.add_topic(c.topic, c.type_name, c.qos or None)
        for m in msgs[k:]:
            w.write(m.topic, m.data, m.log_time_ns)
    return out


def _logged(log: str) -> tuple[list[str], list[str]]:
    """The advisory levels the node logged at each change (every change, in order: the
    transient-local advisory topic keeps the last only, so a subscriber may miss one of two
    changes a few ms apart), before and after its estimation restarted."""
    before, _, after = log.partition("estimation restarted")
    levels = re.compile(r"\]: advisory (NORMAL|SPEED_LIMIT|CLOSURE):")
    return levels.findall(before), levels.findall(after)


def _collapse(levels: list[str]) -> list[str]:
    return [lv for i, lv in enumerate(levels) if i == 0 or levels[i - 1] != lv]


def test_the_second_pass_gives_what_a_fresh_node_gives(twice: dict[str, Any]) -> None:
    """A fresh node fed what this one received after the jump (its input log from there),
    holding the advisory in force at the jump (the NORMAL of the first pass's quiet end, on a
    machine that keeps up), posts the same advisories at the same times."""
    first, second = _logged(twice["log"])
    assert first[-1] == twice["held"]
    fresh = twice["second"].changes
    assert "CLOSURE" in [c.level for c in fresh], fresh  # (the pass did reach the lock-in)
    assert _collapse(second) == _collapse([c.level for c in fresh]), twice["log"][-3000:]
    # every change a subscriber received after the jump is one of the fresh run's, in time
    adv = twice["advisories"]
    back = next(i for i in range(1, len(adv)) if adv[i][0] < adv[i - 1][0] - 10.0)
    got = _changes(adv[back:])[1:]  # (the first: the held advisory, re-published at the jump)
    assert got, adv
    for t, level in got:
        assert any(c.level == level and abs(c.t - t) <= 1.0 for c in fresh), (t, level, fresh)


def test_the_jump_is_an_error_on_diagnostics_and_in_the_log(twice: dict[str, Any]) -> None:
    names = {name.rsplit("/", 1)[-1] for name, message in twice["errors"]
             if "receive clock went back" in message}
    assert {"estimator", "node"} <= names, twice["errors"][:5]
    assert "went back" in twice["log"] and "estimation restarted" in twice["log"]


def test_the_node_input_log_replays_to_its_advisories_across_the_jump(twice: dict[str, Any]) -> None:
    first, second = _logged(twice["log"])
    offline = [c.level for c in twice["received"].changes]
    assert _collapse(first + second) == _collapse(offline), (first, second, offline)
    assert twice["received"].outputs[-1].estimator_values["clock_jumps"] == 1
