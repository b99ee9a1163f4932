"""Benchmark of `vivride catalog` (issues 11 and 22), measured side by side in one run:

1. Scaling: the same archive (8 sensors x 100 Hz AccelerationBlocks, 10 blocks/s per sensor,
   many files, two lock-ins) catalogued by a LocalCluster of 1 and of 2 worker processes (one
   thread each), alternately (--repeat), end to end (scan, conflict check, slices, stitch): the
   speed-up (target >= 1.7x on an idle 2-core machine), and the equivalence rule
   (``vivride_ros.catalog.equivalence``) against one sequential replay, for the 2-worker
   catalogue, --slice-s inf (exact) and the same length without VIV. Per sensor layout
   (--layout, LAYOUTS: "blind", the node blind to V9 throughout, so a restriction is held to
   the next lock-in and the end and slices run on for it; "seeing", every mode observed, the
   startup layout check's verdict printed; default both, side by side), with the phase table
   of each run (first passes, run-ons, baselines: tasks, wall and CPU time on the workers,
   data replayed; the client's phases and the stitch's CPU time; the workers' idle time).
2. Memory: the peak RSS of every worker process (a fresh cluster per run) for two archive
   lengths (one and two times --hours): bounded and independent of the archive's length.
3. Per-worker throughput: data time kept per second of task time on a worker (warm-ups and
   reruns included), as a ratio to real time; and the data time replayed per task second (the
   pipeline's own rate, warm-ups counted as data); per second of wall time and of CPU time (on
   a shared machine the CPU time is the steadier of the two).
4. Projection from the measured per-worker rate: the wall time of one bridge-year (8 sensors x
   100 Hz) on this machine's workers and of 10 bridge-years on a 64-core cluster, at this run's
   slice length and at the default (1800 s: less warm-up per kept second).

5. With --onsets N: the events' hindsight dating against the truth over N seeds of the tests'
   onset archive (four simultaneous lock-ins at 0.103, 0.197, 0.328 and 0.496 Hz growing in
   60 s and decaying in 10 min, then growing in 10 min and decaying in 60 s; 4 sensors at
   10 Hz): the error of start_unix_s and end_unix_s against three truths side by side (target:
   within 30 s), per case and in all: the lock-in envelope's gate crossings; the lock-in alone
   measured over the estimator window; and the mode's whole motion (the lock-in plus the mode's
   own buffeting as the archive drew it, scenarios.truth.mode_envelope_m) measured over the
   estimator window, its run above the gate that holds the lock-in (--onset-window: the
   window measure, ONSET_WINDOWS; default "hann", the estimator's own window amplitude).

6. With --reference REV: the per-worker rate of this tree against REV's ``vivride_ros`` (its
   ``config/`` too), alternately on the longer archive, each run a fresh 1-worker cluster in
   its own process: catalogued data time per second of the worker process's CPU time (the
   steadier measure on a shared machine), medians side by side.

7. With --clock-step (alone, nothing else runs): a sensor clock that moves within the archive
   (deck_2 0.4 s ahead from 50 s, 0.6 s from 250 s: the second step is within
   clock_offset_bound_s of the correction, which the sequential replay keeps while a replay
   begun after it corrects by 0.6 s): the catalogue in 300 s slices (default warm-up) against
   one sequential replay by the equivalence rule, and which slices the stitch ran on.

    .venv/bin/python bench/bench_catalog.py [--hours 1] [--slice-s 900] [--repeat 1] [--onsets 0]
        [--onset-window hann|rms] [--reference REV] [--layout blind|seeing|both]
        [--scaling-only] [--check]
    .venv/bin/python bench/bench_catalog.py --scaling-only   # section 1 alone, both layouts
    .venv/bin/python bench/bench_catalog.py --scaling-only --check   # exit 1 if the rule breaks
    .venv/bin/python bench/bench_catalog.py --no-scaling --onsets 12   # section 5 alone
    .venv/bin/python bench/bench_catalog.py --clock-step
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
#: the code measured: this tree, or (a --rate-child of --reference) the reference's
CODE = Path(sys.argv[2]) if len(sys.argv) > 2 and sys.argv[1] == "--rate-child" else ROOT
sys.path.insert(0, str(CODE))

try:
    from vivride_ros.blas import single_thread_blas  # noqa: E402
except ImportError:  # a --reference from before vivride_ros.blas: its import set them
    import vivride_ros  # noqa: E402,F401
else:
    single_thread_blas()  # one BLAS thread, as the `vivride` command line; before numpy loads
import numpy as np  # noqa: E402

N_SENSORS = 8
FS = 100.0
SPAN = 1650.0
#: --layout: 8 sensors evenly from 0.12 to 0.88 of the span ("blind": no sensor observes V9
#: 0.381 Hz above observability_min 0.3, best 0.25, so the node is blind throughout and never
#: relaxes a restriction) or from 0.10 to 0.86 ("seeing": every mode of the bridge file's band
#: observed, V9 best 0.73; the others >= 0.97): the startup layout check verifies both
LAYOUTS = {"blind": (0.12, 0.88), "seeing": (0.10, 0.86)}
YEAR_S = 365.25 * 86400.0


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_archive(tmp: Path, hours: float, name: str, events: bool = True,
                 layout: str = "blind") -> tuple[Path, Path]:
    from vivride_ros.scenarios.archive import write_archive

    ids = [f"s{i}" for i in range(N_SENSORS)]
    xs = list(np.linspace(*LAYOUTS[layout], N_SENSORS) * SPAN)
    dur = hours * 3600.0
    t = time.perf_counter()
    a = write_archive(tmp / name, duration_s=dur, file_s=600.0, gap_s=None, fs_hz=FS,
                      events=((0.328, 0.25, 0.3 * dur), (0.276, 0.2, 0.7 * dur)) if events else (),
                      dead_sensor=None, sensors=(ids, xs), block_s=0.1)
    sensors = tmp / f"sensors_{layout}.yaml"
    sensors.write_text("sensors:\n" + "".join(f"  - {{id: {s}, x_m: {x:.2f}, axes: [z]}}\n"
                                              for s, x in zip(ids, xs)))
    print(f"  {name}: {hours:g} h in {len(a.files)} files written in {time.perf_counter() - t:.0f} s")
    return tmp / name, sensors


def layout_check(sensors: Path) -> str:
    """The startup layout check's verdict on a sensors file (runtime.startup_warnings)."""
    import re

    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    got = [w for w in build_pipeline(load_node_yaml(None, {"sensors_file": str(sensors)})).warnings
           if "no sensor observes" in w]
    return ("every mode of the band observed" if not got else "blind to " + ", ".join(
        re.search(r"observes (.+?) above", w).group(1) for w in got))  # type: ignore[union-attr]


