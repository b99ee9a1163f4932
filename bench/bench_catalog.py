"""Benchmark of `vivride catalog` (issue 11), measured side by side in one run:

1. Scaling: the same archive (8 sensors x 100 Hz AccelerationBlocks, 10 blocks/s per sensor,
   many files, two lock-ins) catalogued by a LocalCluster of 1 and of 2 worker processes (one
   thread each), alternately (--repeat), end to end (scan, slices, stitch): the speed-up (target
   >= 1.7x on this 2-core machine).
2. Memory: the peak RSS of every worker process (a fresh cluster per run) for two archive
   lengths (one and two times --hours): bounded and independent of the archive's length.
3. Per-worker throughput: data time kept per second of task time on a worker (warm-ups and
   reruns included), as a ratio to real time; and the data time replayed per task second (the
   pipeline's own rate, warm-ups counted as data).
4. Projection from the measured per-worker rate: the wall time of one bridge-year (8 sensors x
   100 Hz) on this machine's workers and of 10 bridge-years on a 64-core cluster, at this run's
   slice length and at the default (1800 s: less warm-up per kept second).

    .venv/bin/python bench/bench_catalog.py [--hours 1] [--slice-s 900] [--repeat 1]
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from vivride_ros.blas import single_thread_blas  # noqa: E402

single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

N_SENSORS = 8
FS = 100.0
SPAN = 1650.0
YEAR_S = 365.25 * 86400.0


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_archive(tmp: Path, hours: float, name: str, events: bool = True) -> tuple[Path, Path]:
    from vivride_ros.scenarios.archive import write_archive

    ids = [f"s{i}" for i in range(N_SENSORS)]
    xs = list(np.linspace(0.12, 0.88, N_SENSORS) * SPAN)
    dur = hours * 3600.0
    t = time.perf_counter()
    a = write_archive(tmp / name, duration_s=dur, file_s=600.0, gap_s=None, fs_hz=FS,
                      events=((0.328, 0.25, 0.3 * dur), (0.276, 0.2, 0.7 * dur)) if events else (),
                      dead_sensor=None, sensors=(ids, xs), block_s=0.1)
    sensors = tmp / "sensors.yaml"
    sensors.write_text("sensors:\n" + "".join(f"  - {{id: {s}, x_m: {x:.2f}, axes: [z]}}\n"
                                              for s, x in zip(ids, xs)))
    print(f"  {name}: {hours:g} h in {len(a.files)} files written in {time.perf_counter() - t:.0f} s")
    return tmp / name, sensors


def sequential(reference: Path, sensors: Path) -> tuple[list, float]:
    """Update rows of one `replay` of the whole archive (its reference file), and its time."""
    from vivride_ros.catalog.tasks import row_of
    from vivride_ros.replay import replay
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    rt = build_pipeline(load_node_yaml(None, {"sensors_file": str(sensors)}))
    vehicles = tuple(rt.settings["vehicles"])
    rows: list = []
    t = time.perf_counter()
    replay(reference, rt.settings, runtime=rt, on_step=lambda o: rows.append(row_of(o, vehicles)))
    return rows, time.perf_counter() - t


def compare(rows: list, got: list, events: bool = True) -> str:
    """How the catalogue's rows and events compare with the sequential replay's."""
    if len(rows) != len(got):  # compare the steps both have, and say which are not
        ta = {r["time_unix_s"]: r for r in rows}
        tb = {r["time_unix_s"]: r for r in got}
        only_a, only_b = sorted(set(ta) - set(tb)), sorted(set(tb) - set(ta))
        common = sorted(set(ta) & set(tb))
        return (f"{len(got)} rows against {len(rows)} (steps only in the replay: "
                f"{[(round(t, 1), ta[t]['full_update']) for t in only_a[:3]]}, only in the "
                f"catalogue: {[(round(t, 1), tb[t]['full_update']) for t in only_b[:3]]}); on the "
                + compare([ta[t] for t in common], [tb[t] for t in common], events=False)
                + "; " + compare_events(rows, got))
    worst = 0.0
    exact = 0
    for a, b in zip(rows, got):
        same = True
        for k, x in a.items():
            y = b[k]
            if isinstance(x, float):
                if math.isnan(x) and math.isnan(y):
                    continue
                if x != y:
                    same = False
                    worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
            elif x != y:
                return (f"DIFFERENT: {k} at {a['time_unix_s']:.1f}: {x!r} against {y!r}"
                        + ("; " + compare_events(rows, got) if events else ""))
        exact += same
    return (f"{exact} of {len(rows)} common rows bit for bit, largest relative float "
            f"difference {worst:.1e}" + ("; " + compare_events(rows, got) if events else ""))


def compare_events(rows: list, got: list) -> str:
    from vivride_ros.catalog.events import extract_events

    ev_a = extract_events(rows, ("sedan", "truck", "van", "bus"), 5.0)
    ev_b = extract_events(got, ("sedan", "truck", "van", "bus"), 5.0)
    same_ev = len(ev_a) == len(ev_b) and all(
        (x["start_unix_s"], x["end_unix_s"], x["max_level"], x["bridge_mode_index"],
         x["closure_s"], x["speed_limit_s"]) ==
        (y["start_unix_s"], y["end_unix_s"], y["max_level"], y["bridge_mode_index"],
         y["closure_s"], y["speed_limit_s"])
        for x, y in zip(ev_a, ev_b))
    worst = max((abs(x[k] - y[k]) / max(abs(x[k]), abs(y[k]), 1e-300)
                 for x, y in zip(ev_a, ev_b) for k in ("peak_amplitude_m", "frequency_hz",
                                                       "mean_amplitude_m")), default=0.0)
    return (f"events (boundaries, levels, modes, restriction times) "
            f"{'equal' if same_ev else 'DIFFERENT'} ({len(ev_a)}), peaks within {worst:.1e}")


def catalog(path: Path, sensors: Path, workers: int, slice_s: float) -> dict[str, float]:
    from distributed import Client, LocalCluster

    from vivride_ros.catalog.engine import run_catalog
    from vivride_ros.catalog.tasks import SettingsSpec

    cluster = LocalCluster(n_workers=workers, processes=True, threads_per_worker=1,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    try:
        spec = SettingsSpec(None, (("sensors_file", str(sensors)),))
        t = time.perf_counter()
        run = run_catalog([str(path)], spec, client, progress=None, slice_s=slice_s)
        wall = time.perf_counter() - t
        rss = client.run(_peak_rss_mb)
        catalog.last_rows = run.rows  # type: ignore[attr-defined]
    finally:
        client.close()
        cluster.close()
    kept = sum(f.last_ns - f.first_ns for f in run.archive.files) * 1e-9
    return {"wall_s": wall, "task_s": run.task_s, "replayed_s": run.replayed_s, "kept_s": kept,
            "rss_mb": max(rss.values()), "slices": run.slices, "reruns": len(run.reruns),
            "events": sum(1 for _ in _events(run))}


def _events(run) -> list:  # noqa: ANN001
    from vivride_ros.catalog.events import extract_events

    return extract_events(run.rows, ("sedan", "truck", "van", "bus"), 5.0)


def _dur(s: float) -> str:
    return f"{s / 3600:.1f} h" if s >= 3600 else f"{s / 60:.1f} min"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0, help="the shorter archive (the longer "
                    "one is twice as long; default 1 h)")
    ap.add_argument("--slice-s", type=float, default=900.0)
    ap.add_argument("--repeat", type=int, default=1, help="alternating 1/2-worker pairs")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("writing the archives")
        short, sensors = make_archive(tmp, args.hours, "short")
        long_, _ = make_archive(tmp, 2 * args.hours, "long")
        print(f"\n1. scaling on the {2 * args.hours:g} h archive ({args.slice_s:g} s slices)")
        one, two = [], []
        for _ in range(args.repeat):
            one.append(catalog(long_, sensors, 1, args.slice_s))
            two.append(catalog(long_, sensors, 2, args.slice_s))
            print(f"  1 worker: {one[-1]['wall_s']:.1f} s, 2 workers: {two[-1]['wall_s']:.1f} s "
                  f"({one[-1]['slices']} slices, {one[-1]['reruns']} run on, "
                  f"{one[-1]['events']} events)")
        rows, seq_s = sequential(long_.parent / f"{long_.name}_reference.mcap", sensors)
        print(f"  one sequential replay of the whole archive: {seq_s:.1f} s; the 2-worker "
              f"catalogue against it: {compare(rows, catalog.last_rows)}")  # type: ignore[attr-defined]
        ex = catalog(long_, sensors, 2, math.inf)
        print(f"  --slice-s inf (one task from the start: exact by construction): "
              f"{ex['wall_s']:.1f} s; against one replay: "
              f"{compare(rows, catalog.last_rows)}")  # type: ignore[attr-defined]
        w1 = float(np.median([r["wall_s"] for r in one]))
        w2 = float(np.median([r["wall_s"] for r in two]))
        print(f"  speed-up 2 vs 1 worker: {w1 / w2:.2f}x (target >= 1.7x)")
        quiet, _ = make_archive(tmp, 2 * args.hours, "quiet", events=False)
        q1 = catalog(quiet, sensors, 1, args.slice_s)
        q2 = catalog(quiet, sensors, 2, args.slice_s)
        rows_q, _ = sequential(quiet.parent / f"{quiet.name}_reference.mcap", sensors)
        print(f"  the same length without VIV: 1 worker {q1['wall_s']:.1f} s, 2 workers "
              f"{q2['wall_s']:.1f} s ({q1['reruns']} run on): speed-up {q1['wall_s'] / q2['wall_s']:.2f}x;"
              f" against one replay: {compare(rows_q, catalog.last_rows)}")  # type: ignore[attr-defined]
        print(f"\n2. peak RSS per worker (fresh 2-worker clusters)")
        s2 = catalog(short, sensors, 2, args.slice_s)
        print(f"  {args.hours:g} h archive: {s2['rss_mb']:.0f} MB; {2 * args.hours:g} h archive: "
              f"{two[0]['rss_mb']:.0f} MB (ratio {two[0]['rss_mb'] / s2['rss_mb']:.2f}; "
              f"bounded by the slice, not the archive)")
        print("\n3. per-worker throughput (1-worker run, task time on the worker)")
        r = one[0]
        eff = r["kept_s"] / r["task_s"]
        pure = r["replayed_s"] / r["task_s"]
        print(f"  catalogued data per task second: {eff:.0f}x real time; replayed data (warm-ups "
              f"counted as data) per task second: {pure:.0f}x")
        overhead_default = (1800.0 + 480.0 + 110.0) / 1800.0
        eff_default = pure / overhead_default
        print(f"  at the default 1800 s slices (read {overhead_default:.2f}x the kept data, no "
              f"rerun): about {eff_default:.0f}x real time")
        print("\n4. projection from the measured per-worker rate")
        for label, rate in ((f"{args.slice_s:g} s slices (measured)", eff),
                            ("1800 s slices (projected)", eff_default)):
            print(f"  {label}: one bridge-year (8 x 100 Hz) on 1 worker {_dur(YEAR_S / rate)}, "
                  f"on this machine's 2 workers {_dur(YEAR_S / rate / (w1 / w2))}; "
                  f"10 bridge-years on 64 cores {_dur(10 * YEAR_S / (rate * 64))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
