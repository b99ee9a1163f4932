"""`vivride param` and the managed node with `vivride lifecycle`, through their real ROS
interfaces (parameter and lifecycle services, /rosout, the advisory topic).

The nodes run in this process, spun in a thread; each command runs as the CLI runs it, on a
fresh client node of the same context (so no DDS discovery per call). Input is fed to the
nodes' subscription callbacks (sim time without /clock: no timer fires). Oracles: the atomic
contract of SetParametersAtomically (all or none), the parameter names of
`--list-parameters`, the ROS 2 managed-node states, and a params file read back by rcl.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from _feed import feed_quiet

from conftest import vivride_cmd

T0 = 1_767_225_600.0
_probe_ids = itertools.count()


@pytest.fixture(scope="module")
def ctx(ros_env: None) -> Iterator[Any]:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    c = rclpy.context.Context()
    rclpy.init(context=c, signal_handler_options=SignalHandlerOptions.NO)
    try:
        yield c
    finally:
        rclpy.try_shutdown(context=c)


@pytest.fixture(scope="module")
def nodes(ctx: Any, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A plain node in /p and a managed node in /m (started with estimator.amplitude_on_m 0.01,
    below amplitude_off_m: its configure must fail), spun in a thread."""
    from rclpy.executors import SingleThreadedExecutor

    from vivride_ros.ros.node import ManagedVivrideNode, VivrideNode

    state = tmp_path_factory.mktemp("managed") / "state.json"

    def args(ns: str, *extra: str) -> dict[str, Any]:
        return dict(context=ctx, use_global_arguments=False, cli_args=[
            "--ros-args", "-r", f"__ns:={ns}", "-p", "use_sim_time:=true", "-p", "hold_s:=0", *extra])

    plain = VivrideNode(**args("/p"))
    managed = ManagedVivrideNode(**args("/m", "-p", "estimator.amplitude_on_m:=0.01",
                                        "-p", f"state_file:={state}"))
    executor = SingleThreadedExecutor(context=ctx)
    for n in (plain, managed):
        executor.add_node(n)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield {"plain": plain, "managed": managed, "state": state}
    finally:
        stop.set()
        thread.join(timeout=10)
        executor.shutdown()
        for n in (plain, managed):
            n.destroy_node()