def phase_table(label: str, r: dict) -> None:
    """Where a catalogue's time went: the slice and baseline tasks by kind (count, wall and CPU
    time on the workers, data time replayed) and the client's phases."""
    run = r["run"]
    print(f"  {label}: wall {r['wall_s']:.1f} s on {run.workers} worker(s)")
    busy = 0.0
    plural = {"first pass": "first passes", "run-on": "run-ons", "baseline": "baselines"}
    for kind in plural:
        ts = [t for t in run.tasks if t["kind"] == kind]
        wall = sum(t["elapsed_s"] for t in ts)
        busy += wall
        print(f"    {plural[kind]:12s} {len(ts):2d} tasks, {wall:6.1f} s wall, "
              f"{sum(t['cpu_s'] for t in ts):6.1f} s CPU, {sum(t['data_s'] for t in ts):7.0f} s "
              f"of data")
    c = run.client_s
    print(f"    client: scan {c.get('scan', 0):.1f} s, conflicts {c.get('conflicts', 0):.1f} s, "
          f"probe {c.get('probe', 0):.1f} s, slices {c.get('slices', 0):.1f} s, baselines after "
          f"{c.get('baselines', 0):.1f} s, assemble {c.get('assemble', 0):.1f} s; stitching "
          f"{c.get('stitch_cpu', 0):.2f} s CPU")
    print(f"    workers idle (workers x slices phase - task wall): "
          f"{max(run.workers * c.get('slices', 0) + run.workers * c.get('baselines', 0) - busy, 0):.1f} s")


VEHICLES = ("sedan", "truck", "van", "bus")


