"""`vivride demo`: the main job on the embedded default — the bundled VIV recording through the node's logic."""

from __future__ import annotations

import argparse
import sys
import time

from ..config import CONFIG_DIR, ConfigError
from .common import config_error, fail, settings_from_args

DEMO_BAG = CONFIG_DIR.parent / "bags" / "single_mode_lockin.mcap"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="replay the bundled VIV lock-in recording and print the advisory timeline",
        description=(
            "The main job on the embedded default: replays bags/single_mode_lockin.mcap (a 0.328 Hz "
            "lock-in growing from 0 to 0.3 m, holding and decaying, with buffeting, traffic and "
            "sensor noise on four deck sensors) through the same pipeline as the live node "
            "(estimator -> comfort model -> advisory policy) with config/node.yaml, and prints a "
            "timeline: time, VIV state, frequency, amplitude, OVTV at the highest and MSI at the "
            "lowest posted speed per vehicle type, and the advisory with its reason."),
        epilog="The same run live over DDS: `vivride node` in one shell, `vivride watch` in a "
               "second, `vivride play bags/single_mode_lockin.mcap --clock` in a third (with "
               "`-p use_sim_time:=true` for the node).")
    p.add_argument("--bag", default=str(DEMO_BAG), help="recording to replay (default: %(default)s)")
    p.add_argument("--every", type=float, default=30.0, metavar="S",
                   help="print a line at least every S seconds of recording time (default 30)")
    p.add_argument("--params", metavar="NODE_YAML", default=None,
                   help="node parameters file (default: config/node.yaml)")
    p.set_defaults(func=run, sensors=None, bridge=None, comfort_method=None)


def run(args: argparse.Namespace) -> int:
    from ..bag.mcap_io import BagReadError
    from ..replay import NoAccelerometerData, replay
    from .timeline import Timeline

    prog = "vivride demo"
    try:
        settings = settings_from_args(args)
    except ConfigError as exc:
        return config_error(prog, exc)
    print(f"vivride demo: replaying {args.bag} through the node pipeline "
          f"(comfort method {settings['comfort_method']}, road class {settings['road_class'] or 'none'}, "
          f"OVTV limit {settings['ovtv_limit']:g} m/s², MSI limit {settings['msi_limit_percent']:g} %, "
          f"posted {settings['speed_min_kmh']:g}-{settings['speed_max_kmh']:g} km/h)\n")
    timeline = Timeline(settings, sys.stdout, every_s=args.every)
    t0 = time.perf_counter()
    try:
        result = replay(args.bag, settings, on_step=timeline.step)
    except (NoAccelerometerData, BagReadError) as exc:
        return fail(prog, str(exc))
    except ConfigError as exc:
        return config_error(prog, exc)
    timeline.summary(result)
    wall = time.perf_counter() - t0
    dur = result.end_s - result.start_s
    print(f"replayed {dur:.0f} s of data in {wall:.1f} s ({dur / max(wall, 1e-9):.0f}x real time)")
    return 0
