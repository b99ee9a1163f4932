"""`vivride replay BAG`: the node's logic offline over a recording, printing the advisory timeline."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..config import ConfigError
from ..timefmt import iso_time
from .common import add_settings_options, add_time_options, config_error, fail, listed, settings_from_args, time_zone_from_args
from .timeline import Timeline


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay", help="run the node's logic offline over a recording (MCAP or sqlite3)",
        description=(
            "Replay BAG through the same pipeline as the live node, without DDS, as fast as the "
            "CPU allows. Reads the topics the node subscribes to (each sensor's `topic` in the "
            "sensors file, and block_topic/imu_topic for the sensors without one) with their "
            "AccelerationBlock, sensor_msgs/Imu or geometry_msgs/AccelStamped messages, "
            "attributes them to sensors by topic and frame_id as the node does, steps the "
            "estimator every update_period_s of recording time and prints the advisory "
            "timeline. A truncated recording is processed up to the fault. After the run, a "
            "mapping summary on stderr gives the samples each sensor used, the messages that "
            "matched no sensor per topic and frame_id, and the sensors that got no data with "
            "the key of the sensors file to fix."),
        epilog="Exit status: 0 on success; 1 when the recording was truncated or damaged (its "
               "readable part was processed) or every input message in it was rejected (the "
               "reasons are printed), and with --strict when the mapping summary names a fault "
               "(input that matched no sensor, a sensor without data); 2 for bad arguments, "
               "configuration, a recording without "
               "accelerometer channels, or one whose data matches no configured sensor (the "
               "message names the topics and frame_ids seen and the sensor ids).")
    p.add_argument("bag", metavar="BAG", help="MCAP file, rosbag2 directory (MCAP or sqlite3 "
                   "splits) or a bare .db3")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="read the sensors without a `topic` key from these topics instead of "
                        "block_topic/imu_topic (as remapping them on the node would)")
    p.add_argument("--ns", default="/", metavar="NS",
                   help="resolve relative topic names in this namespace, as the node's "
                        "`-r __ns:=NS` does (default /)")
    add_settings_options(p)
    p.add_argument("--out", metavar="OUT.mcap", help="write the outputs (viv_state, comfort, "
                   "advisory, diagnostics) beside the inputs into this MCAP")
    p.add_argument("--json", action="store_true", help="print one JSON object per advisory change "
                   "(keys t, t_iso, level, min_speed_kmh, max_speed_kmh, frequency_hz, amplitude_m, reason)")
    p.add_argument("--plot", metavar="FILE.png", help="draw the event (acceleration, spectrogram "
                   "with tracked frequencies, amplitude vs closure limit, OVTV/MSI, advisory)")
    p.add_argument("--quiet", action="store_true", help="print only advisory changes (and, on "
                   "stderr, only the faults of the mapping summary)")
    p.add_argument("--strict", action="store_true", help="exit 1 when the mapping summary names "
                   "a fault: input that matched no sensor, or a sensor that got no data")
    add_time_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..bag.storage import BagReadError
    from ..replay import NoAccelerometerData, replay, replay_runtime

    prog = "vivride replay"
    try:
        tz = time_zone_from_args(args)
    except ValueError as exc:
        return fail(prog, f"--local: {exc}")
    try:
        settings = settings_from_args(args)
        runtime = replay_runtime(settings, args.topics, args.ns)
    except ConfigError as exc:
        return config_error(prog, exc)
    timeline = None if args.json else Timeline(settings, sys.stdout, changes_only=args.quiet, tz=tz)
    recorder = None
    if args.out:
        from ..ros.env import ensure_ros_environment
        from .outputs import OutputRecorder

        ensure_ros_environment()
        recorder = OutputRecorder(Path(args.out), settings, runtime.bridge_name,
                                  input_qos=_input_qos(args.bag))
    plotter = None
    if args.plot:
        from .plot import EventPlot

        plotter = EventPlot(settings)

    def on_step(out):  # noqa: ANN001
        if timeline is not None:
            timeline.step(out)
        if recorder is not None:
            recorder.step(out)
        if plotter is not None:
            plotter.step(out)

    def on_message(msg):  # noqa: ANN001
        if recorder is not None:
            recorder.message(msg)
        if plotter is not None:
            plotter.message(msg)

    try:
        result = replay(args.bag, settings, topics=args.topics, on_step=on_step,
                        on_message=on_message if (recorder or plotter) else None,
                        runtime=runtime, namespace=args.ns)
    except NoAccelerometerData as exc:
        return fail(prog, str(exc))
    except BagReadError as exc:
        return fail(prog, str(exc))
    except ConfigError as exc:
        return config_error(prog, exc)
    finally:
        if recorder is not None:
            recorder.close()
    if args.json:
        for ch in result.changes:
            print(json.dumps({**ch.to_json(), "t_iso": iso_time(ch.t, tz)}))
    elif timeline is not None:
        timeline.summary(result)
    if plotter is not None:
        plotter.save(Path(args.plot), result)
        print(f"plot written to {args.plot}", file=sys.stderr)
    for warning in result.warnings:
        print(f"{prog}: warning: {warning}", file=sys.stderr)
    for topic, why in listed(result.report.skipped_channels):
        print(f"{prog}: warning: channel {topic} skipped: {why}", file=sys.stderr)
    sched = result.schedule
    if sched is not None and sched.gap_count:
        g = sched.gaps[0]
        print(f"{prog}: warning: {sched.gap_count} empty stretch(es) of the recording skipped "
              f"({sched.skipped_steps} steps without data not run); the first from "
              f"{iso_time(g.from_s, tz, 3)} to {iso_time(g.to_s, tz, 3)}", file=sys.stderr)
    if result.rejected:
        what = ", ".join(f"{n} {why}" for why, n in result.rejected.items())
        print(f"{prog}: warning: input refused: {what}", file=sys.stderr)
    mapping = result.mapping
    for line in mapping.lines(quiet=args.quiet) if mapping is not None else ():
        print(f"{prog}: {line}", file=sys.stderr)
    wind = next((o.wind for o in reversed(result.outputs) if o.wind is not None), None)
    for a in wind.anemometers if wind is not None else ():  # (issue 25: the anemometers' input)
        v = a.values
        refused = {k: v[k] for k in ("decode_errors", "stamp_rejected", "implausible",
                                     "out_of_order") if v.get(k)}
        if refused or not args.quiet:
            tag = "warning: " if refused or not v.get("samples") else ""
            print(f"{prog}: wind: {tag}anemometer {a.id}: {v.get('samples', 0)} sample(s) of "
                  f"{v.get('messages', 0)} message(s) on {v.get('topic')}"
                  + (f", refused: {', '.join(f'{n} {k}' for k, n in refused.items())}"
                     if refused else ""), file=sys.stderr)
    if result.messages and result.samples_used == 0:
        why = ", ".join(f"{n} {w}" for w, n in result.rejected.items()) or "no reason recorded"
        print(f"{prog}: error: every one of the {result.messages} input message(s) was "
              f"rejected ({why}); no estimate was possible", file=sys.stderr)
        return 1
    if result.report.truncated or result.report.error:
        print(f"{prog}: warning: {result.report.error}", file=sys.stderr)
        return 1
    if args.strict and mapping is not None and mapping.faults:
        print(f"{prog}: error: --strict: the mapping summary names {len(mapping.faults)} "
              "fault(s)", file=sys.stderr)
        return 1
    return 0


def _input_qos(bag: str) -> dict[str, str]:
    """topic -> offered QoS text of the recording's channels ({} when it cannot be listed)."""
    from ..bag.storage import BagReadError, ReadReport, list_channels

    try:
        return {c.topic: c.qos for c in list_channels(bag, ReadReport())}
    except BagReadError:
        return {}  # replay() says why