def sequential(reference: Path, sensors: Path | None) -> tuple[list, list, float]:
    """Update rows and events of one `replay` of the whole archive (its reference file), and
    its time."""
    from vivride_ros.catalog.steps import StepRecorder
    from vivride_ros.replay import replay
    from vivride_ros.runtime import build_pipeline
    from vivride_ros.settings import load_node_yaml

    rt = build_pipeline(load_node_yaml(None, {"sensors_file": str(sensors)} if sensors else {}))
    rec = StepRecorder(rt.pipeline.tracker.params, tuple(rt.settings["vehicles"]))
    t = time.perf_counter()
    replay(reference, rt.settings, runtime=rt, on_step=rec.step)
    return rec.rows, _extract(rec.rows, rec.event_rows), time.perf_counter() - t


def _extract(rows: list, event_rows: list) -> list:
    from vivride_ros.catalog.events import extract_events

    return extract_events(rows, event_rows, VEHICLES, 5.0, 90.0, 0.012)


#: the comparisons that broke the equivalence rule in this run (``--check``: exit status 1)
BROKEN: list[str] = []


def compare(ref: tuple[list, list], got: tuple[list, list], label: str = "") -> str:
    """The equivalence rule of the catalogue's rows and events against the sequential
    replay's, and how close they are (a failure is noted in :data:`BROKEN`)."""
    from vivride_ros.catalog.equivalence import compare as rule

    c = rule(ref[0], got[0], ref[1], got[1])
    if not c.ok:
        BROKEN.append(f"{label}: {c.describe()}")
    return c.describe() + (" (exact)" if c.exact else "")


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
        catalog.last = (run.rows, _extract(run.rows, run.event_rows))  # type: ignore[attr-defined]
    finally:
        client.close()
        cluster.close()
    kept = sum(f.last_ns - f.first_ns for f in run.archive.files) * 1e-9
    return {"wall_s": wall, "task_s": run.task_s, "task_cpu_s": run.task_cpu_s,
            "replayed_s": run.replayed_s, "kept_s": kept, "rss_mb": max(rss.values()),
            "slices": run.slices, "reruns": len(run.reruns),
            "events": len(catalog.last[1]), "run": run}  # type: ignore[attr-defined]


#: --onset-window: how section 5's whole-motion truth measures the mode's motion over one
#: estimator window (``estimator.window_s``), each value dated at the window's centre as the
#: catalogue dates an update. "hann" (the default, chosen from the estimator's definition
#: before any measurement): the amplitude-scaled periodic-Hann DTFT of the antinode
#: displacement at the lock-in frequency, which is what the estimator takes as a window's
#: amplitude of a tone (``estimation.spectrum.windowed_rows``; its linear detrend left out: it
#: moves a 90 s window's amplitude of a tone at 0.103-0.496 Hz by <= 3.1e-5 of it), phase-coherent
#: (the buffeting counts as far as it is coherent with the tone over the window). "rms":
#: sqrt(2) x the rms of the displacement over the window (boxcar), phase-blind (every part of
#: the mode's motion counts in full: an upper measure).
ONSET_WINDOWS = {
    "hann": "amplitude-scaled Hann DTFT at the lock-in frequency over the estimator window "
            "(the estimator's window amplitude)",
    "rms": "sqrt(2) x rms over the estimator window (boxcar, phase-blind)",
}


def window_amplitude_m(z: np.ndarray, fs_hz: float, frequency_hz: float, window_s: float,
                       how: str = "hann") -> tuple[np.ndarray, np.ndarray]:
    """``(t_s, amplitude_m)``: the amplitude of the real displacement ``z.real`` (m, samples at
    ``t = i / fs_hz``) over every window of ``window_s`` that the record holds, measured as
    :data:`ONSET_WINDOWS` ``how`` says, at the window's centre time ``t_s``."""
    x = np.asarray(z).real
    n = int(round(window_s * fs_hz))
    if how == "hann":
        w = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)  # periodic Hann (Harris 1978)
        y = x * np.exp(-2j * np.pi * frequency_hz * np.arange(x.size) / fs_hz)
        amp = 2.0 / w.sum() * np.abs(np.correlate(y, w, "valid"))
    elif how == "rms":
        c = np.concatenate([[0.0], np.cumsum(x * x)])
        amp = np.sqrt(2.0 * (c[n:] - c[:-n]) / n)
    else:
        raise ValueError(f"--onset-window: {how!r} is not one of {sorted(ONSET_WINDOWS)}")
    return (np.arange(amp.size) + 0.5 * n) / fs_hz, amp


