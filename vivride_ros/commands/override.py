"""`vivride override`: set or clear an operator override of a running node's advisory."""

from __future__ import annotations

import argparse
import getpass
import math
import time

from .common import add_time_options, ros_namespace, time_zone_from_args
from .play import _seconds

_LEVELS = {"NORMAL": 0, "SPEED_LIMIT": 1, "CLOSURE": 2}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "override", help="force (or clear) a running node's advisory: an operator override",
        description=(
            "Call the node's vivride/set_override service: force the advisory to LEVEL for S "
            "seconds with a reason (e.g. a CLOSURE for an inspection), or --clear the override "
            "in force. The node keeps its automatic decision running underneath (on /diagnostics) "
            "and persists the override across a restart. Releasing a more restrictive automatic "
            "advisory (e.g. NORMAL during an automatic CLOSURE after a confirmed false alarm) "
            "needs --confirm-release and is logged by the node."),
        epilog="examples: vivride override --ns /bridge_a --level CLOSURE --reason 'deck "
               "inspection' --duration 3600; vivride override --ns /bridge_a --clear. Exit "
               "status: 0 done; 1 refused by the node or no node answered; 2 bad arguments.")
    p.add_argument("--ns", type=ros_namespace, default="", metavar="NS", help="the node's namespace, e.g. /bridge_a")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--level", choices=tuple(_LEVELS), help="the advisory to force")
    what.add_argument("--clear", action="store_true", help="cancel the override in force")
    p.add_argument("--reason", default="", metavar="TEXT", help="why (published as the reason; "
                   "control, bidi and zero-width characters are kept as visible escapes, e.g. \\n)")
    p.add_argument("--duration", type=_seconds, default=0.0, metavar="S",
                   help="how long the override lasts, s (required with --level; at most 7 days)")
    p.add_argument("--min-speed", type=float, default=math.nan, metavar="KMH",
                   help="SPEED_LIMIT: lowest allowed speed, km/h")
    p.add_argument("--max-speed", type=float, default=math.nan, metavar="KMH",
                   help="SPEED_LIMIT: highest allowed speed, km/h")
    p.add_argument("--operator", default=None, metavar="NAME",
                   help="who sets it (default: the login name); it must show a letter or "
                        "digit and hold no control, bidi or zero-width character")
    p.add_argument("--confirm-release", action="store_true",
                   help="confirm releasing a more restrictive automatic advisory")
    p.add_argument("--timeout", type=_seconds, default=20.0, metavar="S",
                   help="how long to wait for the node's service (default 20)")
    add_time_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..override import clean_reason, operator_refusal
    from .common import fail

    prog = "vivride override"
    try:
        tz = time_zone_from_args(args)
    except ValueError as exc:
        return fail(prog, f"--local: {exc}")
    operator = args.operator if args.operator is not None else _login()
    reason = clean_reason(args.reason)  # also makes undecodable bytes of the shell valid text
    if not args.clear:
        if not reason:
            return fail(prog, "--reason: say why the advisory is forced")
        if args.duration <= 0:
            return fail(prog, "--duration: give the override's duration in seconds (> 0)")
        why = operator_refusal(operator)
        if why:
            return fail(prog, f"--operator: the {why}" + ("" if args.operator is not None else
                              " (it is the login name: give --operator NAME)"))
    from ..ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from vivride_msgs.srv import SetOverride

    from ..ros.node import SERVICE_OVERRIDE
    from ..untrusted import printable
    from .watch import format_advisory

    req = SetOverride.Request()
    req.clear = bool(args.clear)
    if not args.clear:
        req.level = _LEVELS[args.level]
        req.reason = reason
        req.duration_s = float(args.duration)
        req.min_speed_kmh = float(args.min_speed)
        req.max_speed_kmh = float(args.max_speed)
        req.operator_name = operator.strip()
        req.confirm_release = bool(args.confirm_release)
    rclpy.init(args=["vivride_override", *args.ros_args])
    node = rclpy.create_node("vivride_override", namespace=args.ns or None)
    try:
        client = node.create_client(SetOverride, SERVICE_OVERRIDE)
        name = node.resolve_service_name(SERVICE_OVERRIDE)
        if not client.wait_for_service(timeout_sec=args.timeout):
            return fail(prog, f"no vivride node answers on {name} (is it running, in namespace "
                              f"{args.ns or '/'}?)", 1)
        future = client.call_async(req)
        deadline = time.monotonic() + args.timeout
        while not future.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
        if not future.done():
            return fail(prog, f"{name}: no answer within {args.timeout:g} s", 1)
        res = future.result()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if not res.success:
        return fail(prog, printable(res.message), 1)
    print(printable(res.message))
    if res.advisory.level_name:
        print("in force: " + format_advisory(res.advisory, tz))
    return 0


def _login() -> str:
    try:
        return getpass.getuser()
    except Exception:  # no login name (a container without passwd entry)
        return "operator"
