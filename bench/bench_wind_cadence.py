"""The wind branch's cost inside a replay at several cadences (issue 25: wind_update_period_s).

One process replays bench_wind_cost.py's recording (8 sensors x 100 Hz blocks and 4 anemometers
x 20 Hz, --replay-minutes) with the anemometers at each ``wind_update_period_s`` in turn,
alternating, timing the wind branch's calls inside the replay (taking the set-aside messages,
``WindMonitor.update``: decoding, judging, statistics, health, watches; ``WindMonitor.events``),
and the replay without anemometers; each the least of --repeat rounds. Printed: per cadence the
calls' CPU and their share of the replay without anemometers (the reading of the anemometer
topics, 0.5-1.5 % since they are read in bulk, is bench_wind_cost.py --decompose's and not
included), and the whole replays
(which a loaded machine does not resolve).

    nice .venv/bin/python bench/bench_wind_cadence.py [--replay-minutes 10] [--repeat 4]
        [--periods 0 10 30]
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_wind_cost as cost  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--replay-minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=4)
    ap.add_argument("--periods", type=float, nargs="+", default=[0.0, 10.0, 30.0])
    args = ap.parse_args()
    from vivride_ros.replay import replay, replay_runtime
    from vivride_ros.settings import load_node_yaml

    tmp = Path(tempfile.mkdtemp(prefix="vivride_wind_cadence_"))
    plain, wind = cost.sensors_files(tmp)
    bag = Path(tempfile.gettempdir()) / f"vivride_bench_wind_cost_{args.replay_minutes:g}min.mcap"
    if not bag.exists():
        cost.make_recording(bag, args.replay_minutes)
    pt = time.process_time
    best: dict[float, dict[str, float]] = {}
    base = math.inf
    for _ in range(args.repeat):
        for per in args.periods:
            s = load_node_yaml(None, {"sensors_file": str(wind), "wind_update_period_s": per})
            rt = replay_runtime(s)
            pipe, mon = rt.pipeline, rt.pipeline.wind
            spent = {"take": 0.0, "update": 0.0, "events": 0.0}

            def timed(fn, key):  # noqa: ANN001, ANN202
                def run(*a, **k):  # noqa: ANN002, ANN003, ANN202
                    c0 = pt()
                    try:
                        return fn(*a, **k)
                    finally:
                        spent[key] += pt() - c0  # noqa: B023
                return run

            pipe.add_serialized_wind_batch = timed(pipe.add_serialized_wind_batch, "take")
            mon.update = timed(mon.update, "update")
            mon.events = timed(mon.events, "events")
            c = pt()
            replay(bag, s, runtime=rt)
            spent["replay"] = pt() - c
            g = best.setdefault(per, {k: math.inf for k in spent})
            for k, v in spent.items():
                g[k] = min(g[k], v)
        c = pt()
        replay(bag, load_node_yaml(None, {"sensors_file": str(plain)}))
        base = min(base, pt() - c)
    print(f"replay without anemometers {base:.3f} s CPU ({args.replay_minutes:g} min, least of "
          f"{args.repeat})")
    for per in args.periods:
        g = best[per]
        br = g["take"] + g["update"] + g["events"]
        print(f"wind_update_period_s {per:4g} s: taking {1e3 * g['take']:.0f} ms, update "
              f"{1e3 * g['update']:.0f} ms, events {1e3 * g['events']:.0f} ms = {1e3 * br:.0f} ms"
              f" = {100 * br / base:.1f} % of the replay without; whole replay {g['replay']:.3f} s"
              f" ({100 * (g['replay'] / base - 1):+.1f} %)")


if __name__ == "__main__":
    main()