def gate_run_s(t_s: np.ndarray, amplitude_m: np.ndarray, gate_m: float,
               t_peak_s: float) -> tuple[float, float]:
    """The run of ``amplitude_m`` above ``gate_m`` that holds ``t_peak_s``: its first and last
    crossing, s (linear between samples); NaN when the amplitude is not above the gate at
    ``t_peak_s`` or the run reaches an end of the record."""
    k = int(np.searchsorted(t_s, t_peak_s))
    if not 0 < k < t_s.size - 1 or amplitude_m[k] <= gate_m:
        return math.nan, math.nan
    below = amplitude_m <= gate_m
    before, after = np.flatnonzero(below[:k]), np.flatnonzero(below[k:])
    if not before.size or not after.size:
        return math.nan, math.nan
    i, j = int(before[-1]), k + int(after[0])
    up = t_s[i] + (t_s[i + 1] - t_s[i]) * (gate_m - amplitude_m[i]) / (
        amplitude_m[i + 1] - amplitude_m[i])
    down = t_s[j - 1] + (t_s[j] - t_s[j - 1]) * (amplitude_m[j - 1] - gate_m) / (
        amplitude_m[j - 1] - amplitude_m[j])
    return float(up), float(down)


def truths(how: str) -> dict[str, tuple[bool, str] | None]:
    """Section 5's truths, side by side, name -> (with the buffeting, window measure): the
    lock-in envelope's gate crossings (the breakpoints, no window: None), the lock-in alone
    through the window measure ``how`` (what the window alone moves), the mode's whole motion
    through it (the lock-in plus the mode's buffeting as the archive drew it:
    scenarios.truth.mode_envelope_m) and, a sensitivity beside the choice, the whole motion
    through the other window measure of :data:`ONSET_WINDOWS`."""
    other = next(k for k in ONSET_WINDOWS if k != how)
    return {"lock-in": None, "lock-in, windowed": (False, how), "whole motion": (True, how),
            f"whole, {other} (sens.)": (True, other)}


