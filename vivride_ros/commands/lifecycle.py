"""`vivride lifecycle`: drive a managed node (`vivride node --managed`) through its states."""

from __future__ import annotations

import argparse
import time
from typing import Any

from .play import _seconds

#: the transitions asked for by label (the node finds the one valid from its state)
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup", "shutdown")
#: How long to wait for the node's log line that says why a transition failed, s.
REASON_WAIT_S = 2.0
#: rcl_interfaces/Log levels
_WARN = 30


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "lifecycle", help="configure, activate, deactivate, clean up or shut down a managed node",
        description=(
            "Ask a managed vivride node (`vivride node --managed`) for a lifecycle transition, "
            "or print its state (`get`). States: unconfigured (at start; every parameter can be "
            "set) -> configure (validates the parameters, loads the files and the state file) "
            "-> inactive -> activate (subscribes, publishes) -> active; deactivate stops "
            "reading and publishing and keeps the estimator and the advisory; cleanup goes "
            "back to unconfigured; shutdown finalizes the node and its process exits. A "
            "transition the node refuses is printed with the node's reason."),
        epilog="examples: vivride lifecycle --ns /bridge_a configure; vivride lifecycle --ns "
               "/bridge_a activate; vivride lifecycle --ns /bridge_a get. Exit status: 0 done "
               "(get: the state is printed); 1 the node refused (the reason is printed), the "
               "transition is not possible from its state, or no managed node answered; 2 bad "
               "arguments.")
    p.add_argument("action", choices=(*TRANSITIONS, "get"), metavar="ACTION",
                   help=f"one of {', '.join(TRANSITIONS)}, get")
    p.add_argument("--ns", default="", metavar="NS", help="the node's namespace, e.g. /bridge_a")
    p.add_argument("--node", default="vivride", metavar="NAME", help="the node's name (default vivride)")
    p.add_argument("--timeout", type=_seconds, default=20.0, metavar="S",
                   help="how long to wait for the node (default 20; a configure loads files)")
    p.set_defaults(func=run)


def logger_name(target: str) -> str:
    """The node's logger name as /rosout carries it (``/bridge_a/vivride`` -> ``bridge_a.vivride``)."""
    return target.strip("/").replace("/", ".")


def run(args: argparse.Namespace, client: Any = None) -> int:
    """The command; ``client``: a :class:`~vivride_ros.commands.rosclient.Session` to use
    (default: one of its own)."""
    from .common import fail
    from .rosclient import ClientFault, check_node_name, session, target_node

    prog = "vivride lifecycle"
    try:
        check_node_name(args.ns, args.node)
        target = target_node(args.ns, args.node)
        if client is not None:
            return _run(args, client, target)
        with session("vivride_lifecycle", args.ros_args) as own:
            return _run(args, own, target)
    except ClientFault as exc:
        return fail(prog, str(exc), exc.code)


def _run(args: argparse.Namespace, client: Any, target: str) -> int:
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
    from rcl_interfaces.msg import Log
    from rclpy.qos import QoSDurabilityPolicy, QoSProfile, QoSReliabilityPolicy

    from .rosclient import ClientFault

    node, wait = client.node, client.wait
    get_state = node.create_client(GetState, f"{target}/get_state")
    if not get_state.wait_for_service(timeout_sec=args.timeout):
        plain = any(n == target.rsplit("/", 1)[1] and (ns.rstrip("/") or "") == target.rsplit("/", 1)[0]
                    for n, ns in node.get_node_names_and_namespaces())
        hint = (f"{target} runs, but not as a managed node (start it with `vivride node "
                "--managed`)" if plain else "is it running with --managed, in that namespace?")
        raise ClientFault(f"no managed node answers on {target}/get_state ({hint})")

    def state() -> str:
        return wait(get_state.call_async(GetState.Request()), args.timeout,
                        f"{target}/get_state").current_state.label

    before = state()
    if args.action == "get":
        print(before)
        return 0
    avail = node.create_client(GetAvailableTransitions, f"{target}/get_available_transitions")
    if avail.wait_for_service(timeout_sec=args.timeout):
        labels = [t.transition.label for t in wait(
            avail.call_async(GetAvailableTransitions.Request()), args.timeout,
            f"{target}/get_available_transitions").available_transitions]
        if args.action not in labels:
            raise ClientFault(f"{target} is {before}: {args.action} is not possible from there "
                              f"(possible: {', '.join(labels) or 'none'})")
    # The node says why a transition failed on its log ("configure failed: ..."): /rosout keeps
    # it (transient local), so it is read even if it is published before we are matched.
    reasons: list[str] = []
    name = logger_name(target)
    sent_s = time.time()

    def on_log(msg: Log) -> None:
        stamp = msg.stamp.sec + msg.stamp.nanosec * 1e-9
        if (msg.name == name and msg.level >= _WARN and stamp >= sent_s - 1.0
                and msg.msg.startswith(f"{args.action} failed")):
            reasons.append(msg.msg)

    node.create_subscription(Log, "/rosout", on_log, QoSProfile(
        depth=100, reliability=QoSReliabilityPolicy.RELIABLE,
        durability=QoSDurabilityPolicy.TRANSIENT_LOCAL))
    change = node.create_client(ChangeState, f"{target}/change_state")
    if not change.wait_for_service(timeout_sec=args.timeout):
        raise ClientFault(f"{target}/change_state: not available")
    req = ChangeState.Request()
    req.transition.label = args.action
    res = wait(change.call_async(req), args.timeout, f"{target}/change_state")
    if not res.success:
        client.spin_until(lambda: bool(reasons), REASON_WAIT_S)
        why = reasons[-1] if reasons else f"{args.action} failed (the node's log says why)"
        raise ClientFault(f"{target} refused: {why}")
    after = "finalized" if args.action == "shutdown" else state()
    print(f"{args.action}: {before} -> {after}")
    return 0