def cli(ctx: Any, *argv: str) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of `vivride ARGV` on a fresh client node of ``ctx``."""
    import rclpy

    from vivride_ros.cli import build_parser
    from vivride_ros.commands.rosclient import Session

    args = build_parser().parse_args(list(argv))
    args.ros_args = []
    node = rclpy.create_node(f"probe_{next(_probe_ids)}", context=ctx)
    session = Session(node)
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = args.func(args, client=session)
    finally:
        session.close()
        node.destroy_node()
    assert "Traceback" not in err.getvalue()
    return code, out.getvalue(), err.getvalue()


def _until(done: Any, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert done(), "timed out"


def test_param_set_is_atomic_and_refusals_name_the_parameters(ctx: Any, nodes: dict) -> None:
    node = nodes["plain"]
    # the case: lowering estimator.amplitude_on_m alone (amplitude_off_m is 0.02)
    code, _out, err = cli(ctx, "param", "set", "--ns", "/p", "estimator.amplitude_on_m=0.01")
    assert code == 1 and "TrackerParams" not in err, err
    assert "estimator.amplitude_off_m: must be <= estimator.amplitude_on_m (0.01)" in err
    assert "vivride param set estimator.amplitude_on_m=0.01 estimator.amplitude_off_m=" in err
    # all or none: a good value beside a refused one is not taken either
    code, _out, err = cli(ctx, "param", "set", "--ns", "/p", "hold_s=100",
                          "estimator.amplitude_on_m=0.001")
    assert code == 1 and node.get_parameter("hold_s").value == 0
    # the pair together, in one call
    code, out, err = cli(ctx, "param", "set", "--ns", "/p", "estimator.amplitude_on_m=0.01",
                         "estimator.amplitude_off_m=0.005")
    assert code == 0, err
    assert "estimator.amplitude_on_m = 0.01, estimator.amplitude_off_m = 0.005" in out
    pending = node._pending_settings.tracker
    assert (pending.amplitude_on_m, pending.amplitude_off_m) == (0.01, 0.005)
    # an integer literal for a float parameter is taken as the float it declares
    from rclpy.parameter import Parameter

    assert cli(ctx, "param", "set", "--ns", "/p", "hold_s=120")[0] == 0
    assert node.get_parameter("hold_s").type_ == Parameter.Type.DOUBLE
    assert node.get_parameter("hold_s").value == 120.0
    code, _out, err = cli(ctx, "param", "set", "--ns", "/p", "sensors_file=/x.yaml")
    assert code == 1 and "read-only parameter: sensors_file" in err, err
    # bad arguments: exit 2, a line that says why, nothing sent
    for argv, why in ((("set", "hold_s=long"), "hold_s must be a number"),
                      (("set", "estimator.min_sensors=1.5"), "must be an integer"),
                      (("set", "hold_seconds=3"), "no such parameter (did you mean hold_s?)"),
                      (("set", "hold_s"), "give NAME=VALUE"),
                      (("get", "hold_s=3"), "takes names only")):
        code, _out, err = cli(ctx, "param", argv[0], "--ns", "/p", *argv[1:])
        assert code == 2 and why in err, (argv, err)
    assert node.get_parameter("hold_s").value == 120.0


def test_param_list_get_and_a_dump_the_node_accepts(ctx: Any, nodes: dict, tmp_path: Path) -> None:
    from vivride_ros.ros.node import VivrideNode
    from vivride_ros.settings import all_defaults, load_node_yaml, runtime_parameters, settings_from_values

    node = nodes["plain"]
    code, out, _err = cli(ctx, "param", "list", "--ns", "/p")
    lines = dict(line.split(" = ", 1) for line in out.splitlines())
    assert code == 0 and set(all_defaults()) <= set(lines) and "use_sim_time" in lines
    assert all(lines[n].endswith("# runtime") == (n in runtime_parameters()) for n in all_defaults())
    code, out, _err = cli(ctx, "param", "get", "--ns", "/p", "estimator.window_s", "vehicles",
                          "road_class")
    assert (code, out) == (0, 'estimator.window_s = 90.0\nvehicles = [sedan, truck, van, bus]\n'
                               'road_class = "A"\n')
    code, out, _err = cli(ctx, "param", "dump", "--ns", "/p")
    dump = tmp_path / "dump.yaml"
    dump.write_text(out)
    current = settings_from_values({n: node.get_parameter(n).value for n in all_defaults()})
    assert code == 0 and load_node_yaml(dump).as_values() == current.as_values()
    again = VivrideNode(context=ctx, use_global_arguments=False,
                        cli_args=["--ros-args", "-r", "__ns:=/d", "--params-file", str(dump)])
    try:  # rcl reads it (and takes it as the node's parameters)
        assert again.settings.as_values() == current.as_values()
        assert again.get_parameter("use_sim_time").value is True
    finally:
        again.destroy_node()


def test_no_node_and_no_managed_node_are_one_line_and_exit_1(ctx: Any, nodes: dict,
                                                             capsys: pytest.CaptureFixture) -> None:
    from vivride_ros.cli import main

    assert main(["param", "get", "--ns", "/nobody", "--timeout", "0.5", "hold_s"]) == 1
    err = capsys.readouterr().err
    assert err.startswith("vivride param: error: no node answers on /nobody/vivride") and \
        err.count("\n") == 1, err
    code, _out, err = cli(ctx, "lifecycle", "get", "--ns", "/p", "--timeout", "1")
    assert code == 1 and "runs, but not as a managed node" in err, err
    code, _out, err = cli(ctx, "param", "get", "--ns", "bad ns!", "hold_s")
    assert code == 2 and "--ns" in err


def test_managed_node_follows_the_lifecycle_and_holds_its_state_while_inactive(
        ctx: Any, nodes: dict) -> None:
    import rclpy
    from vivride_msgs.msg import AccelerationBlock, Advisory

    from vivride_ros.ros.node import ADVISORY_QOS, SENSOR_QOS

    node, ns = nodes["managed"], "/m"
    probe = rclpy.create_node("lifecycle_probe", context=ctx)
    try:
        pub = probe.create_publisher(AccelerationBlock, f"{ns}/vivride/acceleration", SENSOR_QOS)
        assert cli(ctx, "lifecycle", "get", "--ns", ns)[:2] == (0, "unconfigured\n")
        code, _out, err = cli(ctx, "lifecycle", "activate", "--ns", ns)
        assert code == 1 and "activate is not possible from there (possible: configure, shutdown)" in err
        # configure fails on the parameters it was started with; the reason comes from its log
        code, _out, err = cli(ctx, "lifecycle", "configure", "--ns", ns)
        assert code == 1 and "configure failed: parameter estimator.amplitude_off_m: must be <= " \
            "estimator.amplitude_on_m (0.01), got 0.02" in err, err
        # unconfigured: any parameter is taken, read-only ones included
        assert cli(ctx, "param", "set", "--ns", ns, "estimator.amplitude_off_m=0.005",
                   "output_frame_id=deck_m")[0] == 0
        code, out, err = cli(ctx, "lifecycle", "configure", "--ns", ns)
        assert (code, out) == (0, "configure: unconfigured -> inactive\n"), err
        code, _out, err = cli(ctx, "param", "set", "--ns", ns, "output_frame_id=x")
        assert code == 1 and "vivride lifecycle cleanup" in err, err
        assert pub.get_subscription_count() == 0  # inactive: not subscribed yet
        assert cli(ctx, "lifecycle", "activate", "--ns", ns)[:2] == (0, "activate: inactive -> active\n")
        _until(lambda: pub.get_subscription_count() > 0)
        feed_quiet(node, T0, 100, f"{ns}/vivride/acceleration")
        assert node.pipeline.hold.current.level.name == "NORMAL"
        assert cli(ctx, "lifecycle", "deactivate", "--ns", ns)[0] == 0
        _until(lambda: pub.get_subscription_count() == 0)
        assert node.pipeline.hold.current.level.name == "NORMAL"  # the state is kept
        assert json.loads(nodes["state"].read_text())["current"]["level"] == "NORMAL"
        late: list[Advisory] = []  # a subscriber that comes while the node is inactive
        probe.create_subscription(Advisory, f"{ns}/vivride/advisory", late.append, ADVISORY_QOS)
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(probe)
        deadline = time.monotonic() + 15
        while not late and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert len(late) == 1 and late[0].stale_data and late[0].level_name == "NORMAL"
        assert late[0].reason.startswith("node inactive (not monitoring; advisory held): ")
        assert late[0].header.frame_id == "deck_m"
        # active again: the held advisory is published stale until a fresh estimate confirms it
        assert cli(ctx, "lifecycle", "activate", "--ns", ns)[0] == 0
        deadline = time.monotonic() + 15
        while len(late) < 2 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert late[1].stale_data and not late[1].reason.startswith("node inactive")
        code, out, _err = cli(ctx, "lifecycle", "shutdown", "--ns", ns)
        assert (code, out) == (0, "shutdown: active -> finalized\n") and node.finalized
        ex.remove_node(probe)
        ex.shutdown()
    finally:
        probe.destroy_node()


def test_vivride_node_managed_exits_after_its_shutdown_transition(ctx: Any) -> None:
    """The process: `vivride node --managed` starts unconfigured and ends (exit 0) once
    shut down."""
    import subprocess

    proc = subprocess.Popen(vivride_cmd("node", "--managed", "--ros-args", "-r", "__ns:=/s"),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        code, out, err = cli(ctx, "lifecycle", "shutdown", "--ns", "/s", "--timeout", "60")
        assert (code, out) == (0, "shutdown: unconfigured -> finalized\n"), err
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        log = proc.communicate(timeout=10)[0]
    assert "unconfigured" in log and "Traceback" not in log
