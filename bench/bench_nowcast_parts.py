"""Where the safety path's time goes, per function, the reference code and this tree side by
side (issue 24): bench_worker's 16-channel recording (``--quick``: 3 min, a 0.328 Hz lock-in at
0.09 m from 30 s on) replayed with CPU-time counters (``time.process_time``) around the full
update, the safety step and the nowcast's parts; the reference and this tree alternately, each
``--repeat`` times in fresh processes, the least CPU time per call of each function kept. Per
call means, not medians: on the shared machine the medians of whole steps move by 15-30 %
between runs, a per-function mean over 37 updates less so (the parts neither tree changed show
the noise: compare them). The row ``(gc)`` is the cyclic garbage collector's CPU time (all
generations; one full collection of the process's ~80 000 objects costs 50-70 ms here).

    nice .venv/bin/python bench/bench_nowcast_parts.py [--reference REV] [--repeat N]
"""

from __future__ import annotations

import argparse
import collections
import gc
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

#: (module, class or None, function): the timed functions; absent ones are skipped (the two
#: trees differ in which exist)
TIMED = [
    ("vivride_ros.pipeline", "Pipeline", "step"),
    ("vivride_ros.pipeline", "Pipeline", "_safety_step"),
    *(("vivride_ros.pipeline", "Pipeline", name) for name in ("flush", "_statuses", "_decide")),
    ("vivride_ros.estimation.tracker", "VivTracker", "update"),
    ("vivride_ros.estimation.tracker", "VivTracker", "combine_now"),
    ("vivride_ros.estimation.tracker", "VivTracker", "recent_windows"),
    *(("vivride_ros.estimation.nowcast", "Nowcaster", name) for name in
      ("refresh", "_plan", "_split_close", "estimate", "_component_now",
       "_support_and_neighbours", "_group_variance", "_band_rows", "_refit_onset")),
    *(("vivride_ros.estimation.nowcast", None, name) for name in
      ("sensor_noise", "sensors_noise", "recent_peaks", "recent_spectrum", "estimator_variance",
       "estimator_variance_rows", "_design", "response_power", "_despike", "reexclude",
       "band_rows", "combine_sensor_amplitudes", "combine_sensor_amplitudes_many",
       "growth_terms", "sensor_terms")),
]


def child(code_root: str, bag: str, sensors: str) -> None:
    """Replay ``bag`` once with the ``vivride_ros`` under ``code_root``, the functions of
    ``TIMED`` counted; print one JSON line (CPU seconds and calls per function)."""
    sys.path.insert(0, code_root)
    import importlib

    from vivride_ros.replay import replay
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.settings import load_node_yaml

    ensure_ros_environment()
    spent: dict[str, float] = collections.defaultdict(float)
    calls: collections.Counter[str] = collections.Counter()
    for mod, cls, name in TIMED:
        owner = importlib.import_module(mod)
        owner = getattr(owner, cls) if cls else owner
        f = getattr(owner, name, None)
        if f is None:
            continue

        def timed(*a, _f=f, _n=name, **k):  # noqa: ANN002, ANN003, ANN202
            t = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                spent[_n] += time.process_time() - t
                calls[_n] += 1
        setattr(owner, name, timed)
    settings = load_node_yaml(None, {"sensors_file": sensors})
    started: list[float] = []

    def collecting(phase: str, info: dict) -> None:  # the cyclic collector's CPU time, "(gc)"
        if phase == "start":
            started.append(time.process_time())
        elif started:
            spent["(gc)"] += time.process_time() - started.pop()
            calls["(gc)"] += 1
    gc.callbacks.append(collecting)
    t = time.process_time()
    replay(Path(bag), settings)
    print(json.dumps({"cpu_s": time.process_time() - t, "spent": spent, "calls": calls}))


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(*sys.argv[2:5])
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", default="58fa036", help="git revision to compare with")
    ap.add_argument("--repeat", type=int, default=5, help="runs of each, the least kept")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from vivride_ros.blas import single_thread_blas

    single_thread_blas()  # (one BLAS thread here and in the children)
    import numpy as np

    from bench_replay import sensors_yaml
    from bench_worker import reference_tree
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize
    from vivride_ros.scenarios.writer import write_scenario

    ensure_ros_environment()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        trees = {"old": reference_tree(args.reference, tmp), "new": ROOT}
        # bench_worker's 16-channel recording, --quick
        span, n, dur = 1650.0, 16, 180.0
        ids = [f"s{i}" for i in range(n)]
        xs = np.linspace(0.05, 0.95, n) * span
        viv = VivComponent(SinusoidalMode(0.328, 8, span),
                           [(0.0, 0.0), (10.0, 0.0), (30.0, 0.09), (dur, 0.09)])
        bag = tmp / "bench16.mcap"
        write_scenario(synthesize(name="bench16", duration_s=dur, sensor_ids=ids, x_m=xs,
                                  fs_hz=100.0, viv=[viv], seed=2), bag, block_s=0.1)
        sensors = sensors_yaml(tmp / "sensors.yaml", ids, xs)
        best: dict[str, dict[str, float]] = {"old": {}, "new": {}}
        counts: dict[str, dict[str, int]] = {"old": {}, "new": {}}
        for _ in range(args.repeat):
            for name, root in trees.items():
                out = subprocess.run([sys.executable, __file__, "--child", str(root), str(bag),
                                      str(sensors)], capture_output=True, text=True)
                if out.returncode:
                    raise SystemExit(f"replay with {root} failed:\n{out.stderr[-2000:]}")
                r = json.loads(out.stdout.strip().splitlines()[-1])
                for k, v in r["spent"].items():
                    per = v / r["calls"][k]
                    best[name][k] = min(best[name].get(k, per), per)
                    counts[name][k] = r["calls"][k]
                best[name]["(replay)"] = min(best[name].get("(replay)", r["cpu_s"]), r["cpu_s"])
    print(f"reference {args.reference} (old) and this tree (new): CPU time per call, ms, the "
          f"least of {args.repeat} runs each (calls in brackets)")
    keys = sorted(set(best["old"]) | set(best["new"]), key=lambda k: -best["old"].get(k, 0.0))
    for k in keys:
        cells = [f"{1e3 * best[t][k]:9.3f} ({counts[t].get(k, 1):4d})" if k in best[t]
                 else f"{'-':>9s}       " for t in ("old", "new")]
        print(f"  {k:26s} {cells[0]}  {cells[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
