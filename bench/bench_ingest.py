"""Where an offline replay's time goes outside the full updates (issue 24, part B): the ingest
path of 8 sensors x 100 Hz as sensor_msgs/Imu per sample or as AccelerationBlocks.

Writes (or reuses, ``--cache``) the recording of bench/bench_replay.py, replays it once under
cProfile and prints the CPU time per Imu step (one step = one message per sensor, 10 ms of data)
outside ``Pipeline.step`` (the full update, part A's), the functions that take it, and the
pipeline's ingest alone: every message decoded, judged and handed to the tracker with no step
at all (``--ingest-only``).

    .venv/bin/python bench/bench_ingest.py [--minutes 2] [--blocks] [--top 25] [--cache DIR]

``--memory``: instead, the peak resident memory of a fresh replay worker of this tree and of
``--reference``. ``--node-start N``: instead, the live node's start to its first subscription (wall time from
the launch of a fresh ``vivride node`` process with the bench's 8 sensors to its first
``create_subscription``), the median of N starts, for this tree and ``--reference DIR`` (a
tree's root, e.g. /work/main) alternately.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


_NODE_CHILD = """
import os, sys, time
sys.path.insert(0, {root!r})
import rclpy.node
from vivride_ros.ros.env import ensure_ros_environment
ensure_ros_environment()
_orig = rclpy.node.Node.create_subscription
def first(self, *a, **k):
    print("FIRST", time.time(), time.process_time(), flush=True)
    os._exit(0)
