"""`vivride node`: the live ROS 2 node."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "node", help="run the live node (deck accelerations in; VIV state, comfort, advisories out)",
        description=(
            "Run the vivride node for one bridge. Subscribes to every topic of the sensors file "
            "(each sensor's `topic`; vivride/acceleration and vivride/imu for the others: "
            "sensor_msgs/Imu, geometry_msgs/AccelStamped or vivride_msgs/AccelerationBlock); "
            "publishes vivride/viv_state, vivride/comfort, vivride/advisory (reliable, transient "
            "local) and /diagnostics; serves vivride/set_override (`vivride override`). The "
            "thresholds listed by --list-parameters as settable can change while it runs. ROS "
            "arguments follow --ros-args, e.g. "
            "`vivride node --ros-args --params-file config/node.yaml -r __ns:=/bridge_a -p use_sim_time:=true`. "
            "With --managed it is a ROS 2 managed (lifecycle) node: it starts unconfigured and "
            "follows `vivride lifecycle` (configure validates and loads, activate subscribes and "
            "publishes, deactivate stops reading and keeps the state, cleanup, shutdown)."),
        epilog="Exit status: 0 after a clean shutdown (SIGINT/SIGTERM, or the managed node's "
               "shutdown transition), 2 when a parameter is invalid (the plain node; the managed "
               "node refuses its configure instead and keeps running).")
    p.add_argument("--managed", action="store_true",
                   help="run as a managed (lifecycle) node, unconfigured until `vivride lifecycle "
                        "configure`")
    p.add_argument("--list-parameters", action="store_true",
                   help="print every parameter with its default, range and meaning, then exit")
    p.add_argument("--print-params-file", action="store_true",
                   help="print a parameters file with every default (the shipped config/node.yaml), then exit")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..ros.env import RosEnvironmentError, ensure_ros_environment

    if args.print_params_file:
        from ..settings import node_yaml_text

        print(node_yaml_text(), end="")
        return 0

    try:
        ensure_ros_environment()
    except RosEnvironmentError as exc:
        print(f"vivride node: error: {exc}")
        return 2
    from ..ros import node

    if args.list_parameters:
        print(node.list_parameters())
        return 0
    return node.run_node(list(args.ros_args), managed=args.managed)
