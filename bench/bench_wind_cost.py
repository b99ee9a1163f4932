"""What 4 anemometers at 20 Hz cost (issue 25): live and offline, side by side in one run.

1. Live (bench_live.py style): a publisher sends 8 sensors x 100 Hz as AccelerationBlocks (10
   blocks/s each) and 4 anemometers x 20 Hz as geometry_msgs/Vector3Stamped, in real time with
   wall-clock stamps, to a `vivride node`; the node reads the anemometers (their sensors file
   lists them) or not (the same file without them), runs alternating. Printed: the node's CPU
   (utime + stime from /proc over the stream) as a share of one core, and the difference
   (target < 1 % of a core).
2. Replay (bench_worker.py style): one recording of the same data (--replay-minutes of 8 x 100
   Hz blocks and the 4 anemometers' messages, interleaved in log-time order as a recorder writes
   them), replayed by `vivride replay`'s code in fresh processes, with and without the
   anemometers in the sensors file, alternating; the CPU time of each (best of --repeat) and the
   ratio (target < 5 % more). The accelerometer outputs must not change: the advisory changes are
   compared.

   ``--branch``: the wind branch alone (messages given one by one, as live), CPU per update
   of decoding and judging and of the statistics, side by side with ``--compare-with``.
   ``--decompose``: the same, piece by piece (reading the anemometer topics, and the wind
   branch's calls timed inside a replay, a call inside another counted once), each the least
   of ``--inner`` tries in ``--repeat`` processes per version (alternating with
   ``--compare-with``): what a loaded machine still resolves.
   With ``--compare-with DIR`` (the package of another version, e.g. ``git archive main | tar
   -x -C DIR``) the replays of both versions run alternating in the same run, and both
   versions' ratios are printed side by side (old vs new); the advisory changes of all four
   must be equal.

    .venv/bin/python bench/bench_wind_cost.py [--live-seconds 90] [--replay-minutes 30] [--repeat 3]
        [--compare-with DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# (a child of --compare-with runs the other version's package)
sys.path.insert(0, os.environ.get("VIVRIDE_BENCH_CODE") or str(ROOT))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread here and in the children, as the `vivride` command line

N, FS, SPAN, N_ANEMO, WIND_HZ = 8, 100.0, 1650.0, 4, 20.0


def sensors_files(tmp: Path) -> tuple[Path, Path]:
    """The 8 sensors alone, and with the 4 anemometers."""
    import numpy as np

    xs = np.linspace(0.12, 0.88, N) * SPAN
    base = "sensors:\n" + "".join(f"  - {{id: s{i}, x_m: {x:.2f}, axes: [z]}}\n"
                                  for i, x in enumerate(xs))
    wind = base + "anemometers:\n" + "".join(
        f"  - {{id: anemo_{k}, topic: /deck/anemo_{k}/wind, type: geometry_msgs/msg/Vector3Stamped, "
        f"x_m: {300.0 + 300.0 * k:.1f}, height_m: 10.0, azimuth_deg: {30.0 * k:.1f}}}\n"
        for k in range(N_ANEMO))
    (tmp / "plain.yaml").write_text(base)
    (tmp / "wind.yaml").write_text(wind)
    return tmp / "plain.yaml", tmp / "wind.yaml"


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def live_run(sensors: Path, seconds: float, code: str | None = None) -> float:
    """Node CPU share of one core over ``seconds`` of the stream (``code``: the node runs that
    version's package)."""
    import numpy as np

    from vivride_ros.ros.env import ensure_ros_environment

    ensure_ros_environment()
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.qos import qos_profile_sensor_data
    from vivride_msgs.msg import AccelerationBlock

    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = code + os.pathsep + env.get("PYTHONPATH", "")
    node = subprocess.Popen([str(ROOT / ".venv/bin/vivride"), "node", "--ros-args",
                             "-p", f"sensors_file:={sensors}"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=env)
    rclpy.init()
    me = rclpy.create_node("vivride_bench_wind")
    pub = me.create_publisher(AccelerationBlock, "vivride/acceleration", qos_profile_sensor_data)
    wind = [me.create_publisher(Vector3Stamped, f"/deck/anemo_{k}/wind", qos_profile_sensor_data)
            for k in range(N_ANEMO)]
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        rclpy.spin_once(me, timeout_sec=0.1)
    if "wind" in sensors.name:  # the node subscribes to the anemometers too
        while min(p.get_subscription_count() for p in wind) == 0 and time.monotonic() < deadline:
            rclpy.spin_once(me, timeout_sec=0.1)
    rng = np.random.default_rng(1)
    per = int(FS / 10)
    t0 = time.time()
    start = time.monotonic()
    cpu0 = cpu_s(node.pid)
    k_wind = 0
    for b in range(int(seconds * 10)):
        due = start + (b + 1) / 10.0
        while time.monotonic() < due:
            rclpy.spin_once(me, timeout_sec=max(0.0, min(due - time.monotonic(), 0.02)))
        # the wind samples due by now, then the blocks that end now
        while k_wind / WIND_HZ <= (b + 1) / 10.0:
            ts = t0 + k_wind / WIND_HZ
            for k, p in enumerate(wind):
                m = Vector3Stamped()
                m.header.frame_id = f"anemo_{k}"
                m.header.stamp.sec, m.header.stamp.nanosec = int(ts), int((ts % 1) * 1e9)
                m.vector.x, m.vector.y, m.vector.z = 7.0 + float(rng.normal(0, 0.5)), 1.0, 0.0
                p.publish(m)
            k_wind += 1
        for j in range(N):
            m = AccelerationBlock()
            m.header.frame_id = f"s{j}"
            ts = t0 + b / 10.0
            m.header.stamp.sec, m.header.stamp.nanosec = int(ts), int((ts % 1) * 1e9)
            m.sample_rate_hz = FS
            m.sequence = b
            m.axis_names = ["z"]
            m.samples = (0.01 * rng.standard_normal(per)).tolist()
            pub.publish(m)
    wall = time.monotonic() - start
    cpu = cpu_s(node.pid) - cpu0
    node.send_signal(2)
    node.wait(timeout=20)
    me.destroy_node()
    rclpy.shutdown()
    return cpu / wall


def live(seconds: float, tmp: Path, other: Path | None = None, rounds: int = 2) -> None:
    plain, wind = sensors_files(tmp)
    print(f"\n## live: 8 sensors x 100 Hz blocks + 4 anemometers x 20 Hz, {seconds:g} s per run, "
          f"alternating, {rounds} round(s); node CPU as a share of one core")
    codes = {"this": None} if other is None else {"other": str(other), "this": None}
    got: dict[tuple[str, str], list[float]] = {}
    for k in range(rounds):
        for code, path in codes.items():
            for name in ("without", "with"):
                share = live_run(plain if name == "without" else wind, seconds, path)
                got.setdefault((code, name), []).append(share)
                print(f"  round {k + 1}: {code}, {name} anemometers: {share * 100:.2f} %",
                      flush=True)
    for code, path in codes.items():
        a, b = (sum(v) / len(v) for v in (got[(code, "without")], got[(code, "with")]))
        label = "this" if path is None else f"{Path(path).name} (--compare-with)"
        print(f"  {label}: mean without {a * 100:.2f} %, with {b * 100:.2f} %: the anemometers "
              f"add {(b - a) * 100:+.2f} % of a core (target < 1 %)")


def make_recording(path: Path, minutes: float) -> None:
    """8 x 100 Hz blocks (buffeting, traffic, a small lock-in) and 4 anemometers at 20 Hz."""
    from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize
    from vivride_ros.scenarios.wind import AnemometerSpec, WindSpec
    from vivride_ros.scenarios.writer import write_scenario

    import numpy as np

    dur = minutes * 60.0
    ids = [f"s{i}" for i in range(N)]
    xs = np.linspace(0.12, 0.88, N) * SPAN
    viv = VivComponent(SinusoidalMode(0.328, 8, SPAN), [(0.0, 0.0), (0.3 * dur, 0.0),
                                                        (0.5 * dur, 0.05), (dur, 0.05)])
    spec = WindSpec([AnemometerSpec(f"anemo_{k}", 300.0 + 300.0 * k, azimuth_deg=30.0 * k)
                     for k in range(N_ANEMO)], ((0.0, 7.0),), ((0.0, 278.0),), 0.1, fs_hz=WIND_HZ)
    res = synthesize(name="wind_cost", duration_s=dur, sensor_ids=ids, x_m=xs, fs_hz=FS,
                     viv=[viv], seed=3, wind=spec)
    write_scenario(res, path, block_s=0.1)


def child(bag: str, plain: str, wind: str, inner: int) -> None:
    """Replays in this process, alternating without and with the anemometers, ``inner`` times
    each: the least CPU time of each and their advisory changes, as a JSON line (in one process
    the two see the same caches and the same load, which fresh processes on a shared machine
    do not)."""
    from vivride_ros.replay import replay
    from vivride_ros.settings import load_node_yaml

    out: dict[str, dict] = {}
    for _ in range(inner):
        for name, sensors in (("without", plain), ("with", wind)):
            settings = load_node_yaml(None, {"sensors_file": sensors})
            cpu = time.process_time()
            res = replay(bag, settings)
            cpu = time.process_time() - cpu
            best = out.setdefault(name, {"cpu_s": math.inf, "data_s": res.end_s - res.start_s,
                                         "changes": [[c.t, c.level] for c in res.changes]})
            best["cpu_s"] = min(best["cpu_s"], cpu)
    print(json.dumps(out))


def decompose_child(bag: str, plain: str, wind: str, inner: int) -> None:
    """The anemometers' share of a replay, piece by piece, each the least of ``inner`` tries:
    reading (the recording read with the anemometer topics set aside, less it read without
    them: short reads, alternating), and the wind branch's own calls inside a replay
    (taking the set-aside runs, decoding and judging them, the statistics and the watch),
    timed around each call, and the replay's check at every step of how many messages the
    reader holds back (``SideMessages.held``); against the replay without anemometers. On a
    loaded machine the difference of two whole replays drowns in the load; these pieces do
    not."""
    from vivride_ros.bag.mcap_io import SideMessages, read_batches
    from vivride_ros.replay import replay, replay_runtime
    from vivride_ros.settings import load_node_yaml

    pt = time.process_time
    base_topics = ["/vivride/acceleration"]
    wind_topics = [f"/deck/anemo_{k}/wind" for k in range(N_ANEMO)]
    read = {"without": math.inf, "with": math.inf}
    for _ in range(3 * inner):
        for name in read:
            side = SideMessages(wind_topics) if name == "with" else None
            c = pt()
            for _m in read_batches(bag, topics=base_topics + (wind_topics if side else []),
                                   side=side):
                pass
            if side is not None:
                side.take()
            read[name] = min(read[name], pt() - c)
    replay_cpu = math.inf
    branch = held = math.inf
    spent = [0.0, 0.0]  # (the wind branch's calls, the replay's check of what is held back)
    depth = [0]

    def timed(fn, k=0):  # noqa: ANN001, ANN202
        def run(*a, **kw):  # noqa: ANN002, ANN003, ANN202
            if depth[0]:  # (a call inside a timed one: counted once)
                return fn(*a, **kw)
            depth[0] += 1
            c0 = pt()
            try:
                return fn(*a, **kw)
            finally:
                spent[k] += pt() - c0
                depth[0] -= 1
        return run

    # the replay's check at every step of what the reader holds back (properties)
    for name in ("held", "held_at_most"):
        prop = getattr(SideMessages, name, None)
        if isinstance(prop, property):
            setattr(SideMessages, name, property(timed(prop.fget, 1)))
    for _ in range(inner):
        settings = load_node_yaml(None, {"sensors_file": plain})
        c = pt()
        replay(bag, settings)
        replay_cpu = min(replay_cpu, pt() - c)
        settings = load_node_yaml(None, {"sensors_file": wind})
        rt = replay_runtime(settings)
        pipe, mon = rt.pipeline, rt.pipeline.wind
        spent[:] = [0.0, 0.0]
        pipe.add_serialized_wind_batch = timed(pipe.add_serialized_wind_batch)
        pipe.add_serialized_wind = timed(pipe.add_serialized_wind)
        mon.update = timed(mon.update)
        mon.events = timed(mon.events)
        replay(bag, settings, runtime=rt)
        branch = min(branch, spent[0])
        held = min(held, spent[1])
    print(json.dumps({"replay_without_s": replay_cpu, "read_without_s": read["without"],
                      "read_with_s": read["with"], "branch_s": branch, "held_s": held}))


def branch_child(repeat: int) -> None:
    """The wind branch alone: 4 anemometers x 20 Hz as serialized Vector3Stamped, given one by
    one (as the node's subscriptions give them), 20 min of data, an update every 5 s: CPU per
    update of the decoding and judging (``WindInput.flush``) and of the statistics, health and
    watches (``WindMonitor.update``), each the least of ``repeat`` passes, as a JSON line."""
    import numpy as np

    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.wind.config import AnemometerConfig
    from vivride_ros.wind.monitor import WindMonitor, WindParams

    ensure_ros_environment()
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import serialize_message

    cfgs = [AnemometerConfig(f"anemo_{k}", f"/a{k}", 300.0 * k, 30.0 * k)
            for k in range(N_ANEMO)]
    t0, n = 1.767e9, int(WIND_HZ * 1200)
    rng = np.random.default_rng(1)
    datas = []
    for i in range(n):
        m = Vector3Stamped()
        m.header.frame_id = "anemo_0"
        ts = t0 + i / WIND_HZ
        m.header.stamp.sec, m.header.stamp.nanosec = int(ts), int(round((ts % 1) * 1e9))
        m.vector.x, m.vector.y, m.vector.z = 7.0 + float(rng.normal(0, 0.7)), 1.0, 0.0
        datas.append(serialize_message(m))
    received = (t0 + np.arange(n) / WIND_HZ + 0.01).tolist()
    per = int(WIND_HZ * 5)
    best = {"flush_ms": math.inf, "update_ms": math.inf}
    pt = time.process_time
    for _ in range(repeat):
        mon = WindMonitor(cfgs, WindParams(), deck_axis_azimuth_deg=8.0, resolve=lambda x: x)
        add = mon.input.add_serialized
        spent = {"flush_ms": 0.0, "update_ms": 0.0}
        for u in range(n // per):
            for i in range(u * per, (u + 1) * per):
                for k in range(N_ANEMO):
                    add(datas[i], f"/a{k}", "geometry_msgs/msg/Vector3Stamped", received[i])
            c = pt()
            mon.input.flush()
            spent["flush_ms"] += pt() - c
            c = pt()
            mon.update(t0 + (u + 1) * 5.0)
            spent["update_ms"] += pt() - c
        for key in best:
            best[key] = min(best[key], spent[key] / (n // per) * 1e3)
    print(json.dumps(best))


def branch(repeat: int, other: Path | None) -> None:
    codes = {"this": None} if other is None else {"other": str(other), "this": None}
    print(f"\n## the wind branch alone: 4 anemometers x 20 Hz one by one, an update every 5 s, "
          f"CPU per update, least of {repeat} passes (alternating versions {repeat} times)")
    got: dict[str, dict[str, float]] = {}
    for _ in range(repeat):
        for code, path in codes.items():
            env = dict(os.environ)
            env.pop("VIVRIDE_BENCH_CODE", None)
            if path is not None:
                env["VIVRIDE_BENCH_CODE"] = path
            out = subprocess.run([sys.executable, __file__, "--branch-child", "2"],
                                 capture_output=True, text=True, check=True, env=env)
            d = json.loads(out.stdout.strip().splitlines()[-1])
            g = got.setdefault(code, {k: math.inf for k in d})
            for k, v in d.items():
                g[k] = min(g[k], v)
    for code, path in codes.items():
        label = "this" if path is None else f"{Path(path).name} (--compare-with)"
        g = got[code]
        print(f"  {label:<24} decode and judge {g['flush_ms']:.3f} ms, statistics and health "
              f"{g['update_ms']:.3f} ms per update")


def decompose(minutes: float, inner: int, tmp: Path, other: Path | None = None,
              repeat: int = 1) -> None:
    plain, wind = sensors_files(tmp)
    bag = Path(tempfile.gettempdir()) / f"vivride_bench_wind_cost_{minutes:g}min.mcap"
    if not bag.exists():
        make_recording(bag, minutes)
    codes = {"this": None} if other is None else {"other": str(other), "this": None}
    got: dict[str, dict[str, float]] = {}
    for _ in range(repeat):  # (the versions' processes alternating)
        for code, path in codes.items():
            env = dict(os.environ)
            env.pop("VIVRIDE_BENCH_CODE", None)
            if path is not None:
                env["VIVRIDE_BENCH_CODE"] = path
            out = subprocess.run([sys.executable, __file__, "--decompose-child", str(bag),
                                  str(plain), str(wind), str(inner)], capture_output=True,
                                 text=True, check=True, env=env)
            d = json.loads(out.stdout.strip().splitlines()[-1])
            g = got.setdefault(code, {k: math.inf for k in d})
            for k, v in d.items():
                g[k] = min(g[k], v)
    print(f"\n## replay, piece by piece ({minutes:g} min, least of {inner} tries each in "
          f"{repeat} process(es) per version): the anemometers' reading and the wind branch's "
          f"calls against the replay without anemometers (target < 5 %)")
    for code, path in codes.items():
        d = got[code]
        label = "this" if path is None else f"{Path(path).name} (--compare-with)"
        reading = d["read_with_s"] - d["read_without_s"]
        total = reading + d["branch_s"] + d["held_s"]
        print(f"  {label:<24} replay without {d['replay_without_s']:.3f} s CPU; reading "
              f"{reading * 1e3:.0f} ms ({d['read_without_s']:.3f} -> {d['read_with_s']:.3f} s) "
              f"+ the wind branch {d['branch_s'] * 1e3:.0f} ms + the held-back check "
              f"{d['held_s'] * 1e3:.1f} ms = {total * 1e3:.0f} ms, "
              f"{100 * total / d['replay_without_s']:+.1f} %")


def replay_side_by_side(minutes: float, repeat: int, tmp: Path, other: Path | None = None,
                        inner: int = 3) -> None:
    plain, wind = sensors_files(tmp)
    bag = Path(tempfile.gettempdir()) / f"vivride_bench_wind_cost_{minutes:g}min.mcap"
    if not bag.exists():
        print(f"writing {bag} ...", flush=True)
        make_recording(bag, minutes)
    codes = {"this": None} if other is None else {"other": str(other), "this": None}
    runs: dict[tuple[str, str], list[dict]] = {}
    for k in range(repeat):
        for code, path in codes.items():
            env = dict(os.environ)
            env.pop("VIVRIDE_BENCH_CODE", None)
            if path is not None:
                env["VIVRIDE_BENCH_CODE"] = path
            out = subprocess.run([sys.executable, __file__, "--child", str(bag), str(plain),
                                  str(wind), str(inner)],
                                 capture_output=True, text=True, check=True, env=env)
            got = json.loads(out.stdout.strip().splitlines()[-1])
            for name in ("without", "with"):
                runs.setdefault((code, name), []).append(got[name])
    data_s = runs[("this", "with")][0]["data_s"]
    changes = {key: r[0]["changes"] for key, r in runs.items()}
    same = all(c == changes[("this", "without")] for c in changes.values())
    print(f"\n## replay: {data_s / 60:.0f} min of 8 sensors x 100 Hz blocks (10/s each) + 4 "
          f"anemometers x 20 Hz in one recording, best of {repeat} processes x "
          f"{inner} replays each (alternating without/with in each process)")
    print(f"  {'code':<24} {'without s':>9} {'with s':>9} {'added':>8}  (target < 5 %)")
    for code, path in codes.items():
        a = min(r["cpu_s"] for r in runs[(code, "without")])
        b = min(r["cpu_s"] for r in runs[(code, "with")])
        label = "this" if path is None else f"{Path(path).name} (--compare-with)"
        print(f"  {label:<24} {a:9.2f} {b:9.2f} {100 * (b / a - 1):+7.1f} %  "
              f"({data_s / a:.0f}x / {data_s / b:.0f}x real time)")
    print(f"  advisory changes equal in all runs: {same} ({len(changes[('this', 'with')])} changes)")


def main() -> int:
    if len(sys.argv) == 3 and sys.argv[1] == "--branch-child":
        branch_child(int(sys.argv[2]))
        return 0
    if len(sys.argv) == 6 and sys.argv[1] == "--decompose-child":
        decompose_child(sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5]))
        return 0
    if len(sys.argv) == 6 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], sys.argv[4], int(sys.argv[5]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--live-seconds", type=float, default=90.0)
    ap.add_argument("--replay-minutes", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3, help="processes per version")
    ap.add_argument("--inner", type=int, default=3,
                    help="replays without and with the anemometers per process")
    ap.add_argument("--skip-live", action="store_true")
    ap.add_argument("--branch", action="store_true",
                    help="the wind branch alone (decoding, judging, statistics) per update, "
                         "side by side with --compare-with")
    ap.add_argument("--decompose", action="store_true",
                    help="the replay's anemometer cost piece by piece (robust to load), side "
                         "by side with --compare-with, --repeat processes per version")
    ap.add_argument("--rounds", type=int, default=2, help="live runs per version and case")
    ap.add_argument("--skip-replay", action="store_true")
    ap.add_argument("--compare-with", type=Path, default=None,
                    help="another version's code (a directory holding vivride_ros/): its "
                         "replays beside this one's")
    args = ap.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.branch:
            branch(args.repeat, args.compare_with)
        if args.decompose:
            decompose(args.replay_minutes, args.inner, tmp, args.compare_with, args.repeat)
        if not args.skip_replay:
            replay_side_by_side(args.replay_minutes, args.repeat, tmp, args.compare_with,
                                args.inner)
        if not args.skip_live:
            live(args.live_seconds, tmp, args.compare_with, args.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