rclpy.node.Node.create_subscription = first
from vivride_ros.cli import main
main(["node", "--ros-args", "-p", "sensors_file:={sensors}"])
"""


_MEMORY_CHILD = """
import resource, sys
sys.path.insert(0, {root!r})
from vivride_ros.blas import single_thread_blas
single_thread_blas()
from vivride_ros.ros.env import ensure_ros_environment
ensure_ros_environment()
from vivride_ros.replay import replay
from vivride_ros.settings import load_node_yaml
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
replay({bag!r}, load_node_yaml(None, {{"sensors_file": {sensors!r}}}))
print("RSS", before, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, flush=True)
"""


def memory(roots: list[Path], bag: Path, sensors: Path) -> None:
    """Peak resident memory of a fresh replay process (one worker) per tree, MB."""
    import subprocess

    for root in roots:
        code = _MEMORY_CHILD.format(root=str(root), bag=str(bag), sensors=str(sensors))
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=600)
        line = [x for x in out.stdout.splitlines() if x.startswith("RSS")]
        if not line:
            raise SystemExit(f"{root}: replay failed:\n{out.stderr[-1500:]}")
        before, peak = (int(x) / 1024 for x in line[0].split()[1:])
        print(f"  {root}: peak RSS of a replay worker {peak:.0f} MB (after imports, before the "
              f"replay: {before:.0f} MB)")


def node_start(roots: list[Path], sensors: Path, n: int) -> None:
    """Median wall time from launching ``vivride node`` to its first subscription, s."""
    import statistics
    import subprocess

    times: dict[Path, list[float]] = {r: [] for r in roots}
    cpu: dict[Path, list[float]] = {r: [] for r in roots}
    for k in range(n):
        for root in roots if k % 2 == 0 else roots[::-1]:  # (who goes first alternates)
            code = _NODE_CHILD.format(root=str(root), sensors=str(sensors))
            t0 = time.time()
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 timeout=120)
            line = [x for x in out.stdout.splitlines() if x.startswith("FIRST")]
            if not line:
                raise SystemExit(f"{root}: no subscription:\n{out.stderr[-1500:]}")
            times[root].append(float(line[0].split()[1]) - t0)
            cpu[root].append(float(line[0].split()[2]))
    for root, ts in times.items():
        print(f"  {root}: start to first subscription {statistics.median(ts):.3f} s median of "
              f"{len(ts)} (min {min(ts):.3f}, max {max(ts):.3f}); the process's CPU time by "
              f"then {statistics.median(cpu[root]):.3f} s median (min {min(cpu[root]):.3f})")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--node-start", type=int, default=0, metavar="N")
    ap.add_argument("--memory", action="store_true",
                    help="peak RSS of a replay worker, this tree and --reference")
    ap.add_argument("--reference", default=None, help="another tree's root (--node-start)")
    ap.add_argument("--minutes", type=float, default=2.0)
    ap.add_argument("--blocks", action="store_true", help="AccelerationBlocks instead of Imu")
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--sort", default="tottime", help="cProfile order (tottime, cumulative)")
    ap.add_argument("--filter", default="", help="only functions whose file:line(name) matches")
    ap.add_argument("--cache", default=None, help="directory to keep the recording in")
    ap.add_argument("--no-profile", action="store_true", help="times only (no cProfile)")
    ap.add_argument("--repeat", type=int, default=5, help="runs without cProfile: the best")
    ap.add_argument("--tree", default=None,
                    help="replay with the vivride_ros of this tree's root instead (e.g. /work/main)")
    args = ap.parse_args()
    if args.tree:
        sys.path.insert(0, str(Path(args.tree).resolve()))
    from vivride_ros.blas import single_thread_blas

    single_thread_blas()
    from bench_replay import N_SENSORS, make_recording
    from vivride_ros import pipeline as P
    from vivride_ros.replay import replay
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.settings import load_node_yaml

    ensure_ros_environment()
    import vivride_ros

    print(f"vivride_ros of {Path(vivride_ros.__file__).parent.parent}")
    kind = "vivride_msgs/msg/AccelerationBlock" if args.blocks else "sensor_msgs/msg/Imu"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(args.cache) if args.cache else Path(d)
        tmp = tmp / f"{'blocks' if args.blocks else 'imu'}_{args.minutes:g}"
        tmp.mkdir(parents=True, exist_ok=True)
        bag = tmp / f"bench_{kind.split('/')[-1]}.mcap"
        sensors = tmp / "sensors.yaml"
        if not bag.exists():
            bag, sensors = make_recording(tmp, args.minutes, kind)
        if args.memory:
            memory([ROOT] + ([Path(args.reference)] if args.reference else []), bag, sensors)
            return 0
        if args.node_start:
            node_start([ROOT] + ([Path(args.reference)] if args.reference else []), sensors,
                       args.node_start)
            return 0
        settings = load_node_yaml(None, {"sensors_file": str(sensors)})
        full = [0.0]
        step = P.Pipeline.step

        def timed(self, now_s):  # noqa: ANN001, ANN202
            t = time.process_time()
            try:
                return step(self, now_s)
            finally:
                full[0] += time.process_time() - t
        P.Pipeline.step = timed
        prof = None if args.no_profile else cProfile.Profile()
        best = (float("inf"), 0.0)
        for _ in range(1 if prof else args.repeat):  # the best of the runs (a shared machine)
            full[0] = 0.0
            cpu = time.process_time()
            if prof is not None:
                prof.enable()
            res = replay(bag, settings)
            if prof is not None:
                prof.disable()
            cpu = time.process_time() - cpu
            if cpu - full[0] < best[0] - best[1]:
                best = (cpu, full[0])
        cpu, full[0] = best
        P.Pipeline.step = step
        data_s = res.end_s - res.start_s
        steps = data_s * 100.0  # one message per sensor every 10 ms
        rest = cpu - full[0]
        unit = "block time (one block per sensor)" if args.blocks else "Imu step"
        per = steps / 10.0 if args.blocks else steps  # blocks: 10 per sensor and second
        print(f"{res.messages} messages, {data_s:.0f} s of data in {cpu:.3f} s of CPU "
              f"({'profiled: slower' if prof else 'not profiled'}): {data_s / cpu:.0f}x; full "
              f"updates {full[0]:.3f} s, the rest {rest:.3f} s = {1e6 * rest / per:.1f} us per "
              f"{unit} ({1e6 * rest / per / N_SENSORS:.1f} us per sensor), "
              f"{data_s / rest:.0f}x with free full updates")
        if prof is not None:
            out = io.StringIO()
            pstats.Stats(prof, stream=out).sort_stats(args.sort).print_stats(args.filter, args.top) if args.filter else pstats.Stats(prof, stream=out).sort_stats(args.sort).print_stats(args.top)
            print(out.getvalue())
    return 0


if __name__ == "__main__":
    sys.exit(main())
