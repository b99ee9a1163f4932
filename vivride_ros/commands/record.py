"""`vivride record BAG`: record topics to a rosbag2-compatible MCAP until stopped."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..bag.recorder import MAX_FLUSH_INTERVAL_S
from .common import fail
from .play import _seconds


def _flush_interval(text: str) -> float:
    value = _seconds(text)
    if not 0 < value <= MAX_FLUSH_INTERVAL_S:
        raise argparse.ArgumentTypeError(
            f"must be > 0 and <= {MAX_FLUSH_INTERVAL_S:g} s (a recorder killed outright loses at "
            f"most this much), got {text}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record", help="record topics to MCAP or sqlite3 (opens in rosbag2 and Foxglove)",
        description=(
            "Record topics from the ROS graph to an MCAP file as ros2 bag record -s mcap does "
            "(ros2 profile, ros2msg schemas, CDR, the publishers' offered QoS), or with "
            "--storage sqlite3 to a rosbag2 directory as ros2 bag record -s sqlite3 does. Topics that "
            "appear later are picked up. Ctrl-C (SIGINT), SIGTERM or --duration end the "
            "recording: what was received is written, the file is finished, and the messages "
            "per topic are printed. ROS arguments follow --ros-args."),
        epilog="example: vivride record out.mcap --topics /vivride/advisory /diagnostics")
    p.add_argument("bag", metavar="BAG", help="MCAP file (or, with --storage sqlite3, rosbag2 "
                   "directory) to write (must not exist)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--topics", nargs="+", metavar="T", help="topics to record")
    what.add_argument("--all", action="store_true",
                      help="record every topic (hidden topics, with a part starting _, excepted)")
    p.add_argument("--duration", type=_seconds, default=0.0, metavar="S",
                   help="stop after S seconds (default: until SIGINT/SIGTERM)")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd",
                   help="MCAP chunk compression (default zstd)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="storage format (default mcap)")
    p.add_argument("--flush-interval", type=_flush_interval, default=5.0, metavar="S",
                   help="finish a chunk at least every S seconds, so a killed recorder loses "
                        f"at most S seconds (default 5; 0 < S <= {MAX_FLUSH_INTERVAL_S:g})")
    p.add_argument("--overwrite", action="store_true", help="replace BAG if it exists")
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag.recorder import RecordOptions, record
    from ..bag.rosrun import ros_session

    path = Path(args.bag)
    if path.exists() and not args.overwrite:
        return fail("vivride record", f"{path} exists (use --overwrite to replace it)", 1)
    if path.exists() and args.storage == "sqlite3":  # a rosbag2 directory is created anew
        import shutil

        if path.is_dir() and not (path / "metadata.yaml").is_file() and any(path.iterdir()):
            return fail("vivride record", f"{path} is not a rosbag2 directory: not replaced", 1)
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    if not path.parent.is_dir():
        return fail("vivride record", f"{path.parent}: no such directory", 1)

    def say(text: str) -> None:
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    options = RecordOptions(topics=args.topics, all_topics=args.all,
                            duration_s=args.duration, compression=args.compression,
                            flush_interval_s=args.flush_interval, storage=args.storage)
    try:
        with ros_session("vivride_recorder", args.ros_args) as session:
            say(f"recording to {path}; Ctrl-C to stop")
            result = record(path, session, options, say)
    except OSError as exc:
        return fail("vivride record", f"{path}: {exc.strerror or exc}", 1)
    total = sum(result.counts.values())
    print(f"recorded {total} messages to {path} in {result.elapsed_s:.2f} s "
          f"(stopped by {result.stopped_by or 'request'})")
    width = max([len(t) for t in result.counts] + [5])
    for topic, n in sorted(result.counts.items()):
        print(f"  {topic:<{width}}  {n:>8}  {result.types[topic]}")
    for topic, why in sorted(result.skipped.items()):
        print(f"  not recorded {topic}: {why}")
    if args.topics:
        named = [t if t.startswith("/") else "/" + t for t in args.topics]
        missing = [t for t in named if t not in result.counts
                   and t not in result.skipped]
        for t in missing:
            print(f"  never seen {t} (no publisher appeared)")
    return 0
