"""`vivride watch`: print a running node's advisories and VIV states as they arrive.

Every text from a message is printed through :func:`~vivride_ros.untrusted.printable` (any
publisher can put a newline or an ANSI escape into a reason) and every time as ISO 8601
(:mod:`vivride_ros.timefmt`)."""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

from ..timefmt import TimeZone, iso_time
from ..untrusted import printable
from .common import add_time_options, fail, ros_namespace, time_zone_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "watch", help="print the advisories and VIV states of a running node",
        description=("Subscribe to a running vivride node and print its advisories (reliable, "
                     "transient local: the advisory in force arrives at once) and VIV states as "
                     "they arrive. There is no `ros2 topic echo` here; this is the operator's view."),
        epilog="Exit status: 0 (stopped by SIGINT, --count or --duration); 1 when --duration "
               "passed without any advisory.")
    p.add_argument("--ns", type=ros_namespace, default="", metavar="NS", help="the node's namespace, e.g. /bridge_a")
    p.add_argument("--states", action="store_true", help="also print every VivState")
    p.add_argument("--diagnostics", action="store_true", help="also print /diagnostics statuses that are not OK")
    p.add_argument("--count", type=int, default=0, metavar="N", help="exit after N advisories printed")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="exit after S seconds")
    p.add_argument("--json", action="store_true", help="print advisories as JSON lines")
    p.add_argument("--all", action="store_true", help="print every advisory message, including the "
                   "periodic re-publications (default: the first one and every change)")
    add_time_options(p)
    p.set_defaults(func=run)


def _seconds(stamp: Any) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def format_advisory(msg: Any, tz: TimeZone | None = None) -> str:
    """One line for a person: stamp (ISO 8601 in ``tz``), bridge, level, band, who, reason."""
    band = ""
    if msg.level_name == "SPEED_LIMIT":
        band = f" {msg.min_speed_kmh:.0f}-{msg.max_speed_kmh:.0f} km/h"
    stale = " [stale data: held]" if msg.stale_data else ""
    if getattr(msg, "blind", False):
        stale += f" [blind to {printable(', '.join(msg.unobserved_modes))}]"
    manual = ""
    if getattr(msg, "operator_name", ""):
        who = "MANUAL" if msg.source_name == "MANUAL" else "override in force"
        manual = (f" [{who}: {printable(msg.operator_name)}, until "
                  f"{iso_time(_seconds(msg.override_expires), tz)}]")
    return (f"[{iso_time(_seconds(msg.header.stamp), tz)}] {printable(msg.bridge)}: "
            f"{printable(msg.level_name)}{band}{stale}{manual} — {printable(msg.reason)}")


def run(args: argparse.Namespace) -> int:
    import json

    from ..ros.env import ensure_ros_environment

    try:
        tz = time_zone_from_args(args)
    except ValueError as exc:
        return fail("vivride watch", f"--local: {exc}")

    ensure_ros_environment()
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException
    from vivride_msgs.msg import Advisory, VivState

    from ..replay import advisory_amplitude_or_none, finite_or_none
    from ..ros.node import ADVISORY_QOS, OUTPUT_QOS, TOPIC_ADVISORY, TOPIC_DIAGNOSTICS, TOPIC_VIV_STATE

    rclpy.init(args=["vivride_watch", *args.ros_args])
    node = rclpy.create_node("vivride_watch", namespace=args.ns or None)
    got = {"advisories": 0}
    last: list[tuple] = []

    def on_adv(msg: Advisory) -> None:
        key = (msg.level, finite_or_none(msg.min_speed_kmh), finite_or_none(msg.max_speed_kmh),
               msg.stale_data, msg.source, msg.operator_name, msg.blind,
               msg.state_persisted)
        if not args.all and last and last[-1] == key:
            return
        last[:] = [key]
        got["advisories"] += 1
        if args.json:
            t, expires = _seconds(msg.header.stamp), _seconds(msg.override_expires)
            print(json.dumps({"bridge": msg.bridge, "level": msg.level_name,
                              "min_speed_kmh": finite_or_none(msg.min_speed_kmh),
                              "max_speed_kmh": finite_or_none(msg.max_speed_kmh),
                              "frequency_hz": finite_or_none(msg.frequency_hz),
                              "amplitude_m": advisory_amplitude_or_none(msg.frequency_hz,
                                                                        msg.amplitude_m),
                              "reason": msg.reason,
                              "stale_data": msg.stale_data, "blind": msg.blind,
                              "unobserved_modes": list(msg.unobserved_modes),
                              "source": msg.source_name,
                              "state_persisted": msg.state_persisted,
                              "operator": msg.operator_name,
                              "override_expires": expires,
                              "override_expires_iso": iso_time(expires, tz) if expires > 0 else None,
                              "t": t, "t_iso": iso_time(t, tz)}), flush=True)
        else:
            print("ADVISORY " + format_advisory(msg, tz), flush=True)

    def on_state(msg: VivState) -> None:
        if msg.dominant_index >= 0:
            m = msg.modes[msg.dominant_index]
            desc = f"{printable(m.state_name)} {m.frequency_hz:.3f} Hz {m.amplitude_m:.3f} m"
        else:
            desc = "no mode tracked"
        print(f"STATE    [{iso_time(_seconds(msg.header.stamp), tz)}] {printable(msg.bridge)}: "
              f"{'VIV' if msg.is_viv else 'no VIV'}{' (stale)' if msg.stale else ''}: {desc}", flush=True)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
            if level != 0:
                print(f"DIAG     [{iso_time(_seconds(msg.header.stamp), tz)}] {printable(st.name)}: "
                      f"{['OK', 'WARN', 'ERROR', 'STALE'][min(level, 3)]}: {printable(st.message)}", flush=True)

    node.create_subscription(Advisory, TOPIC_ADVISORY, on_adv, ADVISORY_QOS)
    if args.states:
        node.create_subscription(VivState, TOPIC_VIV_STATE, on_state, OUTPUT_QOS)
    if args.diagnostics:
        node.create_subscription(DiagnosticArray, TOPIC_DIAGNOSTICS, on_diag, OUTPUT_QOS)
    deadline = time.monotonic() + args.duration if args.duration > 0 else math.inf
    try:
        while rclpy.ok() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            if args.count and got["advisories"] >= args.count:
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if (args.count and got["advisories"] < args.count) or (args.duration > 0 and not got["advisories"]):
        print(f"vivride watch: {got['advisories']} advisory message(s) received", file=sys.stderr)
        return 1
    return 0
