"""`vivride play BAG`: publish a recording over DDS with its original timing."""

from __future__ import annotations

import argparse
import math
import sys

from .common import fail, listed


def _rate(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if math.isnan(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (0 or inf: as fast as possible), got {text}")
    return math.inf if value == 0 else value


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text}")
    return value


def _hz(text: str) -> float:
    value = _seconds(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"the clock rate must be > 0 Hz, got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "play", help="publish a recording (MCAP or sqlite3) over DDS with its original timing",
        description=(
            "Publish every message of a recording (MCAP, or rosbag2 sqlite3) whose type is "
            "installed, as recorded "
            "(raw CDR), with the recorded timing scaled by 1/RATE, and each topic's recorded QoS "
            "(reliable and volatile when the recording does not say). With --clock, "
            "/clock carries the recording's time so nodes with use_sim_time follow it. Prints "
            "the messages per topic when done. ROS arguments follow --ros-args."),
        epilog="example: vivride play bags/single_mode_lockin.mcap --rate 10 --clock")
    p.add_argument("bag", metavar="BAG", help="MCAP file, rosbag2 directory (MCAP or sqlite3 "
                   "splits) or a bare .db3")
    p.add_argument("--rate", type=_rate, default=1.0, metavar="R",
                   help="speed factor; 0 or inf: as fast as possible (default 1)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until stopped")
    p.add_argument("--clock", type=_hz, nargs="?", const=100.0, default=0.0, metavar="HZ",
                   help=("publish rosgraph_msgs/Clock on /clock, HZ per second of recording time "
                         "(default 100 when given)"))
    p.add_argument("--topics", nargs="+", metavar="T", default=None,
                   help="play only these topics")
    p.add_argument("--start-delay", type=_seconds, default=0.0, metavar="S",
                   help="wait S seconds after creating the publishers (default 0)")
    p.add_argument("--wait-subscribers", type=_seconds, default=10.0, metavar="S",
                   help="wait up to S seconds until every topic has a subscriber, so nothing is "
                        "published before the node listens (default 10; 0: start at once)")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag import storage as mi
    from ..bag.player import PlayError, PlayOptions, play
    from ..bag.rosrun import ros_session

    def say(text: str) -> None:
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    options = PlayOptions(rate=args.rate, loop=args.loop, clock_hz=args.clock,
                          topics=args.topics, start_delay_s=args.start_delay,
                          wait_subscribers_s=args.wait_subscribers)
    try:
        mi.list_channels(args.bag, mi.ReadReport())  # fail fast on a file that is not MCAP
        with ros_session("vivride_player", args.ros_args) as session:
            result = play(args.bag, session, options, say)
    except (mi.BagReadError, PlayError) as exc:
        return fail("vivride play", str(exc), 1)
    for topic, why in listed(result.skipped):
        print(f"skipped {topic}: {why}", file=sys.stderr)
    if result.unmatched:
        print(f"no subscriber after {args.wait_subscribers:g} s for: "
              f"{', '.join(result.unmatched)} (played anyway)", file=sys.stderr)
    if result.report.error:
        print(f"warning: {result.report.error}", file=sys.stderr)
    total = sum(result.counts.values())
    how = "interrupted, " if result.interrupted else ""
    passes = f", {result.passes} passes" if args.loop else ""
    print(f"played {total} messages from {args.bag} in {result.elapsed_s:.2f} s "
          f"({how}rate {args.rate:g}{passes})")
    width = max(len(t) for t in result.counts)
    for topic, n in result.counts.items():
        print(f"  {topic:<{width}}  {n:>8}  {result.types[topic]}")
    if result.clock_messages:
        print(f"  {'/clock':<{width}}  {result.clock_messages:>8}  rosgraph_msgs/msg/Clock")
    return 0
