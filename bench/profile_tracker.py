"""Where the tracker's update spends its time (issue 24): bench_worker.py's 16-channel recording
(16 sensors x 100 Hz blocks, a 0.328 Hz lock-in at 0.09 m from 30 s on, 180 s) replayed with the
tracker's parts timed (CPU time, ``time.process_time``; one BLAS thread), and the median and mean
of each part over the full updates that pick peaks, in ms per update; also the median full
update (``Pipeline.step``) and the tracker's share of it. ``--reference REV`` runs the same
replay with the ``vivride_ros`` of a git revision too (extracted with ``git archive``), the two
alternating ``--repeat`` times in fresh processes, the best (smallest total) of each printed side
by side.

    nice .venv/bin/python bench/profile_tracker.py [--reference 58fa036] [--repeat 3]
"""

from __future__ import annotations

import argparse
import collections
import json
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: (owner, attribute, label) of the timed parts: methods of the tracker and its buffers, and
#: functions as the tracker module names them (so that only the tracker's calls are timed)
PARTS = [
    ("tracker:VivTracker", "update", "update (whole)"),
    ("tracker:VivTracker", "_collect", "windows and health (_collect)"),
    ("buffer:SensorBuffer", "window_with_mask", "  buffers' window_with_mask"),
    ("tracker:", "clip_spikes_many", "  spike clipping"),
    ("tracker:", "_flat_or_saturated_many", "  flat/saturated"),
    ("tracker:VivTracker", "_peaks", "spectra, peaks, fits (_peaks)"),
    ("tracker:", "windowed_rows", "  detrended Hann rows"),
    ("tracker:", "spectral_peaks", "  peak picking"),
    ("tracker:VivTracker", "_shape_at", "  deflection shapes (_shape_at, all callers)"),
    ("tracker:VivTracker", "_measure_shapes", "  shapes batched (_measure_shapes, in all)"),
    ("tracker:VivTracker", "_modal_fit", "  modal fits (_modal_fit)"),
    ("tracker:", "envelope_cv", "  envelope steadiness"),
    ("tracker:VivTracker", "_associate", "association, history, states (_associate)"),
    ("tracker:VivTracker", "_result", "result (_result)"),
]


def child(code_root: str, bag: str, sensors: str) -> None:
    """Replay with the ``vivride_ros`` under ``code_root``, timing :data:`PARTS`; print JSON."""
    sys.path.insert(0, code_root)
    from vivride_ros.blas import single_thread_blas

    single_thread_blas()
    import importlib

    from vivride_ros import pipeline as P
    from vivride_ros.replay import replay
    from vivride_ros.ros.env import ensure_ros_environment
    from vivride_ros.settings import load_node_yaml

    ensure_ros_environment()
    cur: dict[str, float] = collections.defaultdict(float)
    per: dict[str, list[float]] = collections.defaultdict(list)
    idle: dict[str, list[float]] = collections.defaultdict(list)
    steps: list[float] = []

    def wrap(owner: object, name: str, label: str, whole: bool = False) -> None:
        f0 = getattr(owner, name)

        def timed(*a, **k):  # noqa: ANN002, ANN003, ANN202
            if whole:
                cur.clear()
            t = time.process_time()
            try:
                return f0(*a, **k)
            finally:
                cur[label] += time.process_time() - t
                if whole and any(lb.startswith("spectra") for lb in cur):
                    for lb, v in cur.items():
                        per[lb].append(v)
                elif whole:  # no peaks picked: windows filling (or too few sensors)
                    for lb, v in cur.items():
                        idle[lb].append(v)
        setattr(owner, name, timed)

    for where, name, label in PARTS:
        mod, _, cls = where.partition(":")
        m = importlib.import_module(f"vivride_ros.estimation.{mod}")
        owner = getattr(m, cls) if cls else m
        if hasattr(owner, name):  # (a part the other tree does not have: not timed there)
            wrap(owner, name, label, whole=name == "update")
    step0 = P.Pipeline.step

    def step(*a, **k):  # noqa: ANN002, ANN003, ANN202
        t = time.process_time()
        try:
            return step0(*a, **k)
        finally:
            steps.append(time.process_time() - t)
    P.Pipeline.step = step
    replay(bag, load_node_yaml(None, {"sensors_file": sensors}))
    n = len(per["update (whole)"])
    m = len(idle["update (whole)"])
    print(json.dumps({"n": n, "step_ms": 1e3 * statistics.median(steps), "idle_n": m,
                      "idle": {lb: 1e3 * statistics.median(v + [0.0] * (m - len(v)))
                               for lb, v in idle.items()},
                      "parts": {lb: [1e3 * statistics.median(v + [0.0] * (n - len(v))),
                                     1e3 * sum(v) / max(n, 1)] for lb, v in per.items()}}))