def onsets(seeds: int, tmp: Path, how: str = "hann") -> None:
    """The hindsight dating of the events against the truths (:func:`truths`) over ``seeds``
    seeds; ``how``: the window measure of the windowed truths (:data:`ONSET_WINDOWS`)."""
    import json

    from vivride_ros.estimation.evidence import amplitude_gate_m
    from vivride_ros.scenarios.archive import gate_crossings_s, lockin_breakpoints, write_archive
    from vivride_ros.scenarios.truth import mode_envelope_m
    from vivride_ros.settings import load_node_yaml

    p = load_node_yaml(None).tracker
    errs: dict[tuple[float, float, str, str], list[float]] = {}
    ambient: dict[float, list[float]] = {}
    shift: dict[tuple[float, float, str], list[float]] = {}
    missed = 0
    kinds = truths(how)
    undefined: dict[str, int] = {k: 0 for k in kinds}
    outside: dict[str, list[str]] = {k: [] for k in kinds}
    for seed in range(seeds):
        specs, t = [], 100.0
        for g, d in ((60.0, 600.0), (600.0, 60.0)):
            specs += [(f, 0.6 * 0.04 / f, t, g, 100.0, d) for f in (0.103, 0.197, 0.328, 0.496)]
            t += g + 100.0 + d + 250.0
        a = write_archive(tmp / f"onsets_{seed}", duration_s=t, file_s=3600.0, gap_s=None,
                          fs_hz=10.0, events=specs, dead_sensor=None, seed=seed)
        truth = json.loads(a.truth.read_text())  # type: ignore[union-attr]
        _, events, _ = sequential(a.reference, None)
        for spec in specs:
            gate = amplitude_gate_m(spec[0], p.accel_rms_on_ms2, p.amplitude_on_m)
            bp = lockin_breakpoints(spec)
            up, down = gate_crossings_s(bp, gate)
            mode_hz = next(c["mode_frequency_hz"] for c in truth["viv"]["components"]
                           if abs(c["frequency_breakpoints"][0][1] - spec[0]) < 1e-9
                           and abs(c["amplitude_breakpoints"][0][0] - bp[0][0]) < 1e-9)
            crossings = {"lock-in": (up, down)}
            z = {buff: mode_envelope_m(truth, mode_hz, buffeting=buff, analytic=True)
                 for buff in (False, True)}
            for name, kind in kinds.items():
                if kind is None:
                    continue
                tw, amp = window_amplitude_m(z[kind[0]], truth["fs_hz"], spec[0], p.window_s,
                                             kind[1])
                crossings[name] = gate_run_s(tw, amp, gate, 0.5 * (bp[1][0] + bp[2][0]))
                if name == "whole motion":
                    quiet = ((tw >= max(bp[0][0] - 200.0, tw[0]))
                             & (tw <= bp[0][0] - 0.5 * p.window_s))
                    ambient.setdefault(spec[0], []).append(float(np.median(amp[quiet])))
            for w in ("start", "end"):
                i = 0 if w == "start" else 1
                shift.setdefault((spec[0], spec[3] if i == 0 else spec[5], w), []).append(
                    crossings["whole motion"][i] - crossings["lock-in"][i])
            mine = [e for e in events if abs(e["frequency_hz"] - spec[0]) < 0.003
                    and abs(e["start_unix_s"] - (up + a.start_unix_s)) < 300.0]
            if len(mine) != 1:
                missed += 1
                continue
            for name, (t_up, t_down) in crossings.items():
                for what, ramp, err in (
                        ("start", spec[3], mine[0]["start_unix_s"] - a.start_unix_s - t_up),
                        ("end", spec[5], mine[0]["end_unix_s"] - a.start_unix_s - t_down)):
                    if not math.isfinite(err):
                        undefined[name] += 1
                        continue
                    errs.setdefault((spec[0], ramp, what, name), []).append(err)
                    if abs(err) > 30.0:
                        outside[name].append(f"seed {seed}, {spec[0]:.3f} Hz {what} "
                                             f"({ramp:.0f} s): {err:+.1f} s")
    print(f"\n5. hindsight dating over {seeds} seeds (error of start_unix_s / end_unix_s "
          f"against each truth's gate crossing, s; within 30 s: count)")
    print(f"  windowed truths: {ONSET_WINDOWS[how]} (--onset-window {how}; window "
          f"{p.window_s:g} s, dated at its centre); whole motion: the lock-in plus the mode's "
          f"buffeting as the archive drew it (scenarios.truth.mode_envelope_m); its crossings: "
          f"the run above the gate that holds the lock-in's hold")
    for f in sorted(ambient):
        v = ambient[f]
        g = amplitude_gate_m(f, p.accel_rms_on_ms2, p.amplitude_on_m)
        print(f"  {f:.3f} Hz: gate {100 * g:.2f} cm; the mode's windowed ambient amplitude "
              f"before its lock-ins (median of each quiet stretch) "
              f"{100 * min(v):.2f}-{100 * max(v):.2f} cm")
    keys = sorted({k[:3] for k in errs})
    head = "  ".join(f"{n:>22s}" for n in kinds)
    print(f"  {'case':32s}{head}   whole - lock-in truth, mean [range]")
    for f, ramp, what in keys:
        cells = []
        for name in kinds:
            v = errs.get((f, ramp, what, name), [])
            cells.append(f"{sum(abs(e) <= 30.0 for e in v):2d}/{len(v):2d} {np.mean(v):+6.1f} "
                         f"{max(v, key=abs):+6.1f}" if v else f"{'-':>22s}")
        sh = [x for x in shift[(f, ramp, what)] if math.isfinite(x)]
        print(f"  {f:.3f} Hz {what:5s} ({'growth' if what == 'start' else 'decay'} "
              f"{ramp:3.0f} s)    " + "  ".join(f"{c:>22s}" for c in cells)
              + (f"   {np.mean(sh):+6.1f} [{min(sh):+.1f}, {max(sh):+.1f}]" if sh else ""))
    print(f"  {'':32s}" + "  ".join(f"{'in/of  mean  worst':>22s}" for _ in kinds))
    for name in kinds:
        every = [e for k, v in errs.items() if k[3] == name for e in v]
        print(f"  {name}: {sum(abs(e) <= 30.0 for e in every)} of {len(every)} within 30 s, "
              f"worst {max(every, key=abs):+.1f} s, rms {math.sqrt(np.mean(np.square(every))):.1f}"
              f" s; truth undefined {undefined[name]}" if every else f"  {name}: nothing")
        for line in outside[name]:
            print(f"    beyond 30 s: {line}")
    print(f"  events not found: {missed}")


