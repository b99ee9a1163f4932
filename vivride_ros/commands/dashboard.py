"""`vivride dashboard`: the control room's web page for one or more running nodes, or a recording."""

from __future__ import annotations

import argparse
import ipaddress
import sys
import time

from .common import add_time_options, fail, ros_namespace, time_zone_from_args
from .play import _seconds

def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be 0..65535 (0: any free port), got {value}")
    return value


def _lost_after(text: str) -> float:
    value = _seconds(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a number of seconds > 0, got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dashboard", help="web page for the control room: advisories, trend, health, events",
        description=(
            "Serve a web page that shows, per bridge namespace, the advisory in force, the trend "
            "of each tracked mode against the closure and comfort amplitudes, sensor and "
            "component health from /diagnostics, the event log and alerts, live over DDS. With "
            "--bag it shows a recording instead (e.g. a `vivride replay --out` file) with a time "
            "slider. Read-only; /api/state serves the same as JSON. ROS arguments follow --ros-args."),
        epilog="example: vivride dashboard --ns /bridge_a /bridge_b --port 8080   (then open "
               "http://127.0.0.1:8080/)")
    p.add_argument("--ns", type=ros_namespace, nargs="+", action="extend", metavar="NS", default=None,
                   help="namespace(s) of the node(s), one panel each (default: the root namespace; "
                        "with --bag: every namespace in the recording)")
    p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                   help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=_port, default=8080, metavar="PORT",
                   help="TCP port (default 8080; 0: any free port, printed at start)")
    p.add_argument("--bag", default=None, metavar="BAG",
                   help="review a recording (MCAP file or rosbag2 directory) instead of live topics")
    p.add_argument("--lost-after", type=_lost_after, default=10.0, metavar="S",
                   help="report 'connection lost' when a node that is on the network sent nothing "
                        "for S seconds (default 10; a node that leaves is reported at once)")
    p.add_argument("--verbose", action="store_true", help="log every HTTP request")
    add_time_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..dashboard.model import DashboardModel
    from ..dashboard.review import ReviewError, load_recording, normalize_ns
    from ..dashboard.server import DashboardServer

    prog = "vivride dashboard"
    try:
        tz = time_zone_from_args(args)
    except ValueError as exc:
        return fail(prog, f"--local: {exc}")
    try:
        loopback = ipaddress.ip_address(args.bind).is_loopback
    except ValueError:
        loopback = args.bind == "localhost"
    if args.bag:
        try:
            model = load_recording(args.bag, args.ns)
        except ReviewError as exc:
            return fail(prog, str(exc))
        model.time_zone = tz.name
    else:
        namespaces = list(dict.fromkeys(normalize_ns(n) for n in (args.ns or ["/"])))
        model = DashboardModel(namespaces, lost_after_s=args.lost_after, time_zone=tz.name)
    try:
        server = DashboardServer(model, args.bind, args.port, verbose=args.verbose)
    except OSError as exc:
        return fail(prog, f"cannot listen on {args.bind} port {args.port} (--bind/--port): {exc.strerror or exc}")
    if not loopback:
        print(f"{prog}: warning: listening on {args.bind}, not only on this machine; the page is "
              "read-only but shows the bridge's state to anyone who can reach it", file=sys.stderr)
    server.start()
    what = f"review of {args.bag}" if args.bag else "live"
    names = ", ".join(ns or "/" for ns in model.panels)
    print(f"{prog}: {server.url} ({what}; namespaces: {names}; times in {tz.name})", flush=True)
    try:
        if args.bag:
            return _serve_review(args)
        return _serve_live(args, model)
    finally:
        server.close()


def _serve_review(args: argparse.Namespace) -> int:
    import signal
    import threading

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    while not stop.wait(0.5):
        pass
    return 0


def _serve_live(args: argparse.Namespace, model: object) -> int:
    from ..bag.rosrun import ros_session
    from ..dashboard.live import LiveSubscriber

    with ros_session("vivride_dashboard", args.ros_args) as session:
        live = LiveSubscriber(session.node, model)  # type: ignore[arg-type]
        next_poll = 0.0
        while not session.stop.is_set():
            session.executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            if now >= next_poll:  # liveness a few times a second, however busy the topics are
                live.poll()
                next_poll = now + 0.2
    return 0