def recording(tmp: Path) -> tuple[Path, Path]:
    """bench_worker.py's 16-channel recording, --quick length (180 s)."""
    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "bench"))
    import numpy as np

    from bench_replay import sensors_yaml
    from vivride_ros.scenarios.synth import SinusoidalMode, VivComponent, synthesize
    from vivride_ros.scenarios.writer import write_scenario

    span, n, dur = 1650.0, 16, 180.0
    ids = [f"s{i}" for i in range(n)]
    xs = np.linspace(0.05, 0.95, n) * span
    viv = VivComponent(SinusoidalMode(0.328, 8, span),
                       [(0.0, 0.0), (10.0, 0.0), (30.0, 0.09), (dur, 0.09)])
    res = synthesize(name="bench16", duration_s=dur, sensor_ids=ids, x_m=xs, fs_hz=100.0,
                     viv=[viv], seed=2)
    bag = tmp / "bench16.mcap"
    write_scenario(res, bag, block_s=0.1)
    return bag, sensors_yaml(tmp / "sensors.yaml", ids, xs)


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child(sys.argv[2], sys.argv[3], sys.argv[4])
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--reference", help="a git revision to time alongside this tree")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each, the best is kept")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        from bench_worker import reference_tree  # (bench/ is this script's directory)

        trees = {"this tree": ROOT}
        if args.reference:
            trees = {args.reference: reference_tree(args.reference, tmp), **trees}
        bag, sensors = recording(tmp)
        best: dict[str, dict] = {}
        for _ in range(args.repeat):
            for name, root in trees.items():
                out = subprocess.run([sys.executable, __file__, "--child", str(root), str(bag),
                                      str(sensors)], capture_output=True, text=True, check=True)
                r = json.loads(out.stdout.strip().splitlines()[-1])
                if name not in best or (r["parts"]["update (whole)"][1]
                                        < best[name]["parts"]["update (whole)"][1]):
                    best[name] = r
    names = list(best)
    print(f"16 channels x 100 Hz, 180 s; CPU ms per full update that picks peaks "
          f"({best[names[-1]]['n']} updates), median / mean; best of {args.repeat}")
    print(f"{'':46s}" + "".join(f"{n:>22s}" for n in names))
    for _, _, label in PARTS:
        print(f"{label:46s}" + "".join(
            f"{best[n]['parts'].get(label, [0.0, 0.0])[0]:10.3f} /{best[n]['parts'].get(label, [0.0, 0.0])[1]:8.3f}"
            for n in names))
    print(f"updates that pick no peak (windows filling: {best[names[-1]]['idle_n']}), median ms:")
    for label in ("update (whole)", "windows and health (_collect)", "  buffers' window_with_mask"):
        print(f"{label:46s}" + "".join(f"{best[n]['idle'].get(label, 0.0):19.3f}   " for n in names))
    print(f"{'full update (Pipeline.step, median, all)':46s}"
          + "".join(f"{best[n]['step_ms']:19.3f}   " for n in names))
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "bench"))
    sys.exit(main())