def clock_step(tmp: Path) -> None:
    """Section 7: the catalogue of an archive whose sensor clock moves, against one replay."""
    from distributed import Client, LocalCluster

    from vivride_ros.catalog.engine import run_catalog
    from vivride_ros.catalog.tasks import SettingsSpec
    from vivride_ros.scenarios.archive import write_archive
    from vivride_ros.scenarios.synth import ClockOffset

    a = write_archive(tmp / "clock_step", duration_s=2000.0, file_s=500.0, gap_s=None,
                      fs_hz=10.0, events=((0.328, 0.1, 700.0),), dead_sensor=None, seed=5,
                      faults=(ClockOffset("deck_2", 0.4, 50.0), ClockOffset("deck_2", 0.2, 250.0)))
    rows, events, seq_s = sequential(a.reference, None)
    cluster = LocalCluster(n_workers=2, processes=True, threads_per_worker=1,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    try:
        t = time.perf_counter()
        run = run_catalog([str(a.files[0].parent.parent)], SettingsSpec(), client, progress=None,
                          slice_s=300.0)
        wall = time.perf_counter() - t
    finally:
        client.close()
        cluster.close()
    print("\n7. a sensor clock that moves within the archive (2000 s, 4 sensors at 10 Hz, "
          "300 s slices)")
    print(f"  sequential replay {seq_s:.1f} s; catalogue {wall:.1f} s on 2 workers, "
          f"{run.slices} slices, run on: "
          + (", ".join(f"slice {r['slice']} ({r['reason']})" for r in run.reruns) or "none"))
    print(f"  against one replay: "
          f"{compare((rows, events), (run.rows, _extract(run.rows, run.event_rows)), 'clock step')}")


def worker_cpu_s() -> float:
    """CPU time of this process (a worker's, run there by ``client.run``), s."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def rate_child(archive: str, sensors: str, slice_s: float) -> None:
    """Catalogue ``archive`` with the ``vivride_ros`` under CODE on a fresh 1-worker cluster;
    print one JSON line: wall time, the worker's CPU time over the run, kept data time."""
    import json

    from distributed import Client, LocalCluster

    from vivride_ros.catalog.engine import run_catalog
    from vivride_ros.catalog.tasks import SettingsSpec

    cluster = LocalCluster(n_workers=1, processes=True, threads_per_worker=1,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    try:
        where = set(client.run(lambda: __import__("vivride_ros").__file__).values())
        assert all(Path(w).resolve().is_relative_to(CODE.resolve()) for w in where), where
        c0 = sum(client.run(worker_cpu_s).values())
        t = time.perf_counter()
        run = run_catalog([archive], SettingsSpec(None, (("sensors_file", sensors),)), client,
                          progress=None, slice_s=slice_s)
        wall = time.perf_counter() - t
        cpu = sum(client.run(worker_cpu_s).values()) - c0
    finally:
        client.close()
        cluster.close()
    kept = sum(f.last_ns - f.first_ns for f in run.archive.files) * 1e-9
    print(json.dumps({"wall_s": wall, "cpu_s": cpu, "kept_s": kept, "slices": run.slices,
                      "reruns": len(run.reruns), "rows": len(run.rows)}))


def against_reference(rev: str, archive: Path, sensors: Path, slice_s: float, repeat: int,
                      tmp: Path) -> None:
    """Section 6: the per-worker rate of this tree and of ``rev``'s ``vivride_ros``, alternately
    on the same archive (catalogued data time per second of the worker's CPU time)."""
    import json
    import subprocess

    sys.path.insert(0, str(ROOT / "bench"))
    from bench_worker import reference_tree

    ref = reference_tree(rev, tmp)
    got: dict[str, list[dict]] = {"reference": [], "this tree": []}
    print(f"\n6. per-worker rate against {rev} (1 worker, {slice_s:g} s slices, alternately; "
          f"data time per second of the worker's CPU time)")
    for _ in range(max(repeat, 2)):
        for name, code in (("reference", ref), ("this tree", ROOT)):
            out = subprocess.run([sys.executable, __file__, "--rate-child", str(code),
                                  str(archive), str(sensors), repr(slice_s)],
                                 capture_output=True, text=True)
            if out.returncode:
                raise SystemExit(f"catalogue with {code} failed:\n{out.stderr[-2000:]}")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            got[name].append(r)
            print(f"  {name:9s}: {r['kept_s'] / r['cpu_s']:.0f}x real time ({r['cpu_s']:.1f} s CPU, "
                  f"{r['wall_s']:.1f} s wall, {r['slices']} slices, {r['reruns']} run on, "
                  f"{r['rows']} rows)")
    a, b = (float(np.median([r["kept_s"] / r["cpu_s"] for r in got[k]])) for k in got)
    print(f"  median: reference {a:.0f}x, this tree {b:.0f}x (ratio {b / a:.2f})")


def _dur(s: float) -> str:
    return f"{s / 3600:.1f} h" if s >= 3600 else f"{s / 60:.1f} min"


def main() -> int:
    if len(sys.argv) > 1 and sys.argv[1] == "--rate-child":
        rate_child(sys.argv[3], sys.argv[4], float(sys.argv[5]))
        return 0
    ap = argparse.ArgumentParser()
    ap.add_argument("--hours", type=float, default=1.0, help="the shorter archive (the longer "
                    "one is twice as long; default 1 h)")
    ap.add_argument("--slice-s", type=float, default=900.0)
    ap.add_argument("--repeat", type=int, default=1, help="alternating 1/2-worker pairs")
    ap.add_argument("--onsets", type=int, default=0, metavar="N",
                    help="also date the onset archive's events over N seeds (section 5)")
    ap.add_argument("--onset-window", choices=sorted(ONSET_WINDOWS), default="hann",
                    help="section 5: how the windowed truths measure the motion over the "
                    "estimator window (ONSET_WINDOWS; default hann, the estimator's own)")
    ap.add_argument("--reference", metavar="REV", default=None,
                    help="also compare the per-worker rate with REV's code (section 6)")
    ap.add_argument("--no-scaling", action="store_true",
                    help="skip sections 1-4 (with --onsets or --reference)")
    ap.add_argument("--layout", choices=(*LAYOUTS, "both"), default="both",
                    help="the sensor layout of section 1's archive (LAYOUTS; both: side by side; "
                    "sections 2-4 use the first)")
    ap.add_argument("--scaling-only", action="store_true",
                    help="section 1 alone (1 and 2 workers per layout, the phase tables)")
    ap.add_argument("--clock-step", action="store_true",
                    help="only section 7: a sensor clock that moves within the archive")
    ap.add_argument("--check", action="store_true",
                    help="exit status 1 when any catalogue of the run breaks the equivalence rule")
    args = ap.parse_args()
    code = main_sections(args)
    if BROKEN:
        print("equivalence rule broken: " + "; ".join(BROKEN))
    return 1 if args.check and BROKEN else code


def main_sections(args: argparse.Namespace) -> int:
    import os

    if args.clock_step:
        with tempfile.TemporaryDirectory() as d:
            clock_step(Path(d))
        return 0

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if args.no_scaling:
            if args.onsets:
                onsets(args.onsets, tmp, args.onset_window)
            if args.reference:
                long_, sensors = make_archive(tmp, 2 * args.hours, "long", layout=args.layout
                                              if args.layout != "both" else "blind")
                against_reference(args.reference, long_, sensors, args.slice_s, args.repeat, tmp)
            return 0
        print("writing the archives")
        layouts = list(LAYOUTS) if args.layout == "both" else [args.layout]
        archives = {name: make_archive(tmp, 2 * args.hours, f"long_{name}", layout=name)
                    for name in layouts}
        speedups = {}
        for n_layout, name in enumerate(layouts):
            long_, sensors = archives[name]
            print(f"\n1{'ab'[n_layout] if len(layouts) > 1 else ''}. scaling on the "
                  f"{2 * args.hours:g} h archive, {name} layout ({layout_check(sensors)}; "
                  f"{args.slice_s:g} s slices; load {os.getloadavg()[0]:.1f})")
            one, two = [], []
            for _ in range(args.repeat):
                one.append(catalog(long_, sensors, 1, args.slice_s))
                two.append(catalog(long_, sensors, 2, args.slice_s))
                print(f"  1 worker: {one[-1]['wall_s']:.1f} s, 2 workers: {two[-1]['wall_s']:.1f} s "
                      f"({one[-1]['slices']} slices, {one[-1]['reruns']} run on, "
                      f"{one[-1]['events']} events; task CPU {one[-1]['task_cpu_s']:.1f} s and "
                      f"{two[-1]['task_cpu_s']:.1f} s; load {os.getloadavg()[0]:.1f})")
            rows, events, seq_s = sequential(long_.parent / f"{long_.name}_reference.mcap",
                                             sensors)
            print(f"  one sequential replay of the whole archive: {seq_s:.1f} s; the 2-worker "
                  f"catalogue against it: {compare((rows, events), catalog.last, f'{name} layout')}")  # type: ignore[attr-defined]
            phase_table("1 worker", one[-1])
            phase_table("2 workers", two[-1])
            w1 = float(np.median([r["wall_s"] for r in one]))
            w2 = float(np.median([r["wall_s"] for r in two]))
            speedups[name] = (w1, w2)
            print(f"  speed-up 2 vs 1 worker: {w1 / w2:.2f}x (target >= 1.7x on an idle "
                  f"machine; load {os.getloadavg()[0]:.1f})")
            if n_layout == 0:
                first = (one, two, w1, w2, rows, events, long_, sensors)
        if len(layouts) > 1:
            print("  speed-ups side by side: " + ", ".join(
                f"{k} {v[0]:.1f}/{v[1]:.1f} s = {v[0] / v[1]:.2f}x" for k, v in speedups.items()))
        if args.scaling_only:
            print(f"load average {os.getloadavg()[0]:.1f} at the end")
            return 0
        one, two, w1, w2, rows, events, long_, sensors = first
        ex = catalog(long_, sensors, 2, math.inf)
        print(f"\n  --slice-s inf ({layouts[0]}; one task from the start: exact by construction): "
              f"{ex['wall_s']:.1f} s; against one replay: "
              f"{compare((rows, events), catalog.last, 'slice-s inf')}")  # type: ignore[attr-defined]
        quiet, _ = make_archive(tmp, 2 * args.hours, "quiet", events=False, layout=layouts[0])
        q1 = catalog(quiet, sensors, 1, args.slice_s)
        q2 = catalog(quiet, sensors, 2, args.slice_s)
        rows_q, events_q, _ = sequential(quiet.parent / f"{quiet.name}_reference.mcap", sensors)
        print(f"  the same length without VIV: 1 worker {q1['wall_s']:.1f} s, 2 workers "
              f"{q2['wall_s']:.1f} s ({q1['reruns']} run on): speed-up {q1['wall_s'] / q2['wall_s']:.2f}x;"
              f" against one replay: {compare((rows_q, events_q), catalog.last, 'without VIV')}")  # type: ignore[attr-defined]
        short, _ = make_archive(tmp, args.hours, "short", layout=layouts[0])
        print("\n2. peak RSS per worker (fresh 2-worker clusters)")
        s2 = catalog(short, sensors, 2, args.slice_s)
        print(f"  {args.hours:g} h archive: {s2['rss_mb']:.0f} MB; {2 * args.hours:g} h archive: "
              f"{two[0]['rss_mb']:.0f} MB (ratio {two[0]['rss_mb'] / s2['rss_mb']:.2f}; "
              f"bounded by the slice, not the archive)")
        print("\n3. per-worker throughput (1-worker run, task time on the worker)")
        r = one[0]
        eff = r["kept_s"] / r["task_s"]
        pure = r["replayed_s"] / r["task_s"]
        print(f"  catalogued data per task second: {eff:.0f}x real time; replayed data (warm-ups "
              f"counted as data) per task second: {pure:.0f}x; per task CPU second: "
              f"{r['kept_s'] / r['task_cpu_s']:.0f}x and {r['replayed_s'] / r['task_cpu_s']:.0f}x")
        from vivride_ros.catalog.engine import min_warmup_s
        from vivride_ros.catalog.tasks import SettingsSpec

        overhead_default = (1800.0 + min_warmup_s(SettingsSpec()) + 110.0) / 1800.0
        eff_default = pure / overhead_default
        print(f"  at the default 1800 s slices (read {overhead_default:.2f}x the kept data, no "
              f"rerun): about {eff_default:.0f}x real time")
        print("\n4. projection from the measured per-worker rate")
        for label, rate in ((f"{args.slice_s:g} s slices (measured)", eff),
                            ("1800 s slices (projected)", eff_default)):
            print(f"  {label}: one bridge-year (8 x 100 Hz) on 1 worker {_dur(YEAR_S / rate)}, "
                  f"on this machine's 2 workers {_dur(YEAR_S / rate / (w1 / w2))}; "
                  f"10 bridge-years on 64 cores {_dur(10 * YEAR_S / (rate * 64))}")
        if args.onsets:
            onsets(args.onsets, tmp, args.onset_window)
        if args.reference:
            against_reference(args.reference, long_, sensors, args.slice_s, args.repeat, tmp)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
